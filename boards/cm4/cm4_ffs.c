/* The link as a USB FunctionFS function (docs/SPEC-link.md, "USB"): one
 * vendor-specific interface, bulk OUT ep1 (host -> board) and bulk IN ep2.
 * FunctionFS endpoint files cannot be polled, so a reader thread moves the
 * OUT bytes into a pipe that read() polls with its timeout; IN writes are
 * non-blocking with a bounded retry, so a host that stops reading cannot
 * stall the frame loop. */
#include <errno.h>
#include <fcntl.h>
#include <linux/usb/functionfs.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "ballcal/bc_le.h"
#include "ballcal/bc_usb.h"
#include "cm4.h"

static void put8(uint8_t *b, size_t *o, uint32_t v)
{
    b[(*o)++] = (uint8_t)v;
}

/* interface + two bulk endpoints, at one max packet size */
static void iface(uint8_t *b, size_t *o, uint32_t mps)
{
    put8(b, o, 9); /* USB_DT_INTERFACE_SIZE */
    put8(b, o, 4); /* USB_DT_INTERFACE */
    put8(b, o, 0);
    put8(b, o, 0);
    put8(b, o, 2);
    put8(b, o, BC_USB_INTERFACE_CLASS);
    put8(b, o, 0);
    put8(b, o, 0);
    put8(b, o, 1); /* iInterface: string 1 */
    put8(b, o, 7); /* endpoint, OUT */
    put8(b, o, 5);
    put8(b, o, 0x01);
    put8(b, o, 2); /* bulk */
    bc_le_put16(b, o, mps);
    put8(b, o, 0);
    put8(b, o, 7); /* endpoint, IN */
    put8(b, o, 5);
    put8(b, o, 0x82);
    put8(b, o, 2);
    bc_le_put16(b, o, mps);
    put8(b, o, 0);
}

size_t cm4_ffs_descriptors(uint8_t *out, size_t cap)
{
    size_t o = 0, len;
    if (cap < 16 + 2 * 23) return 0;
    bc_le_put32(out, &o, FUNCTIONFS_DESCRIPTORS_MAGIC_V2);
    bc_le_put32(out, &o, 0); /* length, filled below */
    bc_le_put32(out, &o, FUNCTIONFS_HAS_FS_DESC | FUNCTIONFS_HAS_HS_DESC);
    bc_le_put32(out, &o, 3); /* fs count */
    bc_le_put32(out, &o, 3); /* hs count */
    iface(out, &o, BC_USB_BULK_MPS_FS);
    iface(out, &o, BC_USB_BULK_MPS_HS);
    len = o;
    o = 4;
    bc_le_put32(out, &o, (uint32_t)len);
    return len;
}

static size_t strings(uint8_t *out)
{
    static const char name[] = "ballcal link";
    size_t o = 0;
    bc_le_put32(out, &o, FUNCTIONFS_STRINGS_MAGIC);
    bc_le_put32(out, &o, (uint32_t)(16 + 2 + sizeof name));
    bc_le_put32(out, &o, 1); /* str_count */
    bc_le_put32(out, &o, 1); /* lang_count */
    bc_le_put16(out, &o, 0x0409);
    memcpy(out + o, name, sizeof name);
    return o + sizeof name;
}

static int write_all(const cm4_sys *sys, int fd, const uint8_t *b, size_t n)
{
    size_t done = 0;
    while (done < n) {
        ssize_t w = sys->write(fd, b + done, n - done);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) return BC_ERR_IO;
        done += (size_t)w;
    }
    return BC_OK;
}

static void *reader(void *arg)
{
    cm4_ffs *f = arg;
    uint8_t buf[8 * BC_USB_BULK_MPS_HS];
    while (!f->stop) {
        ssize_t n = f->sys->read(f->ep_out, buf, sizeof buf);
        if (n > 0) {
            if (write_all(f->sys, f->pipe_wr, buf, (size_t)n)) f->lost = 1;
            continue;
        }
        if (n < 0 && errno == EINTR) continue;
        /* ESHUTDOWN (host disabled the function), EAGAIN, or an error: wait for the host */
        if (n < 0 && errno != EAGAIN) f->lost = 1;
        {
            struct timespec d = {0, 5 * 1000 * 1000};
            nanosleep(&d, NULL);
        }
    }
    return NULL;
}

