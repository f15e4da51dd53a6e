#include "sim_flash.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

void sim_flash_init(sim_flash *s, uint8_t *mem, uint32_t size, uint32_t erase_size, uint32_t prog_size)
{
    memset(s, 0, sizeof *s);
    s->mem = mem;
    s->size = size;
    s->erase_size = erase_size;
    s->prog_size = prog_size;
    s->budget = -1;
    s->powered = 1;
    s->fd = -1;
}

int sim_flash_open_file(sim_flash *s, uint8_t *mem, const char *path, uint32_t size, uint32_t erase_size,
                        uint32_t prog_size, int *created)
{
    struct stat st;
    ssize_t n;
    uint32_t got = 0;
    sim_flash_init(s, mem, size, erase_size, prog_size);
    s->path = path;
    *created = 0;
    s->fd = open(path, O_RDWR | O_CREAT, 0644);
    if (s->fd < 0) return BC_ERR_IO;
    if (fstat(s->fd, &st) != 0) return BC_ERR_IO;
    s->dev = (uint64_t)st.st_dev;
    s->ino = (uint64_t)st.st_ino;
    if (st.st_size == 0) {
        /* A new chip: erased. */
        memset(mem, 0xFF, size);
        if (pwrite(s->fd, mem, size, 0) != (ssize_t)size || fsync(s->fd) != 0) return BC_ERR_IO;
        *created = 1;
        return BC_OK;
    }
    if ((uint64_t)st.st_size != size) return BC_ERR_FORMAT; /* another geometry: refuse, never overwrite */
    while (got < size) {
        n = pread(s->fd, mem + got, size - got, got);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return BC_ERR_IO;
        got += (uint32_t)n;
    }
    return BC_OK;
}

void sim_flash_close(sim_flash *s)
{
    if (s->fd >= 0) close(s->fd);
    s->fd = -1;
}

/* The backing file is still the one opened, at the chip's size (see the header). */
static int medium_ok(sim_flash *s)
{
    struct stat st, sp;
    if (s->fd < 0) return 1;
    if (!s->lost && (fstat(s->fd, &st) != 0 || (uint64_t)st.st_size != s->size || stat(s->path, &sp) != 0 ||
                     (uint64_t)sp.st_dev != s->dev || (uint64_t)sp.st_ino != s->ino)) {
        s->lost = 1;
        fprintf(stderr,
                "ballcal-fw: the flash file %s changed under the running board (truncated, replaced or "
                "removed): nothing more is written to it; restart the board\n",
                s->path);
    }
    return !s->lost;
}

/* Mirrors a changed range of the chip into its backing file. */
static int mirror(sim_flash *s, uint32_t off, uint32_t n)
{
    if (s->fd < 0 || n == 0) return BC_OK;
    return pwrite(s->fd, s->mem + off, n, off) == (ssize_t)n ? BC_OK : BC_ERR_IO;
}

void sim_flash_power_on(sim_flash *s)
{
    s->powered = 1;
    s->budget = -1;
}

bc_flash sim_flash_dev(sim_flash *s)
{
    bc_flash f;
    f.ops = &sim_flash_ops;
    f.ctx = s;
    f.size = s->size;
    f.erase_size = s->erase_size;
    f.prog_size = s->prog_size;
    return f;
}

/* One write operation: 1 = go ahead, 0 = this one is torn, -1 = no power. */
static int spend(sim_flash *s)
{
    if (!s->powered) return -1;
    if (s->budget == 0) {
        s->powered = 0;
        return 0;
    }
    if (s->budget > 0) s->budget--;
    s->writes++;
    return 1;
}

static int f_read(void *ctx, uint32_t off, void *buf, uint32_t n)
{
    sim_flash *s = ctx;
    uint32_t got = 0;
    ssize_t r;
    if (!s->powered) return BC_ERR_IO;
    if (off > s->size || n > s->size - off) return BC_ERR_BOUNDS;
    if (!medium_ok(s)) return BC_ERR_IO;
    if (s->fd < 0) {
        memcpy(buf, s->mem + off, n);
        return BC_OK;
    }
    while (got < n) { /* from the medium itself: a read-back verifies the file */
        r = pread(s->fd, (uint8_t *)buf + got, n - got, (off_t)(off + got));
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) return BC_ERR_IO;
        got += (uint32_t)r;
    }
    return BC_OK;
}

static int f_prog(void *ctx, uint32_t off, const void *buf, uint32_t n)
{
    sim_flash *s = ctx;
    const uint8_t *b = buf;
    uint32_t i, u;
    if (off > s->size || n > s->size - off || off % s->prog_size) return BC_ERR_BOUNDS;
    if (!medium_ok(s)) return BC_ERR_IO;
    for (u = 0; u < n; u += s->prog_size) {
        uint32_t len = n - u < s->prog_size ? n - u : s->prog_size;
        int go = spend(s);
        if (go < 0) return BC_ERR_IO;
        if (go == 0) len /= 2;                                     /* torn: half of the unit lands */
        for (i = 0; i < len; i++) s->mem[off + u + i] &= b[u + i]; /* NOR: clear bits only */
        if (mirror(s, off + u, len) != BC_OK) return BC_ERR_IO;
        if (go == 0) return BC_ERR_IO;
    }
    return BC_OK;
}

static int f_erase(void *ctx, uint32_t off, uint32_t n)
{
    sim_flash *s = ctx;
    uint32_t e;
    if (off % s->erase_size || n % s->erase_size || off > s->size || n > s->size - off) return BC_ERR_BOUNDS;
    if (!medium_ok(s)) return BC_ERR_IO;
    for (e = 0; e < n; e += s->erase_size) {
        int go = spend(s);
        if (go < 0) return BC_ERR_IO;
        memset(s->mem + off + e, 0xFF, go ? s->erase_size : s->erase_size / 2);
        if (mirror(s, off + e, go ? s->erase_size : s->erase_size / 2) != BC_OK) return BC_ERR_IO;
        if (go == 0) return BC_ERR_IO;
    }
    return BC_OK;
}

static int f_sync(void *ctx)
{
    sim_flash *s = ctx;
    if (!s->powered || !medium_ok(s)) return BC_ERR_IO;
    if (s->fd >= 0 && fsync(s->fd) != 0) return BC_ERR_IO;
    return BC_OK;
}

const bc_flash_ops sim_flash_ops = {f_read, f_prog, f_erase, f_sync};
