#include "param_store.h"

#include <string.h>

#include "ballcal/bc_pblock.h"

uint32_t bc_store_slot_size(const bc_flash *f)
{
    uint32_t e = f->erase_size ? f->erase_size : 1u;
    return (BC_PBLOCK_SIZE + e - 1u) / e * e;
}

#define STORE_MAX_PROG 4096u /* the block is padded (0xFF) to a whole number of program units */

/* Bytes programmed per commit: the block rounded up to program units. */
static uint32_t prog_len(const bc_flash *f)
{
    return (BC_PBLOCK_SIZE + f->prog_size - 1u) / f->prog_size * f->prog_size;
}

static int check_geometry(const bc_flash *f)
{
    if (!f || !f->ops || f->erase_size == 0 || f->prog_size == 0) return BC_ERR_ARG;
    if (f->prog_size > STORE_MAX_PROG || f->erase_size % f->prog_size != 0) return BC_ERR_ARG;
    if (2u * bc_store_slot_size(f) > f->size) return BC_ERR_BOUNDS;
    return BC_OK;
}

/* Serial-number order: a is newer than b (wraps at 2^32). */
static int newer(uint32_t a, uint32_t b)
{
    return a != b && (uint32_t)(a - b) < 0x80000000u;
}

/* A slot never written (erased NOR reads 0xFF, a zeroed eMMC partition 0x00) is empty, not malformed:
 * INFO reports BC_ERR_NOT_FOUND for it, so a fresh board says "empty" rather than "malformed". */
static int slot_is_blank(const uint8_t *b)
{
    size_t i;
    for (i = 1; i < BC_PBLOCK_SIZE; i++)
        if (b[i] != b[0]) return 0;
    return b[0] == 0xFFu || b[0] == 0x00u;
}

int bc_store_boot(const bc_flash *f, bc_store *st)
{
    uint8_t buf[BC_PBLOCK_SIZE];
    bc_params p[2];
    uint32_t seq[2] = {0, 0};
    int s;
    BC_TRY(check_geometry(f));
    for (s = 0; s < 2; s++) {
        BC_TRY(bc_flash_read(f, (uint32_t)s * bc_store_slot_size(f), buf, BC_PBLOCK_SIZE));
        st->slot_err[s] =
            slot_is_blank(buf) ? BC_ERR_NOT_FOUND : bc_pblock_decode(buf, sizeof buf, &p[s], &seq[s]);
    }
    if (!st->slot_err[0] && (st->slot_err[1] || !newer(seq[1], seq[0])))
        s = 0;
    else if (!st->slot_err[1])
        s = 1;
    else
        s = -1;
    if (s < 0) {
        bc_params_default(&st->params);
        st->seq = 0;
        st->slot = -1;
        st->factory = 1;
    } else {
        st->params = p[s];
        st->seq = seq[s];
        st->slot = s;
        st->factory = 0;
    }
    return BC_OK;
}

int bc_store_commit(const bc_flash *f, bc_store *st, const bc_params *p)
{
    uint8_t buf[BC_PBLOCK_SIZE + STORE_MAX_PROG], back[BC_PBLOCK_SIZE + STORE_MAX_PROG];
    uint32_t ss, off, seq = st->seq + 1u, n;
    int target = st->slot == 0 ? 1 : 0;
    BC_TRY(check_geometry(f));
    if (seq == 0) seq = 1; /* 0 is reserved for the factory defaults */
    n = prog_len(f);
    memset(buf, 0xFF, sizeof buf);
    BC_TRY(bc_pblock_encode(p, seq, buf, sizeof buf));
    ss = bc_store_slot_size(f);
    off = (uint32_t)target * ss;
    BC_TRY(bc_flash_erase(f, off, ss));
    BC_TRY(bc_flash_prog(f, off, buf, n));
    BC_TRY(bc_flash_sync(f));
    BC_TRY(bc_flash_read(f, off, back, n));
    if (memcmp(buf, back, n) != 0) return BC_ERR_IO;
    st->params = *p;
    st->seq = seq;
    st->slot = target;
    st->slot_err[target] = BC_OK; /* INFO reports what is on flash now, not what boot found */
    st->factory = 0;
    return BC_OK;
}
