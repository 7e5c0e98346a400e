/* fuzz_reader.c - libFuzzer target for the .rtpack reader's gate: the bytes
 * as they are, in a 64-byte aligned buffer (the reader's contract), opened
 * with rtp_pack_open_memory, checksums enforced as in a release build; a
 * file that passes gets every accessor a player uses (fuzz_sweep). Its
 * partner fuzz_trace.c re-seals the checksums first so mutations reach the
 * structural checks, the frame decoder and the traversals behind the gate.
 * Built by tests/fuzz/run.sh (clang, libFuzzer, ASan, UBSan) and, with
 * replay_main.c, as the ctest fuzz_replay (any compiler). */
#include "fuzz_pack.h"

#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t *buf = fuzz_aligned_copy(data, size);
    if (!buf) return 0;
    rtp_pack *p = NULL;
    rtp_error err = {0};
    if (rtp_pack_open_memory(buf, size, "fuzz", &p, &err) == RTP_OK) {
        fuzz_sweep(p);
        rtp_pack_close(p);
    }
    free(buf);
    return 0;
}
