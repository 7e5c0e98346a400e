/* reseal_main.c - fuzz_reseal IN OUT: writes IN with every checksum
 * re-sealed as the fuzz target fuzz_trace does before opening it
 * (fuzz_reseal in fuzz_pack.c), so an input saved by that target becomes
 * the checksum-valid file it stood for: reproduce a finding with
 * `rtpack verify OUT` or rtplay. */
#include "fuzz_pack.h"

#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: fuzz_reseal IN OUT\n");
        return 1;
    }
    FILE *fp = fopen(argv[1], "rb");
    if (!fp) {
        fprintf(stderr, "fuzz_reseal: %s: cannot open\n", argv[1]);
        return 2;
    }
    uint8_t *d = NULL;
    size_t n = 0, cap = 0, got;
    do {
        if (n == cap) {
            cap = cap ? 2 * cap : 65536;
            uint8_t *nd = realloc(d, cap);
            if (!nd) {
                fprintf(stderr, "fuzz_reseal: out of memory\n");
                return 4;
            }
            d = nd;
        }
        got = fread(d + n, 1, cap - n, fp);
        n += got;
    } while (got);
    fclose(fp);
    fuzz_reseal(d, n);
    fp = fopen(argv[2], "wb");
    if (!fp || fwrite(d, 1, n, fp) != n || fclose(fp)) {
        fprintf(stderr, "fuzz_reseal: %s: write error\n", argv[2]);
        return 2;
    }
    free(d);
    return 0;
}