int cm4_ffs_open(cm4_ffs *f, const cm4_sys *sys, const char *dir)
{
    char path[256];
    uint8_t d[128], s[64];
    int p[2];
    size_t n;
    memset(f, 0, sizeof *f);
    f->sys = sys;
    f->ep0 = f->ep_out = f->ep_in = f->pipe_rd = f->pipe_wr = -1;
    snprintf(path, sizeof path, "%s/ep0", dir);
    f->ep0 = sys->open(path, O_RDWR);
    if (f->ep0 < 0) return BC_ERR_IO;
    n = cm4_ffs_descriptors(d, sizeof d);
    BC_TRY(write_all(sys, f->ep0, d, n));
    BC_TRY(write_all(sys, f->ep0, s, strings(s)));
    snprintf(path, sizeof path, "%s/ep1", dir);
    f->ep_out = sys->open(path, O_RDONLY);
    snprintf(path, sizeof path, "%s/ep2", dir);
    f->ep_in = sys->open(path, O_WRONLY | O_NONBLOCK);
    if (f->ep_out < 0 || f->ep_in < 0 || pipe(p) != 0) return BC_ERR_IO;
    f->pipe_rd = p[0];
    f->pipe_wr = p[1];
    if (pthread_create(&f->reader, NULL, reader, f) != 0) return BC_ERR_IO;
    f->reader_running = 1;
    return BC_OK;
}

void cm4_ffs_close(cm4_ffs *f)
{
    f->stop = 1;
    if (f->ep_out >= 0) f->sys->close(f->ep_out); /* ends a blocked read */
    if (f->reader_running) pthread_join(f->reader, NULL);
    if (f->ep_in >= 0) f->sys->close(f->ep_in);
    if (f->ep0 >= 0) f->sys->close(f->ep0);
    if (f->pipe_rd >= 0) close(f->pipe_rd);
    if (f->pipe_wr >= 0) close(f->pipe_wr);
    f->ep0 = f->ep_out = f->ep_in = f->pipe_rd = f->pipe_wr = -1;
    f->reader_running = 0;
}

static int l_read(void *ctx, uint8_t *buf, uint32_t cap, uint32_t timeout_ms)
{
    cm4_ffs *f = ctx;
    struct pollfd p;
    ssize_t n;
    int r;
    if (f->lost) {
        f->lost = 0;
        return BC_ERR_IO; /* once per disconnect: the firmware starts a fresh session */
    }
    p.fd = f->pipe_rd;
    p.events = POLLIN;
    p.revents = 0;
    do r = poll(&p, 1, (int)timeout_ms); /* our own pipe */
    while (r < 0 && errno == EINTR);
    if (r <= 0) return 0;
    do n = read(f->pipe_rd, buf, cap);
    while (n < 0 && errno == EINTR);
    return n > 0 ? (int)n : 0;
}

static int l_write(void *ctx, const uint8_t *buf, uint32_t n, uint32_t timeout_ms)
{
    cm4_ffs *f = ctx;
    uint32_t done = 0, waited = 0;
    while (done < n) {
        ssize_t w = f->sys->write(f->ep_in, buf + done, n - done);
        if (w > 0) {
            done += (uint32_t)w;
            continue;
        }
        if (w < 0 && errno == EINTR) continue;
        if (w < 0 && errno == EAGAIN && waited < timeout_ms) {
            struct timespec d = {0, 1000 * 1000};
            nanosleep(&d, NULL);
            waited++;
            continue;
        }
        if (w < 0 && errno == EAGAIN) return BC_ERR_TIMEOUT;
        f->lost = 1;
        return BC_ERR_IO;
    }
    return (int)n;
}

const bc_link_ops cm4_ffs_ops = {l_read, l_write};
