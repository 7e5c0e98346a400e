/* testutil.h - helpers shared by the cmocka tests. Include after cmocka's
 * required headers (stdarg.h, stddef.h, stdint.h, setjmp.h, cmocka.h). */
#ifndef RTP_TESTUTIL_H
#define RTP_TESTUTIL_H

#include <stddef.h>
#include <stdint.h>

/* Folder of the third-party scenes ($RTPACK_SHARED_DATA, else the configured
 * default), or NULL when it does not exist: tests then call skip(). */
const char *rtp_test_shared_data(void);
/* Joins the shared-data folder and a relative path into a static buffer;
 * NULL when the data folder or the file is absent. */
const char *rtp_test_shared_file(const char *rel);
/* A fresh empty directory under the build tree for this test's files. */
const char *rtp_test_tmpdir(const char *test_name);
/* Writes bytes to a file; returns 0 on success. */
int rtp_test_write(const char *path, const void *data, size_t size);
/* Writes a NUL-terminated string to a file; returns 0 on success. */
int rtp_test_write_str(const char *path, const char *text);

/* dir/name in one of 8 rotating static buffers (so a few can be live). */
const char *rtp_test_join(const char *dir, const char *name);
/* Writes text to dir/name (asserting success) and returns the path. */
const char *rtp_test_write_text(const char *dir, const char *name, const char *text);

struct rtp_scene;
/* Writes sample `name` (rtp_sample_write) into dir and imports it back
 * through rtp_import_files, as `rtpack compile` would; asserts success. */
void rtp_test_import_sample(const char *name, uint32_t frames, const char *dir, struct rtp_scene *out);

#endif
