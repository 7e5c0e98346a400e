#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_import.h"
#include "rtp_samples.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static int is_dir(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

const char *rtp_test_shared_data(void)
{
    const char *env = getenv("RTPACK_SHARED_DATA");
    const char *p = (env && *env) ? env : RTPACK_SHARED_DATA_DEFAULT;
    return is_dir(p) ? p : NULL;
}

const char *rtp_test_shared_file(const char *rel)
{
    static char buf[8][4096];
    static int slot;
    const char *root = rtp_test_shared_data();
    if (!root) return NULL;
    char *out = buf[slot++ & 7];
    snprintf(out, 4096, "%s/%s", root, rel);
    return access(out, R_OK) == 0 ? out : NULL;
}

const char *rtp_test_tmpdir(const char *test_name)
{
    static char buf[4096];
    snprintf(buf, sizeof buf, "%s/tests/tmp", RTPACK_BINARY_DIR);
    mkdir(buf, 0777);
    snprintf(buf, sizeof buf, "%s/tests/tmp/%s", RTPACK_BINARY_DIR, test_name);
    char cmd[4200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", buf);
    if (system(cmd) != 0) return NULL;
    if (mkdir(buf, 0777) != 0) return NULL;
    return buf;
}

int rtp_test_write(const char *path, const void *data, size_t size)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return -1;
    size_t n = fwrite(data, 1, size, fp);
    return (fclose(fp) == 0 && n == size) ? 0 : -1;
}

int rtp_test_write_str(const char *path, const char *text)
{
    return rtp_test_write(path, text, strlen(text));
}

void rtp_test_import_sample(const char *name, uint32_t frames, const char *dir, rtp_scene *s)
{
    rtp_error err = {0};
    char input[8192];
    assert_int_equal(rtp_sample_write(name, frames, dir, input, sizeof input, &err), RTP_OK);
    const char *inputs[4];
    uint32_t n = 0;
    for (char *tok = strtok(input, " "); tok && n < 4; tok = strtok(NULL, " ")) inputs[n++] = tok;
    rtp_scene_init(s);
    rtp_status st = rtp_import_files(inputs, n, NULL, s, &err);
    if (st) fprintf(stderr, "%s\n", err.message);
    assert_int_equal(st, RTP_OK);
}

const char *rtp_test_join(const char *dir, const char *name)
{
    static char buf[8][4096 + 256];
    static int slot;
    char *out = buf[slot++ & 7];
    snprintf(out, sizeof buf[0], "%s/%.200s", dir, name);
    return out;
}

const char *rtp_test_write_text(const char *dir, const char *name, const char *text)
{
    const char *p = rtp_test_join(dir, name);
    assert_int_equal(rtp_test_write_str(p, text), 0);
    return p;
}
