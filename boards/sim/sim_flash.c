#include "sim_flash.h"

#include <stdio.h>
#include <string.h>

void sim_flash_init(sim_flash *s, uint8_t *mem, uint32_t size, uint32_t erase_size, uint32_t prog_size)
{
    memset(s, 0, sizeof *s);
    s->mem = mem;
    s->size = size;
    s->erase_size = erase_size;
    s->prog_size = prog_size;
    s->budget = -1;
    s->powered = 1;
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
    if (!s->powered) return BC_ERR_IO;
    if (off > s->size || n > s->size - off) return BC_ERR_BOUNDS;
    memcpy(buf, s->mem + off, n);
    return BC_OK;
}

static int f_prog(void *ctx, uint32_t off, const void *buf, uint32_t n)
{
    sim_flash *s = ctx;
    const uint8_t *b = buf;
    uint32_t i, u;
    if (off > s->size || n > s->size - off || off % s->prog_size) return BC_ERR_BOUNDS;
    for (u = 0; u < n; u += s->prog_size) {
        uint32_t len = n - u < s->prog_size ? n - u : s->prog_size;
        int go = spend(s);
        if (go < 0) return BC_ERR_IO;
        if (go == 0) len /= 2;                                     /* torn: half of the unit lands */
        for (i = 0; i < len; i++) s->mem[off + u + i] &= b[u + i]; /* NOR: clear bits only */
        if (go == 0) return BC_ERR_IO;
    }
    return BC_OK;
}

static int f_erase(void *ctx, uint32_t off, uint32_t n)
{
    sim_flash *s = ctx;
    uint32_t e;
    if (off % s->erase_size || n % s->erase_size || off > s->size || n > s->size - off) return BC_ERR_BOUNDS;
    for (e = 0; e < n; e += s->erase_size) {
        int go = spend(s);
        if (go < 0) return BC_ERR_IO;
        memset(s->mem + off + e, 0xFF, go ? s->erase_size : s->erase_size / 2);
        if (go == 0) return BC_ERR_IO;
    }
    return BC_OK;
}

static int f_sync(void *ctx)
{
    sim_flash *s = ctx;
    if (!s->powered) return BC_ERR_IO;
    if (s->path) {
        FILE *fp = fopen(s->path, "r+b");
        if (!fp) fp = fopen(s->path, "w+b");
        if (!fp) return BC_ERR_IO;
        if (fwrite(s->mem, 1, s->size, fp) != s->size || fflush(fp) != 0) {
            fclose(fp);
            return BC_ERR_IO;
        }
        fclose(fp);
    }
    return BC_OK;
}

const bc_flash_ops sim_flash_ops = {f_read, f_prog, f_erase, f_sync};
