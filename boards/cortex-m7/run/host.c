/* core_run's platform on the build machine (x86): stdio; nothing is measured. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core_run_plat.h"

static int g_argc;
static char **g_argv;

int plat_cmdline(char *buf, size_t cap)
{
    size_t n = 0;
    int i;
    buf[0] = 0;
    for (i = 1; i < g_argc; i++) {
        size_t k = strlen(g_argv[i]);
        if (n + k + 2 > cap) return -1;
        if (n) buf[n++] = ' ';
        memcpy(buf + n, g_argv[i], k + 1);
        n += k;
    }
    return 0;
}

long plat_read_file(const char *path, uint8_t *buf, size_t cap)
{
    FILE *f = fopen(path, "rb");
    size_t n;
    if (!f) return -1;
    n = fread(buf, 1, cap, f);
    if (n == cap && fgetc(f) != EOF) {
        fclose(f);
        return -2;
    }
    fclose(f);
    return (long)n;
}

void plat_write(const char *s)
{
    fputs(s, stdout);
}
void plat_count_start(void) {}
uint64_t plat_count_stop(void)
{
    return 0;
}
uint64_t plat_count_loop(uint32_t n)
{
    (void)n;
    return 0;
}
void plat_stack_paint(void) {}
uint32_t plat_stack_used(void)
{
    return 0;
}

uint8_t *plat_frame_buf(size_t *cap)
{
    static uint8_t *buf;
    *cap = 16u << 20;
    if (!buf) buf = malloc(*cap);
    if (!buf) {
        fputs("error: no memory for the frame buffer\n", stderr);
        exit(2);
    }
    return buf;
}

void plat_exit(int code)
{
    fflush(stdout);
    exit(code);
}

int core_run_main(void);
int main(int argc, char **argv)
{
    g_argc = argc;
    g_argv = argv;
    return core_run_main();
}
