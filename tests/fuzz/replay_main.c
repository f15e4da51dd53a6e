/* Replays files through a libFuzzer harness without libFuzzer (make test):
 * every seed and every saved crash input in the folders given. */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int run_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    long n;
    uint8_t *buf;
    if (!f) return 0;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc(n > 0 ? (size_t)n : 1);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(buf);
        return 0;
    }
    fclose(f);
    LLVMFuzzerTestOneInput(buf, (size_t)n);
    free(buf);
    return 1;
}

int main(int argc, char **argv)
{
    static const char *defaults[] = {REPLAY_DIRS};
    const char **dirs = (const char **)(argv + 1);
    int i, count = 0, nd = argc - 1;
    if (nd == 0) {
        dirs = defaults;
        nd = (int)(sizeof defaults / sizeof defaults[0]);
    }
    for (i = 0; i < nd; i++) {
        DIR *d = opendir(dirs[i]);
        struct dirent *e;
        if (!d) {
            count += run_file(dirs[i]);
            continue;
        }
        while ((e = readdir(d)) != NULL) {
            char path[4096];
            if (e->d_name[0] == '.') continue;
            snprintf(path, sizeof path, "%s/%s", dirs[i], e->d_name);
            count += run_file(path);
        }
        closedir(d);
    }
    printf("[==========] Running %d test(s).\n[  PASSED  ] %d test(s).\n", count, count);
    return 0;
}
