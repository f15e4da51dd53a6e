/* Parameter flash on an MTD partition (SPI NOR: MEMGETINFO, MEMERASE,
 * page programs) or an eMMC partition (512 B blocks; erase = 0xFF fill). */
#include <errno.h>
#include <fcntl.h>
#include <sys/ioctl.h>

#include <mtd/mtd-user.h>
#include <string.h>

#include "cm4.h"

int cm4_mtd_open(cm4_mtd *m, const cm4_sys *sys, const char *dev, int emmc, uint32_t emmc_size, bc_flash *out)
{
    memset(m, 0, sizeof *m);
    m->sys = sys;
    m->emmc = emmc;
    m->fd = sys->open(dev, O_RDWR);
    if (m->fd < 0) return BC_ERR_IO;
    out->ops = &cm4_mtd_ops;
    out->ctx = m;
    if (emmc) {
        out->size = emmc_size;
        out->erase_size = out->prog_size = 512;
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
    }
    return BC_OK;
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

static int m_read(void *ctx, uint32_t off, void *buf, uint32_t n)
{
    return all_io(ctx, 0, buf, n, off);
}
static int m_prog(void *ctx, uint32_t off, const void *buf, uint32_t n)
{
    return all_io(ctx, 1, (void *)(uintptr_t)buf, n, off);
}
static int m_erase(void *ctx, uint32_t off, uint32_t n)
{
    cm4_mtd *m = ctx;
    if (m->emmc) {
        uint8_t ff[512];
        uint32_t k;
        memset(ff, 0xFF, sizeof ff);
        for (k = 0; k < n; k += 512) BC_TRY(all_io(m, 1, ff, 512, off + k));
        return BC_OK;
    }
    {
        struct erase_info_user e;
        e.start = off;
        e.length = n;
        return m->sys->ioctl(m->fd, MEMERASE, &e) < 0 ? BC_ERR_IO : BC_OK;
    }
}
static int m_sync(void *ctx)
{
    cm4_mtd *m = ctx;
    return m->sys->fsync(m->fd) < 0 && errno != EINVAL ? BC_ERR_IO
                                                       : BC_OK; /* MTD char devices write through */
}

const bc_flash_ops cm4_mtd_ops = {m_read, m_prog, m_erase, m_sync};
