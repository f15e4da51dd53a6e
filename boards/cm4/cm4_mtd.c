/* Parameter flash on an MTD partition (SPI NOR or NAND: MEMGETINFO, MEMERASE,
 * page programs; NAND's bad blocks skipped) or an eMMC partition (512 B
 * blocks; erase = 0xFF fill; read back with O_DIRECT). */
#include <errno.h>
#include <fcntl.h>
#include <sys/ioctl.h>

#include <mtd/mtd-user.h>
#include <stdio.h>
#include <string.h>

#include "param_store.h"

#include "cm4.h"

/* NAND: the good erase blocks, in order, make the region. */
static int map_good_blocks(cm4_mtd *m, const struct mtd_info_user *mi, bc_flash *out)
{
    uint32_t b, n = mi->size / mi->erasesize;
    m->nand = 1;
    for (b = 0; b < n && m->ngood < CM4_MTD_MAX_BLOCKS; b++) {
        loff_t off = (loff_t)b * mi->erasesize;
        int r = m->sys->ioctl(m->fd, MEMGETBADBLOCK, &off);
        if (r < 0) return BC_ERR_IO;
        if (r > 0)
            m->nbad++;
        else
            m->good[m->ngood++] = b;
    }
    out->size = m->ngood * mi->erasesize;
    return BC_OK;
}

int cm4_mtd_open(cm4_mtd *m, const cm4_sys *sys, const char *dev, int emmc, uint32_t emmc_size, bc_flash *out)
{
    memset(m, 0, sizeof *m);
    m->sys = sys;
    m->emmc = emmc;
    m->dfd = -1;
    m->fd = sys->open(dev, O_RDWR);
    if (m->fd < 0) return BC_ERR_IO;
    out->ops = &cm4_mtd_ops;
    out->ctx = m;
    if (emmc) {
        out->size = emmc_size;
        out->erase_size = out->prog_size = 512;
        m->erase = m->prog = 512;
        m->size = emmc_size;
        m->dfd = sys->open(dev, O_RDONLY | O_DIRECT); /* refused (EINVAL) where the file system has none */
        return BC_OK;
    }
    {
        struct mtd_info_user mi;
        memset(&mi, 0, sizeof mi);
        if (sys->ioctl(m->fd, MEMGETINFO, &mi) < 0 || mi.erasesize == 0 || mi.writesize == 0)
            return BC_ERR_FORMAT;
        out->size = mi.size;
        out->erase_size = mi.erasesize;
        out->prog_size = mi.writesize;
        m->erase = mi.erasesize;
        if (mi.type == MTD_NANDFLASH || mi.type == MTD_MLCNANDFLASH) BC_TRY(map_good_blocks(m, &mi, out));
    }
    m->size = out->size;
    m->prog = out->prog_size;
    return BC_OK;
}

void cm4_mtd_close(cm4_mtd *m)
{
    if (m->dfd >= 0) m->sys->close(m->dfd);
    if (m->fd >= 0) m->sys->close(m->fd);
    m->fd = m->dfd = -1;
}

int cm4_flash_layout(const bc_flash *f, const char *dev, char *msg, size_t cap)
{
    const uint32_t slot = bc_store_slot_size(f);
    if (2u * slot <= f->size) return BC_OK;
    snprintf(msg, cap,
             "%s: the parameter region has %u B (%u erase blocks of %u B); its two slots need %u B "
             "(each slot is a whole erase block): use a partition of at least %u B, or a flash with smaller "
             "erase blocks",
             dev, f->size, f->erase_size ? f->size / f->erase_size : 0u, f->erase_size, 2u * slot, 2u * slot);
    return BC_ERR_BOUNDS;
}

static int all_io(cm4_mtd *m, int wr, void *buf, uint32_t n, uint32_t off)
{
    uint32_t done = 0;
    while (done < n) {
        ssize_t r = wr ? m->sys->pwrite(m->fd, (const uint8_t *)buf + done, n - done, (off_t)(off + done))
                       : m->sys->pread(m->fd, (uint8_t *)buf + done, n - done, (off_t)(off + done));
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) return BC_ERR_IO; /* partial transfers continue; 0 or an error ends it */
        done += (uint32_t)r;
    }
    return BC_OK;
}

