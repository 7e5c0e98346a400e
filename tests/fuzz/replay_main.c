/* replay_main.c - runs the fuzz target without libFuzzer: every file given
 * (or every file in a given directory) is fed whole, truncated at every
 * length (every 61st length past 16 KiB), and with every byte of its header
 * flipped. Found crashes become regressions by adding the file to
 * tests/fuzz/corpus/. Exit 0 when nothing crashed (crashes abort under the
 * sanitizers). */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int replay_file(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) {
        fprintf(stderr, "replay: %s: cannot open\n", path);
        return 1;
    }
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    rewind(fp);
    uint8_t *d = malloc((size_t)(n > 0 ? n : 1));
    if (!d || fread(d, 1, (size_t)n, fp) != (size_t)n) {
        fclose(fp);
        free(d);
        fprintf(stderr, "replay: %s: read error\n", path);
        return 1;
    }
    fclose(fp);
    size_t size = (size_t)n, runs = 0;
    LLVMFuzzerTestOneInput(d, size);
    for (size_t k = 0; k < size; k += k < 16384 ? 1 : 61, runs++) LLVMFuzzerTestOneInput(d, k);
    for (size_t k = 0; k < 64 && k < size; k++, runs++) {
        d[k] ^= 0x5A;
        LLVMFuzzerTestOneInput(d, size);
        d[k] ^= 0x5A;
    }
    printf("replay: %s: %zu bytes, %zu runs\n", path, size, runs + 1);
    free(d);
    return 0;
}

int main(int argc, char **argv)
{
    int bad = 0, files = 0;
    for (int i = 1; i < argc; i++) {
        struct stat st;
        if (stat(argv[i], &st) == 0 && S_ISDIR(st.st_mode)) {
            DIR *dd = opendir(argv[i]);
            struct dirent *e;
            while (dd && (e = readdir(dd))) {
                if (e->d_name[0] == '.') continue;
                char path[4096];
                snprintf(path, sizeof path, "%s/%s", argv[i], e->d_name);
                bad |= replay_file(path);
                files++;
            }
            if (dd) closedir(dd);
        } else {
            bad |= replay_file(argv[i]);
            files++;
        }
    }
    if (!files) {
        fprintf(stderr, "replay: no input files\n");
        return 1;
    }
    return bad;
}