/* A region offset's device offset: NAND maps region block i onto the i-th good block. */
static uint32_t phys(const cm4_mtd *m, uint32_t off)
{
    return m->nand ? m->good[off / m->erase] * m->erase + off % m->erase : off;
}

/* Reads or writes [off, off + n) of the region, a piece per erase block (NAND blocks are not contiguous). */
static int region_io(cm4_mtd *m, int wr, uint8_t *buf, uint32_t n, uint32_t off)
{
    while (n) {
        const uint32_t in_block = m->erase - off % m->erase, k = n < in_block ? n : in_block;
        BC_TRY(all_io(m, wr, buf, k, phys(m, off)));
        buf += k;
        off += k;
        n -= k;
    }
    return BC_OK;
}

/* eMMC: reads through the O_DIRECT descriptor, whole aligned 512 B blocks into the bounce buffer. */
static int direct_read(cm4_mtd *m, uint32_t off, uint8_t *buf, uint32_t n)
{
    while (n) {
        const uint32_t start = off / 512u * 512u, skip = off - start;
        const uint32_t whole = (skip + n + 511u) / 512u * 512u; /* the blocks that hold the rest */
        const uint32_t len = whole < sizeof m->bounce ? whole : (uint32_t)sizeof m->bounce;
        const uint32_t k = len - skip < n ? len - skip : n;
        uint32_t done = 0;
        while (done < len) {
            ssize_t r = m->sys->pread(m->dfd, m->bounce + done, len - done, (off_t)(start + done));
            if (r < 0 && errno == EINTR) continue;
            if (r <= 0) return BC_ERR_IO;
            done += (uint32_t)r;
        }
        memcpy(buf, m->bounce + skip, k);
        buf += k;
        off += k;
        n -= k;
    }
    return BC_OK;
}

/* [off, off + n) within the region, off a multiple of `align` (hal.h's contract;
 * tests/firmware/hal_contract.h): past the end a NAND offset would index past the good-block map, an eMMC
 * write land beyond the partition. */
static int in_region(const cm4_mtd *m, uint32_t off, uint32_t n, uint32_t align)
{
    return off <= m->size && n <= m->size - off && off % align == 0;
}

static int m_read(void *ctx, uint32_t off, void *buf, uint32_t n)
{
    cm4_mtd *m = ctx;
    if (!in_region(m, off, n, 1)) return BC_ERR_BOUNDS;
    if (m->emmc && m->dfd >= 0) return direct_read(m, off, buf, n);
    return region_io(m, 0, buf, n, off);
}
static int m_prog(void *ctx, uint32_t off, const void *buf, uint32_t n)
{
    cm4_mtd *m = ctx;
    if (!in_region(m, off, n, m->prog)) return BC_ERR_BOUNDS;
    return region_io(m, 1, (uint8_t *)(uintptr_t)buf, n, off);
}
static int m_erase(void *ctx, uint32_t off, uint32_t n)
{
    cm4_mtd *m = ctx;
    if (!in_region(m, off, n, m->erase) || n % m->erase) return BC_ERR_BOUNDS;
    if (m->emmc) {
        uint8_t ff[512];
        uint32_t k;
        memset(ff, 0xFF, sizeof ff);
        for (k = 0; k < n; k += 512) BC_TRY(all_io(m, 1, ff, 512, off + k));
        return BC_OK;
    }
    while (n) { /* a block at a time: NAND's good blocks are not contiguous */
        struct erase_info_user e;
        const uint32_t k = n < m->erase ? n : m->erase;
        e.start = phys(m, off);
        e.length = k;
        if (m->sys->ioctl(m->fd, MEMERASE, &e) < 0) return BC_ERR_IO;
        off += k;
        n -= k;
    }
    return BC_OK;
}
static int m_sync(void *ctx)
{
    cm4_mtd *m = ctx;
    return m->sys->fsync(m->fd) < 0 && errno != EINVAL ? BC_ERR_IO
                                                       : BC_OK; /* MTD char devices write through */
}

const bc_flash_ops cm4_mtd_ops = {m_read, m_prog, m_erase, m_sync};
