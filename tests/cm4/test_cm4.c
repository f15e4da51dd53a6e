/*
 * The CM4 board's drivers against fakes that behave like the kernel's:
 * V4L2 (QUERYCAP, S_FMT adjusting the format, REQBUFS granting fewer
 * buffers, poll interrupted by EINTR or timing out, DQBUF with EAGAIN, short
 * and error-flagged frames), libgpiod v1 (timeouts, EINTR, edges), and the
 * parameter store on an eMMC partition (a real file through the real
 * syscalls). Built with aarch64-linux-gnu-gcc and run under qemu-aarch64.
 */
#include "bc_test.h"

#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <linux/media-bus-format.h>
#include <linux/media.h>
#include <linux/usb/functionfs.h>
#include <linux/v4l2-subdev.h>
#include <mtd/mtd-user.h>
#include <linux/videodev2.h>
#include <signal.h>
#include <stdio.h>
#include <sys/stat.h>
#include <time.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "ballcal/bc_le.h"
#include "cm4.h"
#include "fw.h"
#include "fw_linux.h"
#include "firmware/hal_contract.h"
#include "param_store.h"
#include "sim_board.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_sensor.h"

static hal_contract_buf hal_w; /* the HAL contract's scratch (tests/firmware/hal_contract.h) */

/* ---- a fake V4L2 driver, with unicam's media graph when `media` is set ----
 * The graph has the video node and one sensor subdevice (/dev/char/81:3) whose source pad the
 * capture format must match at STREAMON (link validation), as unicam in media-controller mode has. */
static struct {
    int media;                       /* /dev/media0 exists */
    uint32_t pad_w, pad_h, pad_code; /* the sensor pad's active format */
    uint32_t only_w, only_h;         /* a sensor with one mode (0: any size) */
    uint32_t w, h, adjust_w, grant, sizeimage_short, force_fmt, pixfmt;
    int streamon_errno;
    int poll_eintr, poll_timeout, dqbuf_eagain, short_frame, error_frame;
    uint8_t mem[4][64 * 48];
    uint64_t ts_us[8]; /* start-of-frame stamps of the next DQBUFs (then 0) */
    int nts, its;
    int queued[4];
    uint32_t seq;
    int streaming;
} fk;

static int f_open(const char *p, int flags)
{
    (void)flags;
    if (!strcmp(p, "/dev/media0")) {
        if (fk.media) return 8;
        errno = ENOENT;
        return -1;
    }
    if (!strcmp(p, "/dev/char/81:3")) return 9;
    return 7;
}
/* The media device and the sensor subdevice. */
static int f_media_ioctl(int fd, unsigned long req, void *arg)
{
    if (fd == 8 && req == MEDIA_IOC_ENUM_ENTITIES) {
        struct media_entity_desc *e = arg;
        const uint32_t after = e->id & ~MEDIA_ENT_ID_FLAG_NEXT;
        if (after >= 2) {
            errno = EINVAL;
            return -1;
        }
        memset(e, 0, sizeof *e);
        e->id = after + 1;
        if (e->id == 1) {
            strcpy(e->name, "unicam-image");
            e->type = MEDIA_ENT_F_IO_V4L;
        } else {
            strcpy(e->name, "imx296 10-001a");
            e->type = MEDIA_ENT_F_CAM_SENSOR;
            e->dev.major = 81;
            e->dev.minor = 3;
        }
        return 0;
    }
    if (fd == 9 && req == VIDIOC_SUBDEV_S_FMT) {
        struct v4l2_subdev_format *sf = arg;
        if (fk.only_w) { /* the sensor adjusts to its one mode, 10-bit */
            sf->format.width = fk.only_w;
            sf->format.height = fk.only_h;
            sf->format.code = MEDIA_BUS_FMT_Y10_1X10;
        }
        fk.pad_w = sf->format.width;
        fk.pad_h = sf->format.height;
        fk.pad_code = sf->format.code;
        return 0;
    }
    errno = ENOTTY;
    return -1;
}
static int f_close(int fd)
{
    (void)fd;
    return 0;
}
static int f_ioctl(int fd, unsigned long req, void *arg)
{
    if (fd == 8 || fd == 9) return f_media_ioctl(fd, req, arg);
    if (req == VIDIOC_QUERYCAP) {
        struct v4l2_capability *c = arg;
        c->capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
        return 0;
    }
    if (req == VIDIOC_S_FMT) {
        struct v4l2_format *f = arg;
        if (fk.adjust_w) f->fmt.pix.width = fk.adjust_w;
        if (fk.force_fmt) f->fmt.pix.pixelformat = fk.force_fmt; /* a driver that offers another format */
        f->fmt.pix.bytesperline = f->fmt.pix.width * (f->fmt.pix.pixelformat == V4L2_PIX_FMT_GREY ? 1u : 2u);
        f->fmt.pix.sizeimage = f->fmt.pix.bytesperline * f->fmt.pix.height - fk.sizeimage_short;
        fk.w = f->fmt.pix.width;
        fk.h = f->fmt.pix.height;
        fk.pixfmt = f->fmt.pix.pixelformat;
        return 0;
    }
    if (req == VIDIOC_REQBUFS) {
        struct v4l2_requestbuffers *r = arg;
        r->count = fk.grant;
        return 0;
    }
    if (req == VIDIOC_QUERYBUF) {
        struct v4l2_buffer *b = arg;
        b->length = sizeof fk.mem[0];
        b->m.offset = b->index * 4096u;
        return 0;
    }
    if (req == VIDIOC_QBUF) {
        struct v4l2_buffer *b = arg;
        fk.queued[b->index] = 1;
        return 0;
    }
    if (req == VIDIOC_STREAMON && fk.streamon_errno) { /* unicam's link validation failing */
        errno = fk.streamon_errno;
        return -1;
    }
    if (req == VIDIOC_STREAMON && fk.media &&
        (fk.pad_w != fk.w || fk.pad_h != fk.h ||
         fk.pad_code != (fk.pixfmt == V4L2_PIX_FMT_GREY ? (uint32_t)MEDIA_BUS_FMT_Y8_1X8 : 0u))) {
        errno = EPIPE; /* the link validation: the sensor pad differs from the capture format */
        return -1;
    }
    if (req == VIDIOC_STREAMON || req == VIDIOC_STREAMOFF) {
        fk.streaming = req == VIDIOC_STREAMON;
        return 0;
    }
    if (req == VIDIOC_DQBUF) {
        struct v4l2_buffer *b = arg;
        uint32_t i;
        if (fk.dqbuf_eagain) {
            fk.dqbuf_eagain--;
            errno = EAGAIN;
            return -1;
        }
        for (i = 0; i < 4; i++)
            if (fk.queued[i]) break;
        if (i == 4 || (fk.nts && fk.its >= fk.nts)) { /* no buffer filled (with a stamp script: none left) */
            errno = EAGAIN;
            return -1;
        }
        fk.queued[i] = 0;
        b->index = i;
        b->sequence = fk.seq++;
        if (fk.its < fk.nts) {
            b->timestamp.tv_sec = (time_t)(fk.ts_us[fk.its] / 1000000u);
            b->timestamp.tv_usec = (suseconds_t)(fk.ts_us[fk.its] % 1000000u);
            fk.its++;
        }
        b->bytesused = fk.w * fk.h;
        if (fk.short_frame) {
            fk.short_frame = 0;
            b->bytesused /= 2;
        }
        if (fk.error_frame) {
            fk.error_frame = 0;
            b->flags |= V4L2_BUF_FLAG_ERROR;
        }
        memset(fk.mem[i], (int)(i + 1), sizeof fk.mem[i]);
        return 0;
    }
    errno = EINVAL;
    return -1;
}
static int f_poll(struct pollfd *p, nfds_t n, int t)
{
    (void)n;
    (void)t;
    if (fk.poll_eintr) {
        fk.poll_eintr--;
        errno = EINTR;
        return -1;
    }
    if (fk.poll_timeout) {
        fk.poll_timeout--;
        return 0;
    }
    p->revents = POLLIN;
    return 1;
}
static void *f_mmap(size_t len, int fd, off_t off)
{
    (void)len;
    (void)fd;
    return fk.mem[off / 4096];
}
static int f_munmap(void *p, size_t len)
{
    (void)p;
    (void)len;
    return 0;
}
static const cm4_sys fake_sys = {f_open, f_close, f_ioctl, f_poll, f_mmap, f_munmap,
                                 NULL,   NULL,    NULL,    NULL,   NULL};

static void fk_reset(void)
{
    memset(&fk, 0, sizeof fk);
    fk.grant = 4;
}

static void start(cm4_v4l2 *v, int expect)
{
    cm4_v4l2_init(v, &fake_sys, "/dev/video0");
    assert_ok(cm4_v4l2_ops.open(v));
    if (expect == 1) {
        assert_ok(cm4_v4l2_ops.set_format(v, 64, 48, 8));
        assert_ok(cm4_v4l2_ops.start(v));
    }
}

static void test_v4l2_stream(void **state)
{
    cm4_v4l2 v;
    bc_frame f;
    uint32_t seq = 99;
    uint64_t ts;
    int k;
    (void)state;
    fk_reset();
    start(&v, 1);
    for (k = 0; k < 10; k++) { /* buffers cycle through the queue */
        assert_ok(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100));
        assert_int_equal(seq, (uint32_t)k);
        assert_int_equal(f.width, 64);
        assert_int_equal(f.stride, 64);
        assert_ok(cm4_v4l2_ops.requeue(&v, &f));
    }
    { /* the firmware holds frames for pairing: up to 3 out of 4, one buffer stays with the driver */
        bc_frame h[3];
        for (k = 0; k < 3; k++) assert_ok(cm4_v4l2_ops.dequeue(&v, &h[k], &seq, &ts, 100));
        assert_err(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100), BC_ERR_BUSY);
        assert_ok(cm4_v4l2_ops.requeue(&v, &h[1])); /* given back in any order */
        assert_ok(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100));
        assert_ok(cm4_v4l2_ops.requeue(&v, &h[0]));
        assert_ok(cm4_v4l2_ops.requeue(&v, &h[2]));
        assert_ok(cm4_v4l2_ops.requeue(&v, &f));
        assert_err(cm4_v4l2_ops.requeue(&v, &f), BC_ERR_ARG); /* not given back twice */
    }
    assert_ok(cm4_v4l2_ops.stop(&v));
    assert_int_equal(fk.streaming, 0);
}

static void test_v4l2_media_graph(void **state)
{
    cm4_v4l2 v;
    (void)state;
    /* a sensor pad left at its own mode (1456x1088 10-bit) fails STREAMON unless it is set */
    fk_reset();
    fk.media = 1;
    fk.pad_w = 1456;
    fk.pad_h = 1088;
    fk.pad_code = MEDIA_BUS_FMT_Y10_1X10;
    cm4_v4l2_init(&v, &fake_sys, "/dev/video0");
    v.media = "/dev/media0";
    assert_ok(cm4_v4l2_ops.open(&v));
    assert_ok(cm4_v4l2_ops.set_format(&v, 64, 48, 8));
    assert_int_equal(fk.pad_w, 64); /* set through the subdevice found in the graph */
    assert_int_equal(fk.pad_h, 48);
    assert_int_equal(fk.pad_code, MEDIA_BUS_FMT_Y8_1X8);
    assert_string_equal(v.sensor, "imx296 10-001a");
    assert_ok(cm4_v4l2_ops.start(&v));
    assert_ok(cm4_v4l2_ops.stop(&v));
    /* without the media device named, the same graph fails at STREAMON, and says why */
    fk_reset();
    fk.media = 1;
    fk.pad_w = 1456;
    fk.pad_h = 1088;
    cm4_v4l2_init(&v, &fake_sys, "/dev/video0");
    assert_ok(cm4_v4l2_ops.open(&v));
    assert_ok(cm4_v4l2_ops.set_format(&v, 64, 48, 8));
    assert_err(cm4_v4l2_ops.start(&v), BC_ERR_IO);
    assert_non_null(strstr(v.err, "VIDIOC_STREAMON: Broken pipe: the media graph's link validation failed"));
    cm4_v4l2_ops.stop(&v);
    /* a sensor with one mode: refused at set_format, naming the sensor and what it offers */
    fk_reset();
    fk.media = 1;
    fk.only_w = 1456;
    fk.only_h = 1088;
    cm4_v4l2_init(&v, &fake_sys, "/dev/video0");
    v.media = "/dev/media0";
    assert_ok(cm4_v4l2_ops.open(&v));
    assert_err(cm4_v4l2_ops.set_format(&v, 64, 48, 8), BC_ERR_FORMAT);
    assert_non_null(
        strstr(v.err, "sensor 'imx296 10-001a' (/dev/char/81:3) offers 1456x1088 media bus code 0x200a"));
    cm4_v4l2_ops.stop(&v);
    /* no media controller (ENOENT): S_FMT on the video node is all there is */
    fk_reset();
    cm4_v4l2_init(&v, &fake_sys, "/dev/video0");
    v.media = "/dev/media0";
    assert_ok(cm4_v4l2_ops.open(&v));
    assert_ok(cm4_v4l2_ops.set_format(&v, 64, 48, 8));
    assert_ok(cm4_v4l2_ops.start(&v));
    assert_ok(cm4_v4l2_ops.stop(&v));
}

static void test_v4l2_eintr_eagain_timeout(void **state)
{
    cm4_v4l2 v;
    bc_frame f;
    uint32_t seq;
    uint64_t ts;
    (void)state;
    fk_reset();
    start(&v, 1);
    fk.poll_eintr = 3;
    fk.dqbuf_eagain = 2;
    assert_ok(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100)); /* retried through both */
    assert_ok(cm4_v4l2_ops.requeue(&v, &f));
    fk.poll_timeout = 1;
    assert_err(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 10), BC_ERR_TIMEOUT);
    fk.short_frame = 1; /* bytesused below the format: refused, the buffer requeued */
    assert_err(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100), BC_ERR_FORMAT);
    assert_non_null(strstr(v.err, "bytes of"));
    fk.error_frame = 1;
    assert_err(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100), BC_ERR_FORMAT);
    assert_ok(cm4_v4l2_ops.dequeue(&v, &f, &seq, &ts, 100)); /* and the stream goes on */
    assert_ok(cm4_v4l2_ops.requeue(&v, &f));
    cm4_v4l2_ops.stop(&v);
}

static void test_v4l2_format_refusals(void **state)
{
    cm4_v4l2 v;
    (void)state;
    fk_reset();
    fk.adjust_w = 60; /* the driver adjusts the width */
    start(&v, 0);
    assert_err(cm4_v4l2_ops.set_format(&v, 64, 48, 8), BC_ERR_FORMAT);
    assert_non_null(strstr(v.err, "driver offers 60x48"));
    fk_reset();
    fk.force_fmt = V4L2_PIX_FMT_YUYV; /* 2 bytes a pixel, enough bytes per line: still not mono */
    start(&v, 0);
    assert_err(cm4_v4l2_ops.set_format(&v, 64, 48, 8), BC_ERR_FORMAT);
    assert_non_null(strstr(v.err, "driver offers 64x48 'YUYV', not 64x48 8-bit mono 'GREY'"));
    fk_reset();
    fk.force_fmt = V4L2_PIX_FMT_Y16; /* asked for Y10: another depth is the wrong pixels too */
    start(&v, 0);
    assert_err(cm4_v4l2_ops.set_format(&v, 32, 48, 10), BC_ERR_FORMAT);
    assert_non_null(strstr(v.err, "'Y16 ', not 32x48 10-bit mono 'Y10 '"));
    fk_reset(); /* the format unicam gives a 10-bit mono sensor is taken */
    start(&v, 0);
    assert_ok(cm4_v4l2_ops.set_format(&v, 32, 48, 10));
    fk_reset();
    fk.sizeimage_short = 10; /* sizeimage smaller than the rows */
    start(&v, 0);
    assert_err(cm4_v4l2_ops.set_format(&v, 64, 48, 8), BC_ERR_FORMAT);
    fk_reset();
    fk.streamon_errno = EPIPE; /* media-controller mode, the sensor pad not set (issue 23 item 2) */
    start(&v, 0);
    assert_ok(cm4_v4l2_ops.set_format(&v, 64, 48, 8));
    assert_err(cm4_v4l2_ops.start(&v), BC_ERR_IO);
    assert_non_null(strstr(v.err, "VIDIOC_STREAMON: Broken pipe: the media graph's link validation failed"));
    fk_reset();
    fk.grant = 1; /* one buffer only */
    start(&v, 0);
    assert_ok(cm4_v4l2_ops.set_format(&v, 64, 48, 8));
    assert_err(cm4_v4l2_ops.start(&v), BC_ERR_IO);
    assert_non_null(strstr(v.err, "at least 2"));
}

static uint64_t fixed_now(void *ctx)
{
    return *(const uint64_t *)ctx;
}
static const bc_clock_ops fixed_clock = {fixed_now};

#ifndef BC_GPIOD_V2 /* the v1 fake: on v2 these tests are not built */
/* ---- libgpiod v1 fake ---- */
static int g_wait_result, g_wait_errno;
static struct gpiod_chip *g_open(const char *n)
{
    (void)n;
    return (struct gpiod_chip *)&g_wait_result;
}
static void g_close(struct gpiod_chip *c)
{
    (void)c;
}
static struct gpiod_line *g_line(struct gpiod_chip *c, unsigned o)
{
    (void)c;
    return (struct gpiod_line *)(uintptr_t)(o + 1u);
}
static struct gpiod_line_request_config g_req_cfg[2]; /* the input's and the output's requests */
static int g_req(struct gpiod_line *l, const struct gpiod_line_request_config *cfg, int v)
{
    (void)v;
    g_req_cfg[(uintptr_t)l == 28u] = *cfg; /* line 27 is the strobe (offset + 1) */
    return 0;
}
static const int *g_queue; /* set: the kernel's event queue, these edges in turn (then empty) */
static size_t g_queue_n, g_queue_i;
static int g_wait(struct gpiod_line *l, const struct timespec *t)
{
    (void)l;
    (void)t;
    if (g_queue) return g_queue_i < g_queue_n;
    errno = g_wait_errno;
    return g_wait_result;
}
static int g_event_type = GPIOD_LINE_EVENT_RISING_EDGE;
static uint64_t g_event_us = 12345678u; /* the next edge's kernel timestamp */
static int g_fall_first;                /* 1: a falling edge 10 us before the next one is read first */
static int g_read(struct gpiod_line *l, struct gpiod_line_event *ev)
{
    (void)l;
    if (g_fall_first) { /* a real line falls between two rising edges */
        g_fall_first = 0;
        ev->event_type = GPIOD_LINE_EVENT_FALLING_EDGE;
        ev->ts.tv_sec = (time_t)((g_event_us - 10u) / 1000000u);
        ev->ts.tv_nsec = (long)((g_event_us - 10u) % 1000000u) * 1000L;
        return 0;
    }
    ev->event_type = g_queue ? g_queue[g_queue_i++] : g_event_type;
    ev->ts.tv_sec = (time_t)(g_event_us / 1000000u);
    ev->ts.tv_nsec = (long)(g_event_us % 1000000u) * 1000L;
    return 0;
}
static int g_pulses;
static uint64_t g_active_ns, g_width_ns; /* the strobe's active time, as the line saw it */
static uint64_t g_mono_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}
static int g_set(struct gpiod_line *l, int v)
{
    (void)l;
    g_pulses += v;
    if (v)
        g_active_ns = g_mono_ns();
    else
        g_width_ns = g_mono_ns() - g_active_ns;
    return 0;
}
static const cm4_gpiod_api fake_gpiod = {g_open, g_close, g_line, g_req, g_wait, g_read, g_set};

static void test_gpiod_trigger(void **state)
{
    cm4_gpio g;
    uint64_t ts = 0;
    (void)state;
    g_event_us = 12345678u;
    assert_ok(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, NULL));
    g_wait_result = 0;
    assert_err(cm4_trigger_ops.wait(&g, 5, &ts), BC_ERR_TIMEOUT);
    g_wait_result = -1;
    g_wait_errno = EINTR;
    assert_err(cm4_trigger_ops.wait(&g, 5, &ts), BC_ERR_TIMEOUT); /* a signal: back to the loop */
    g_wait_errno = EIO;
    assert_err(cm4_trigger_ops.wait(&g, 5, &ts), BC_ERR_IO);
    g_wait_result = 1;
    assert_ok(cm4_trigger_ops.wait(&g, 5, &ts));
    assert_int_equal(ts, 12345678u);
    assert_ok(cm4_trigger_ops.pulse(&g, 10));
    assert_int_equal(g_pulses, 1);
    { /* never shorter than asked: the width is the Pi Global Shutter camera's exposure */
        static const uint32_t widths[] = {10, 100, 150, 1000, 5000};
        size_t k;
        for (k = 0; k < sizeof widths / sizeof widths[0]; k++) {
            assert_ok(cm4_trigger_ops.pulse(&g, widths[k]));
            assert_true(g_width_ns >= (uint64_t)widths[k] * 1000u);
            assert_true(g.last_width_ns >= (uint64_t)widths[k] * 1000u);
        }
        assert_int_equal(g_pulses, 6);
    }
    /* the defaults: rising edges (both requested, so that drops show), no bias flag, an active-high strobe */
    assert_int_equal(g_req_cfg[0].request_type, GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES);
    assert_int_equal(g_req_cfg[0].flags, 0);
    assert_int_equal(g_req_cfg[1].request_type, GPIOD_LINE_REQUEST_DIRECTION_OUTPUT);
    assert_int_equal(g_req_cfg[1].flags, 0);
    g_event_type = GPIOD_LINE_EVENT_FALLING_EDGE; /* not the edge asked for */
    assert_err(cm4_trigger_ops.wait(&g, 5, &ts), BC_ERR_TIMEOUT);
    cm4_gpio_close(&g);
    {
        /* an open-collector stage output (pull-up, falling edges) and the Pi Global Shutter camera's
         * active-low trigger input (issue 23 item 6) */
        const cm4_gpio_cfg oc = {CM4_EDGE_FALLING, CM4_BIAS_PULL_UP, 1, NULL, 0, 0, 0, 0};
        assert_ok(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, &oc));
        assert_int_equal(g_req_cfg[0].request_type, GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES);
        assert_int_equal(g_req_cfg[0].flags, GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP);
        assert_int_equal(g_req_cfg[1].flags, GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW);
        assert_ok(cm4_trigger_ops.wait(&g, 5, &ts)); /* a falling edge now triggers */
        g_event_type = GPIOD_LINE_EVENT_RISING_EDGE;
        assert_err(cm4_trigger_ops.wait(&g, 5, &ts), BC_ERR_TIMEOUT);
        cm4_gpio_close(&g);
    }
}

/* The kernel's queue of 16 edge events drops what does not fit, and libgpiod v1 says nothing: a break in
 * the rising/falling alternation is counted as a lost edge (STATS trigger_overflow) (issue 23 item 6). */
static void test_gpiod_dropped_edges_counted(void **state)
{
    static const int seq[] = {GPIOD_LINE_EVENT_RISING_EDGE,  GPIOD_LINE_EVENT_FALLING_EDGE,
                              GPIOD_LINE_EVENT_RISING_EDGE,  GPIOD_LINE_EVENT_RISING_EDGE, /* F dropped */
                              GPIOD_LINE_EVENT_FALLING_EDGE, GPIOD_LINE_EVENT_FALLING_EDGE /* R dropped */};
    cm4_gpio g;
    uint64_t ts = 0;
    size_t k;
    int triggers = 0;
    (void)state;
    assert_ok(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, NULL));
    g_queue = seq;
    g_queue_n = sizeof seq / sizeof seq[0];
    g_queue_i = 0;
    for (k = 0; k < g_queue_n; k++) triggers += cm4_trigger_ops.wait(&g, 5, &ts) == BC_OK;
    assert_int_equal(g_queue_i, g_queue_n); /* every edge read */
    assert_int_equal(triggers, 3);          /* the rising edges */
    assert_non_null(cm4_trigger_ops.lost);
    assert_int_equal(cm4_trigger_ops.lost(&g), 2);
    cm4_gpio_close(&g);
    g_queue = NULL;
    g_event_type = GPIOD_LINE_EVENT_RISING_EDGE;
    g_wait_result = 0;
}

/* A file's whole text ("" when absent). */
static const char *slurp(const char *path)
{
    static char buf[64];
    FILE *f = fopen(path, "r");
    size_t n = 0;
    buf[0] = '\0';
    if (f) {
        n = fread(buf, 1, sizeof buf - 1, f);
        fclose(f);
    }
    buf[n] = '\0';
    return buf;
}

/* The hardware-PWM strobe through sysfs (a directory laid out as /sys/class/pwm): the order the kernel
 * accepts, the period and width in ns, the polarity, and off at close; a pulse wider than the period is
 * refused with a message. */
static void test_pwm_strobe(void **state)
{
    char root[] = "/tmp/bc_pwm_XXXXXX", path[256];
    static const char *const attrs[] = {"export", "pwm1/enable", "pwm1/period", "pwm1/duty_cycle",
                                        "pwm1/polarity"};
    cm4_gpio_cfg cfg = {CM4_EDGE_RISING, CM4_BIAS_AS_IS, 1, NULL, 0, 1, 15, 5000};
    cm4_gpio g;
    size_t k;
    (void)state;
    assert_non_null(mkdtemp(root));
    snprintf(path, sizeof path, "%s/pwmchip0", root);
    assert_int_equal(mkdir(path, 0700), 0);
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1", root);
    assert_int_equal(mkdir(path, 0700), 0);
    for (k = 0; k < sizeof attrs / sizeof attrs[0]; k++) {
        FILE *f;
        snprintf(path, sizeof path, "%s/pwmchip0/%s", root, attrs[k]);
        f = fopen(path, "w");
        assert_non_null(f);
        fputs(k == 3 ? "90000000" : "0", f); /* a duty above the new period, left by a previous user */
        fclose(f);
    }
    cfg.pwm_root = root;
    g_pulses = 0;
    assert_ok(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, &cfg));
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1/period", root);
    assert_string_equal(slurp(path), "66666666"); /* 15 Hz in ns */
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1/duty_cycle", root);
    assert_string_equal(slurp(path), "5000000");
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1/polarity", root);
    assert_string_equal(slurp(path), "inversed"); /* the Pi Global Shutter camera: active-low */
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1/enable", root);
    assert_string_equal(slurp(path), "1");
    assert_ok(cm4_trigger_ops.pulse(&g, 100)); /* the PWM clocks the camera: no GPIO pulse */
    assert_int_equal(g_pulses, 0);
    cm4_gpio_close(&g);
    assert_string_equal(slurp(path), "0");
    cfg.pwm_width_us = 70000; /* longer than a 15 Hz period */
    assert_err(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, &cfg), BC_ERR_BOUNDS);
    assert_non_null(strstr(g.err, "does not fit"));
    cfg.pwm_width_us = 5000;
    cfg.pwm_channel = 3; /* not exported, and export cannot make it here */
    snprintf(path, sizeof path, "%s/pwmchip0/export", root);
    assert_int_equal(unlink(path), 0);
    assert_err(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, &cfg), BC_ERR_IO);
    assert_non_null(strstr(g.err, "export"));
    for (k = 1; k < sizeof attrs / sizeof attrs[0]; k++) {
        snprintf(path, sizeof path, "%s/pwmchip0/%s", root, attrs[k]);
        unlink(path);
    }
    snprintf(path, sizeof path, "%s/pwmchip0/pwm1", root);
    rmdir(path);
    snprintf(path, sizeof path, "%s/pwmchip0", root);
    rmdir(path);
    rmdir(root);
}

/* ---- the firmware on the CM4 drivers: a trigger takes the frame stamped in its window, through the real
 * V4L2 and gpiod code (their fakes stamp buffers and edges as the kernel does) ---- */
typedef struct paired_log {
    const bc_fw *fw;
    uint64_t sof[4];
    int n, unpaired;
} paired_log;
static void paired_sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *r, uint32_t proc)
{
    paired_log *p = ctx;
    (void)seq;
    (void)ts;
    (void)err;
    (void)r;
    (void)proc;
    if (!p->fw->paired) {
        p->unpaired++;
        return;
    }
    if (p->n < 4) p->sof[p->n++] = p->fw->paired_sof_us;
}

static void test_fw_pairs_on_cm4_drivers(void **state)
{
    static bc_workspace ws;
    static bc_result res;
    static bc_fw fw;
    cm4_v4l2 cam;
    cm4_gpio gpio;
    bc_board b;
    paired_log log;
    uint64_t now = 40000;
    (void)state;
    fk_reset();
    /* a free-running sensor: three stale frames already in its buffers, then the trigger's, then more */
    {
        static const uint64_t ts[] = {1000, 2000, 3000, 10500, 11500, 30500};
        memcpy(fk.ts_us, ts, sizeof ts);
        fk.nts = 6;
    }
    cm4_v4l2_init(&cam, &fake_sys, "/dev/video0");
    assert_ok(cm4_gpio_open(&gpio, &fake_gpiod, "gpiochip0", 17, 27, NULL));
    memset(&b, 0, sizeof b);
    b.name = "cm4-fake";
    b.sensor = (bc_sensor){&cm4_v4l2_ops, &cam};
    b.trigger = (bc_trigger){&cm4_trigger_ops, &gpio};
    b.clock = (bc_clock){&fixed_clock, &now};
    b.width = 64;
    b.height = 48;
    b.bits = 8;
    b.match_window_us = 5000; /* a trigger at e takes the first frame stamped in [e, e + 5 ms] */
    memset(&fw, 0, sizeof fw);
    memset(&log, 0, sizeof log);
    log.fw = &fw;
    fw.sink = paired_sink;
    fw.sink_ctx = &log;
    assert_ok(bc_fw_init(&fw, &b, &ws, &res));
    g_event_type = GPIOD_LINE_EVENT_RISING_EDGE;
    g_event_us = 10000; /* the stage arrived at 10 ms */
    g_wait_result = 1;
    assert_ok(bc_fw_poll_trigger(&fw, 0));
    g_wait_result = 0;
    assert_ok(bc_fw_poll_sensor(&fw, 0));
    assert_int_equal(log.n, 1);
    assert_int_equal(log.sof[0], 10500); /* not the stale frames at 1, 2, 3 ms */
    assert_int_equal(fw.stat[BC_STAT_EARLY_FRAMES], 3);
    g_event_us = 30000;
    g_wait_result = 1;
    assert_ok(bc_fw_poll_trigger(&fw, 0));
    g_wait_result = 0;
    assert_ok(bc_fw_poll_sensor(&fw, 0));
    assert_int_equal(log.n, 2);
    assert_int_equal(log.sof[1], 30500); /* the frame at 11.5 ms is early for it */
    assert_int_equal(fw.stat[BC_STAT_EARLY_FRAMES], 4);
    assert_int_equal(log.unpaired, 0);
    assert_ok(bc_fw_shutdown(&fw));
    cm4_gpio_close(&gpio);
    g_event_us = 12345678u;
}

/* The fake gpiod line: a falling edge, then the rising one at ts_us (both requested, as the driver asks). */
static void gpiod_edge(void *ctx, uint64_t ts_us)
{
    (void)ctx;
    g_wait_result = 1;
    g_event_us = ts_us;
    g_fall_first = 1;
}

static void test_hal_contract_gpiod(void **state)
{
    cm4_gpio g;
    const bc_trigger t = {&cm4_trigger_ops, &g};
    const char *why;
    (void)state;
    g_event_type = GPIOD_LINE_EVENT_RISING_EDGE;
    assert_ok(cm4_gpio_open(&g, &fake_gpiod, "gpiochip0", 17, 27, NULL));
    g_wait_result = 0; /* no edge until gpiod_edge */
    why = hal_trigger_contract(&t, gpiod_edge, NULL, &hal_w);
    cm4_gpio_close(&g);
    if (why) fail_msg("gpiod: %s", why);
}

#endif /* BC_GPIOD_V2 */

/* ---- the parameter store on an eMMC partition (a file, real syscalls) ---- */
/* An eMMC partition as a 64 KiB file at path, opened by the CM4's flash driver. */
static void open_emmc_file(const char *path, cm4_mtd *m, bc_flash *f)
{
    int fd = open(path, O_RDWR | O_CREAT | O_TRUNC, 0644);
    assert_true(fd >= 0);
    assert_int_equal(ftruncate(fd, 64 * 1024), 0);
    close(fd);
    assert_ok(cm4_mtd_open(m, &cm4_sys_linux, path, 1, 64 * 1024, f));
}

static void test_emmc_store(void **state)
{
    const char *path = "build/cm4_emmc_test.bin";
    cm4_mtd m;
    bc_flash f;
    bc_store st;
    bc_params p;
    (void)state;
    open_emmc_file(path, &m, &f);
    assert_ok(bc_store_boot(&f, &st));
    assert_int_equal(st.factory, 1); /* zeroed medium: no valid slot */
    bc_params_default(&p);
    p.det.min_contrast = 77;
    assert_ok(bc_store_commit(&f, &st, &p));
    assert_ok(bc_store_boot(&f, &st));
    assert_int_equal(st.factory, 0);
    assert_int_equal(st.params.det.min_contrast, 77);
    print_message("      eMMC read-back through O_DIRECT: %s\n",
                  m.dfd >= 0 ? "yes" : "no (not on this file system)");
    cm4_mtd_close(&m);
    unlink(path);
}

/* ---- NAND with a bad block, and a layout that does not fit: a fake MTD in memory ---- */
static struct {
    uint8_t mem[4 * 128 * 1024];
    uint32_t erase, size, type, bad_block;
    int erased_bad, written_bad;
} nd;
static int nd_open(const char *p, int flags)
{
    (void)p;
    (void)flags;
    return 200;
}
static int nd_close(int fd)
{
    (void)fd;
    return 0;
}
static int nd_ioctl(int fd, unsigned long req, void *arg)
{
    (void)fd;
    if (req == MEMGETINFO) {
        struct mtd_info_user *mi = arg;
        memset(mi, 0, sizeof *mi);
        mi->type = (unsigned char)nd.type;
        mi->size = nd.size;
        mi->erasesize = nd.erase;
        mi->writesize = nd.type == MTD_NANDFLASH ? 2048u : 256u;
        return 0;
    }
    if (req == MEMGETBADBLOCK) return *(loff_t *)arg / nd.erase == nd.bad_block;
    if (req == MEMERASE) {
        struct erase_info_user *e = arg;
        if (e->start / nd.erase == nd.bad_block) nd.erased_bad++;
        memset(nd.mem + e->start, 0xFF, e->length);
        return 0;
    }
    errno = ENOTTY;
    return -1;
}
static ssize_t nd_pread(int fd, void *b, size_t n, off_t off)
{
    (void)fd;
    memcpy(b, nd.mem + off, n);
    return (ssize_t)n;
}
static ssize_t nd_pwrite(int fd, const void *b, size_t n, off_t off)
{
    (void)fd;
    if ((uint32_t)off / nd.erase == nd.bad_block) nd.written_bad++;
    memcpy(nd.mem + off, b, n);
    return (ssize_t)n;
}
static int nd_fsync(int fd)
{
    (void)fd;
    return 0;
}
static const cm4_sys nd_sys = {nd_open, nd_close, nd_ioctl, NULL,      NULL,    NULL,
                               NULL,    NULL,     nd_pread, nd_pwrite, nd_fsync};

static void test_nand_bad_block_skipped(void **state)
{
    cm4_mtd m;
    bc_flash f;
    bc_store st;
    bc_params p;
    char msg[320];
    (void)state;
    memset(&nd, 0xFF, sizeof nd.mem);
    nd.type = MTD_NANDFLASH;
    nd.erase = 128u * 1024u;
    nd.size = 4u * nd.erase;
    nd.bad_block = 0; /* the partition's first block is bad */
    nd.erased_bad = nd.written_bad = 0;
    assert_ok(cm4_mtd_open(&m, &nd_sys, "/dev/mtd0", 0, 0, &f));
    assert_int_equal(m.nbad, 1);
    assert_int_equal(f.size, 3u * nd.erase); /* the good blocks only */
    assert_ok(cm4_flash_layout(&f, "/dev/mtd0", msg, sizeof msg));
    assert_ok(bc_store_boot(&f, &st));
    bc_params_default(&p);
    p.det.min_contrast = 55;
    assert_ok(bc_store_commit(&f, &st, &p));
    assert_ok(bc_store_commit(&f, &st, &p)); /* both slots written */
    assert_ok(bc_store_boot(&f, &st));
    assert_int_equal(st.factory, 0);
    assert_int_equal(st.params.det.min_contrast, 55);
    assert_int_equal(nd.erased_bad, 0); /* the bad block was never erased or programmed */
    assert_int_equal(nd.written_bad, 0);
    cm4_mtd_close(&m);
}

static void test_flash_layout_refused(void **state)
{
    cm4_mtd m;
    bc_flash f;
    char msg[320];
    (void)state;
    nd.type = MTD_NORFLASH;
    nd.erase = 64u * 1024u; /* a NOR with 64 KiB erase blocks on a 64 KiB partition */
    nd.size = 64u * 1024u;
    nd.bad_block = 99;
    assert_ok(cm4_mtd_open(&m, &nd_sys, "/dev/mtd0", 0, 0, &f));
    assert_err(cm4_flash_layout(&f, "/dev/mtd0", msg, sizeof msg), BC_ERR_BOUNDS);
    assert_non_null(strstr(msg, "/dev/mtd0: the parameter region has 65536 B (1 erase blocks of 65536 B)"));
    assert_non_null(strstr(msg, "need 131072 B"));
    cm4_mtd_close(&m);
}

/* ---- the HAL's contract (tests/firmware/hal_contract.h, as the sim board's drivers keep it) ---- */

static void test_hal_contract_flash_and_clock(void **state)
{
    const char *path = "build/cm4_hal_emmc.bin";
    const bc_clock clock = bc_linux_clock;
    const char *why;
    cm4_mtd m;
    bc_flash f;
    (void)state;
    open_emmc_file(path, &m, &f); /* eMMC: a block partition */
    why = hal_flash_contract(&f, &hal_w);
    if (why) fail_msg("eMMC: %s", why);
    cm4_mtd_close(&m);
    unlink(path);
    memset(&nd, 0xFF, sizeof nd.mem); /* NAND, its second block bad */
    nd.type = MTD_NANDFLASH;
    nd.erase = 128u * 1024u;
    nd.size = 4u * nd.erase;
    nd.bad_block = 1;
    nd.erased_bad = nd.written_bad = 0;
    assert_ok(cm4_mtd_open(&m, &nd_sys, "/dev/mtd0", 0, 0, &f));
    why = hal_flash_contract(&f, &hal_w);
    if (why) fail_msg("NAND: %s", why);
    assert_int_equal(nd.erased_bad + nd.written_bad, 0);
    cm4_mtd_close(&m);
    memset(&nd, 0xFF, sizeof nd.mem); /* NOR, 64 KiB blocks */
    nd.type = MTD_NORFLASH;
    nd.erase = 64u * 1024u;
    nd.size = 4u * nd.erase;
    nd.bad_block = 99;
    assert_ok(cm4_mtd_open(&m, &nd_sys, "/dev/mtd0", 0, 0, &f));
    why = hal_flash_contract(&f, &hal_w);
    if (why) fail_msg("NOR: %s", why);
    cm4_mtd_close(&m);
    why = hal_clock_contract(&clock, 1, &hal_w);
    if (why) fail_msg("%s", why);
}

static void test_hal_contract_v4l2(void **state)
{
    cm4_v4l2 v;
    const bc_sensor s = {&cm4_v4l2_ops, &v};
    const char *why;
    (void)state;
    fk_reset();
    fk.adjust_w = 64; /* the capture node gives 64 columns whatever is asked: 65 is refused */
    cm4_v4l2_init(&v, &fake_sys, "/dev/video0");
    why = hal_sensor_contract(&s, 64, 48, 8, 65, NULL, NULL, &hal_w); /* the fake sensor free-runs */
    if (why) fail_msg("V4L2: %s", why);
}

static void test_ffs_descriptors(void **state)
{
    uint8_t d[128];
    size_t n = cm4_ffs_descriptors(d, sizeof d), o = 4;
    (void)state;
    assert_int_equal(n, 20 + 2 * 23);
    assert_int_equal(bc_le_get32(d, &o), n); /* the length field */
    assert_int_equal(d[20 + 9 + 2], 0x01);   /* fs: bulk OUT ep1 */
    assert_int_equal(d[20 + 16 + 2], 0x82);  /* fs: bulk IN ep2 */
    assert_int_equal(d[20 + 23 + 9 + 4], 0); /* hs: 512-byte packets */
    assert_int_equal(d[20 + 23 + 9 + 5], 2);
}

/* ---- FunctionFS: a fake ep0/ep1/ep2 that behaves as f_fs does ----
 * ep1 reads and ep2 writes block until the fake host sends or reads (O_NONBLOCK is no help on an
 * enabled endpoint), and only a signal breaks them (EINTR); ep0 reads return the scripted events and
 * stall a pending SETUP when read or written in the wrong direction. */
static pthread_mutex_t ffs_mx = PTHREAD_MUTEX_INITIALIZER;
static struct {
    uint8_t ep0[256];
    size_t ep0_n;
    const char *rd[8]; /* ep1 script: "" = EAGAIN, "!" = EINTR, else the bytes; then it blocks */
    size_t rdlen[8];   /* nonzero: rd[k] is that many bytes of binary (a link frame) */
    int nrd, ird;
    uint8_t in[80 * 1024];
    size_t in_n;
    int eagain_once, shutdown, host_stopped;
    struct usb_functionfs_event ev[8]; /* ep0 events still to read */
    int nev, iev;
    int stalls_in, stalls_out, setup_pending;
} ff;

/* Sleeps 1 ms with the lock released; 0, or -1 when a signal broke the sleep (the fake's EINTR). */
static int ff_wait(void)
{
    struct timespec d = {0, 1000000};
    int r;
    pthread_mutex_unlock(&ffs_mx);
    r = nanosleep(&d, NULL);
    pthread_mutex_lock(&ffs_mx);
    return r;
}
static int ff_open(const char *p, int flags)
{
    size_t n = strlen(p);
    (void)flags;
    return p[n - 1] == '0' ? 100 : p[n - 1] == '1' ? 101 : 102;
}
static int ff_close(int fd)
{
    return fd >= 100 ? 0 : close(fd);
}
static ssize_t ff_read_ep0(void *b, size_t n)
{
    ssize_t r = -1;
    pthread_mutex_lock(&ffs_mx);
    if (n == 1 && ff.setup_pending) { /* the wrong direction for an IN request: stalled */
        ff.setup_pending = 0;
        ff.stalls_in++;
        errno = EL2HLT;
    } else {
        while (ff.iev >= ff.nev && r < 0)
            if (ff_wait() != 0) {
                errno = EINTR;
                pthread_mutex_unlock(&ffs_mx);
                return -1;
            }
        memcpy(b, &ff.ev[ff.iev], sizeof ff.ev[0]);
        ff.setup_pending = ff.ev[ff.iev].type == FUNCTIONFS_SETUP;
        ff.iev++;
        r = (ssize_t)sizeof ff.ev[0];
    }
    pthread_mutex_unlock(&ffs_mx);
    return r;
}
static ssize_t ff_read(int fd, void *b, size_t n)
{
    ssize_t r = -1;
    if (fd == 100) return ff_read_ep0(b, n);
    if (fd != 101) return read(fd, b, n);
    pthread_mutex_lock(&ffs_mx);
    while (ff.ird >= ff.nrd) /* nothing from the host: blocks */
        if (ff_wait() != 0) {
            pthread_mutex_unlock(&ffs_mx);
            errno = EINTR;
            return -1;
        }
    if (ff.rdlen[ff.ird]) {
        r = (ssize_t)(ff.rdlen[ff.ird] < n ? ff.rdlen[ff.ird] : n);
        memcpy(b, ff.rd[ff.ird++], (size_t)r);
    } else if (ff.rd[ff.ird][0] == 0) {
        ff.ird++;
        errno = EAGAIN;
    } else if (ff.rd[ff.ird][0] == '!') {
        ff.ird++;
        errno = EINTR;
    } else {
        r = (ssize_t)strlen(ff.rd[ff.ird]);
        memcpy(b, ff.rd[ff.ird++], (size_t)r);
    }
    pthread_mutex_unlock(&ffs_mx);
    return r;
}
static ssize_t ff_write(int fd, const void *b, size_t n)
{
    ssize_t r;
    if (fd == 100) {
        pthread_mutex_lock(&ffs_mx);
        if (ff.setup_pending) { /* the wrong direction for an OUT request: stalled */
            ff.setup_pending = 0;
            ff.stalls_out++;
            pthread_mutex_unlock(&ffs_mx);
            errno = EL2HLT;
            return -1;
        }
        memcpy(ff.ep0 + ff.ep0_n, b, n);
        ff.ep0_n += n;
        pthread_mutex_unlock(&ffs_mx);
        return (ssize_t)n;
    }
    if (fd != 102) return write(fd, b, n);
    pthread_mutex_lock(&ffs_mx);
    while (ff.host_stopped && !ff.shutdown) /* the host is not reading: the write sleeps */
        if (ff_wait() != 0) {
            pthread_mutex_unlock(&ffs_mx);
            errno = EINTR;
            return -1;
        }
    if (ff.shutdown) {
        errno = ESHUTDOWN;
        r = -1;
    } else if (ff.eagain_once) {
        ff.eagain_once = 0;
        errno = EAGAIN;
        r = -1;
    } else {
        if (n > 3) n = 3; /* partial writes */
        memcpy(ff.in + ff.in_n, b, n);
        ff.in_n += n;
        r = (ssize_t)n;
    }
    pthread_mutex_unlock(&ffs_mx);
    return r;
}
static const cm4_sys ffs_sys = {ff_open, ff_close, NULL, NULL, NULL, NULL,
                                ff_read, ff_write, NULL, NULL, NULL};

/* The fake's state under its lock. */
static size_t ff_in_n(void)
{
    size_t n;
    pthread_mutex_lock(&ffs_mx);
    n = ff.in_n;
    pthread_mutex_unlock(&ffs_mx);
    return n;
}
static void ff_set(int *field, int v)
{
    pthread_mutex_lock(&ffs_mx);
    *field = v;
    pthread_mutex_unlock(&ffs_mx);
}
/* Waits (up to 5 s) until the board has written `want` bytes to the host. */
static void ff_wait_in(size_t want)
{
    int k;
    for (k = 0; k < 5000 && ff_in_n() < want; k++) {
        struct timespec d = {0, 1000000};
        nanosleep(&d, NULL);
    }
    assert_int_equal(ff_in_n(), want);
}
/* Reads the link until it returns something other than 0 (up to 5 s of 1 ms reads). */
static int ff_read_link(cm4_ffs *f, uint8_t *got, uint32_t cap)
{
    int k, r = 0;
    for (k = 0; k < 5000 && r == 0; k++) r = cm4_ffs_ops.read(f, got, cap, 1);
    return r;
}
static void on_alarm(int sig)
{
    (void)sig;
    static const char m[] = "test_cm4: cm4_ffs_close did not return: a thread is stuck in f_fs\n";
    (void)!write(2, m, sizeof m - 1);
    _exit(1);
}

static void test_ffs_link(void **state)
{
    cm4_ffs f;
    uint8_t got[16];
    int n = 0, k, r;
    (void)state;
    memset(&ff, 0, sizeof ff);
    ff.rd[0] = "!";
    ff.rd[1] = "ab";
    ff.rd[2] = "";
    ff.rd[3] = "cdef";
    ff.nrd = 4;
    assert_ok(cm4_ffs_open(&f, &ffs_sys, "/dev/ffs-ballcal"));
    {
        uint8_t d[128];
        size_t dn = cm4_ffs_descriptors(d, sizeof d);
        assert_int_equal(ff.ep0_n,
                         dn + 31u); /* the descriptors, then the strings (16 + 2 + "ballcal link") */
        assert_memory_equal(ff.ep0, d, dn);
    }
    for (k = 0; k < 200 && n < 6; k++) {
        r = cm4_ffs_ops.read(&f, got + n, (uint32_t)(sizeof got - (size_t)n), 5);
        assert_true(r >= 0);
        n += r;
    }
    assert_int_equal(n, 6);
    assert_memory_equal(got, "abcdef", 6); /* EINTR, a partial read and EAGAIN crossed */
    assert_int_equal(cm4_ffs_ops.read(&f, got, sizeof got, 5), 0); /* nothing more: a timeout */
    ff_set(&ff.eagain_once, 1);
    assert_int_equal(cm4_ffs_ops.write(&f, (const uint8_t *)"0123456789", 10, 50), 10);
    ff_wait_in(10); /* partial writes joined */
    assert_memory_equal(ff.in, "0123456789", 10);
    ff_set(&ff.shutdown, 1); /* the host disabled the function */
    assert_int_equal(cm4_ffs_ops.write(&f, (const uint8_t *)"x", 1, 50), 1); /* queued ... */
    assert_err(ff_read_link(&f, got, sizeof got), BC_ERR_IO); /* ... the IN thread saw it: reported once */
    assert_int_equal(cm4_ffs_ops.read(&f, got, sizeof got, 5), 0); /* ... then a fresh session */
    cm4_ffs_close(&f);
}

/* The host's end of the fake FunctionFS: bytes queued on ep1 (OUT), and what the board wrote on ep2 (IN). */
static void ffs_host_send(void *ctx, const uint8_t *b, uint32_t n)
{
    (void)ctx;
    pthread_mutex_lock(&ffs_mx);
    ff.rd[ff.nrd] = (const char *)b;
    ff.rdlen[ff.nrd] = n;
    ff.nrd++;
    pthread_mutex_unlock(&ffs_mx);
}
static uint32_t ffs_host_recv(void *ctx, uint8_t *b, uint32_t cap)
{
    size_t n;
    (void)ctx;
    ff_wait_in(cap);
    pthread_mutex_lock(&ffs_mx);
    n = ff.in_n < cap ? ff.in_n : cap;
    memcpy(b, ff.in, n);
    pthread_mutex_unlock(&ffs_mx);
    return (uint32_t)n;
}

static void test_hal_contract_ffs(void **state)
{
    cm4_ffs f;
    const bc_link l = {&cm4_ffs_ops, &f};
    const char *why;
    (void)state;
    memset(&ff, 0, sizeof ff);
    assert_ok(cm4_ffs_open(&f, &ffs_sys, "/dev/ffs-ballcal"));
    why = hal_link_contract(&l, ffs_host_send, ffs_host_recv, NULL, &hal_w);
    cm4_ffs_close(&f);
    if (why) fail_msg("FunctionFS: %s", why);
}

static void test_ffs_host_stops_reading(void **state)
{
    cm4_ffs f;
    uint8_t frame[256];
    int k, ok = 0, dropped = 0;
    (void)state;
    memset(&ff, 0, sizeof ff);
    memset(frame, 0x5A, sizeof frame);
    assert_ok(cm4_ffs_open(&f, &ffs_sys, "/dev/ffs-ballcal"));
    ff_set(&ff.host_stopped, 1); /* configured, then stopped reading */
    for (k = 0; k < 300; k++) {  /* every write returns at once: queued, or dropped and counted */
        int r = cm4_ffs_ops.write(&f, frame, sizeof frame, 200);
        if (r == (int)sizeof frame)
            ok++;
        else {
            assert_err(r, BC_ERR_TIMEOUT);
            dropped++;
        }
    }
    assert_int_equal(ok, CM4_FFS_TXQ / sizeof frame);
    assert_int_equal(dropped, 300 - ok);
    assert_int_equal(f.tx_dropped, (uint32_t)dropped);
    assert_int_equal(ff_in_n(), 0);
    ff_set(&ff.host_stopped, 0); /* the host reads again: the queue drains, new frames go through */
    ff_wait_in((size_t)ok * sizeof frame);
    assert_int_equal(cm4_ffs_ops.write(&f, frame, sizeof frame, 200), (int)sizeof frame);
    ff_wait_in((size_t)(ok + 1) * sizeof frame);
    /* stopped again, with a write blocked in ep2 and a read blocked in ep1 and ep0: close ends them */
    ff_set(&ff.host_stopped, 1);
    for (k = 0; k < 10; k++)
        assert_int_equal(cm4_ffs_ops.write(&f, frame, sizeof frame, 200), (int)sizeof frame);
    signal(SIGALRM, on_alarm);
    alarm(5); /* a watchdog, not a timing: without it a stuck thread hangs the suite */
    cm4_ffs_close(&f);
    alarm(0);
    assert_int_equal(f.running, 0);
    assert_int_equal(f.done, 7); /* all three threads ended and were joined */
}

/* The whole firmware loop on the CM4 link, with the sim's camera and a 30 Hz stage on a board clock the
 * test moves (1 ms a step): a host that stops reading for 10 s of that clock. The loop keeps measuring,
 * the results that do not fit the queue are dropped and counted, none is lost silently, delivery resumes
 * when the host reads again; and a stop request while a write is blocked in f_fs ends the loop and
 * closes the link (issue 23, done-when). */
typedef struct count_sink {
    uint32_t measured;
} count_sink;
static void counting_sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *r, uint32_t proc)
{
    (void)seq;
    (void)ts;
    (void)r;
    (void)proc;
    if (!err) ((count_sink *)ctx)->measured++;
}
/* The RESULT frames in what the board wrote to the host. */
static uint32_t ff_results(void)
{
    static bc_link_decoder d;
    bc_link_frame fr;
    uint32_t n = 0;
    size_t i, len;
    bc_link_decoder_init(&d);
    pthread_mutex_lock(&ffs_mx);
    len = ff.in_n;
    for (i = 0; i < len; i++) {
        int rv = bc_link_feed(&d, ff.in[i], &fr);
        while (rv > 0) {
            n += fr.type == BC_MSG_RESULT;
            rv = bc_link_poll(&d, &fr);
        }
    }
    pthread_mutex_unlock(&ffs_mx);
    return n;
}
static void steps(bc_fw *fw, uint64_t *now, uint32_t ms)
{
    uint32_t k;
    for (k = 0; k < ms; k++) {
        *now += 1000;
        assert_ok(bc_fw_step(fw, 0, 0));
    }
}

static void test_firmware_host_stops_reading(void **state)
{
    static sim_scene scene;
    static sim_sensor sen;
    static sim_gpio gpio;
    static sim_flash sf;
    static uint8_t mem[64 * 1024];
    static bc_workspace ws;
    static bc_result res;
    static bc_fw fw;
    static cm4_ffs f;
    static uint8_t start[BC_LINK_MAX_FRAME];
    bc_flash flash;
    bc_board b;
    count_sink cs = {0};
    uint64_t now = 1000000;
    uint32_t before, during, results_before;
    size_t in_before;
    int n;
    (void)state;
    memset(&ff, 0, sizeof ff);
    memset(&scene, 0, sizeof scene);
    bcr_scene_default(&scene.base);
    scene.base.cam.width = 160;
    scene.base.cam.height = 120;
    scene.base.cam.fx = scene.base.cam.fy = 600;
    scene.base.cam.cx = 79.5;
    scene.base.cam.cy = 59.5;
    scene.base.ss = 2;
    scene.base.s[0].c[0] = 5;
    scene.base.s[0].c[1] = -3;
    scene.base.s[0].c[2] = 300;
    scene.base.s[0].r = 15;
    scene.base.nspheres = 1;
    scene.R[0] = scene.R[4] = scene.R[8] = 1;
    scene.npos = 1;
    sim_sensor_init(&sen, &scene);
    sim_gpio_init(&gpio, (bc_clock){&fixed_clock, &now}, 30.0, 0); /* the stage at 30 Hz */
    gpio.wire = sim_sensor_expose;
    gpio.wire_ctx = &sen;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, sizeof mem, 4096, 256);
    flash = sim_flash_dev(&sf);
    b = sim_board("cm4-link", &sen, (bc_clock){&fixed_clock, &now});
    b.flash = &flash;
    b.trigger = sim_trigger_dev(&gpio);
    n = bc_link_encode(BC_MSG_STREAM_START, 1, NULL, 0, start, sizeof start);
    assert_true(n > 0);
    ff.rd[0] = (const char *)start;
    ff.rdlen[0] = (size_t)n;
    ff.nrd = 1;
    assert_ok(cm4_ffs_open(&f, &ffs_sys, "/dev/ffs-ballcal"));
    b.link = (bc_link){&cm4_ffs_ops, &f};
    fw.sink = counting_sink;
    fw.sink_ctx = &cs;
    assert_ok(bc_fw_init(&fw, &b, &ws, &res)); /* keeps the sink */
    steps(&fw, &now, 2000);                    /* 2 s of streaming with the host reading */
    before = cs.measured;
    assert_true(before >= 55);
    ff_wait_in(ff_in_n() > 0 ? ff_in_n() : 1); /* settle */
    {
        int k;
        for (k = 0; k < 5000 && ff_results() < before; k++) {
            struct timespec d = {0, 1000000};
            nanosleep(&d, NULL);
        }
    }
    assert_int_equal(ff_results(), before); /* every result so far reached the host */
    ff_set(&ff.host_stopped, 1);            /* the host stops reading for 10 s */
    in_before = ff_in_n();
    results_before = ff_results();
    steps(&fw, &now, 10000);
    during = cs.measured - before;
    assert_true(during >= 295);    /* the board kept measuring: 30 Hz for 10 s */
    assert_true(f.tx_dropped > 0); /* the queue filled: results dropped, and counted */
    assert_int_equal(ff_in_n(), in_before);
    (void)results_before;
    ff_set(&ff.host_stopped, 0); /* the host reads again */
    steps(&fw, &now, 1000);
    {
        int k;
        const uint32_t want = cs.measured - f.tx_dropped;
        for (k = 0; k < 5000 && ff_results() < want; k++) {
            struct timespec d = {0, 1000000};
            nanosleep(&d, NULL);
        }
        /* delivered + dropped = measured: nothing lost without a count */
        assert_int_equal(ff_results() + f.tx_dropped, cs.measured);
    }
    assert_true(cs.measured - before - during >= 28); /* and it measured on after the host came back */
    print_message("host stopped 10 s: %u measured before, %u during, %u after; %u results dropped, %u "
                  "delivered\n",
                  (unsigned)before, (unsigned)during, (unsigned)(cs.measured - before - during),
                  (unsigned)f.tx_dropped, (unsigned)ff_results());
    /* stopped again with a write blocked in ep2: a stop request (SIGTERM's flag) ends the loop, the close
     * ends the threads */
    ff_set(&ff.host_stopped, 1);
    steps(&fw, &now, 2000);
    signal(SIGALRM, on_alarm);
    alarm(5); /* a watchdog, not a timing */
    assert_ok(bc_fw_shutdown(&fw));
    cm4_ffs_close(&f);
    alarm(0);
    assert_int_equal(f.done, 7);
    sim_sensor_free(&sen);
}

static void test_ffs_ep0_sessions_and_setup(void **state)
{
    cm4_ffs f;
    uint8_t got[16];
    int k;
    (void)state;
    memset(&ff, 0, sizeof ff);
    ff.rd[0] = "OLD";
    ff.nrd = 1;
    assert_ok(cm4_ffs_open(&f, &ffs_sys, "/dev/ffs-ballcal"));
    for (k = 0; k < 5000; k++) { /* the old host's bytes reach the pipe, unread by the firmware */
        struct pollfd p = {f.pipe_rd, POLLIN, 0};
        if (poll(&p, 1, 1) == 1) break;
    }
    pthread_mutex_lock(&ffs_mx);
    ff.ev[0].type = FUNCTIONFS_SETUP; /* a vendor IN request, then an OUT one: both stalled */
    ff.ev[0].u.setup.bRequestType = USB_DIR_IN | USB_TYPE_VENDOR;
    ff.ev[1].type = FUNCTIONFS_SETUP;
    ff.ev[1].u.setup.bRequestType = USB_DIR_OUT | USB_TYPE_VENDOR;
    ff.ev[2].type = FUNCTIONFS_ENABLE; /* a new host configured the board */
    ff.nev = 3;
    pthread_mutex_unlock(&ffs_mx);
    for (k = 0; k < 5000 && !__atomic_load_n(&f.sessions, __ATOMIC_ACQUIRE);
         k++) /* the control thread saw it */
        nanosleep(&(struct timespec){0, 1000000}, NULL);
    assert_err(ff_read_link(&f, got, sizeof got), BC_ERR_IO); /* a new session, reported once */
    pthread_mutex_lock(&ffs_mx);
    ff.rd[1] = "NEW";
    ff.nrd = 2;
    pthread_mutex_unlock(&ffs_mx);
    assert_int_equal(ff_read_link(&f, got, sizeof got), 3);
    assert_memory_equal(got, "NEW", 3); /* the old session's bytes were drained, not read as new */
    pthread_mutex_lock(&ffs_mx);
    assert_int_equal(ff.stalls_in, 1);
    assert_int_equal(ff.stalls_out, 1);
    pthread_mutex_unlock(&ffs_mx);
    assert_int_equal(f.setups_stalled, 2);
    assert_int_equal(f.sessions, 1);
    cm4_ffs_close(&f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
#ifndef BC_GPIOD_V2
        cmocka_unit_test(test_fw_pairs_on_cm4_drivers),
#endif
        cmocka_unit_test(test_v4l2_stream),
        cmocka_unit_test(test_v4l2_media_graph),
        cmocka_unit_test(test_v4l2_eintr_eagain_timeout),
        cmocka_unit_test(test_v4l2_format_refusals),
#ifndef BC_GPIOD_V2
        cmocka_unit_test(test_gpiod_trigger),
        cmocka_unit_test(test_hal_contract_gpiod),
        cmocka_unit_test(test_gpiod_dropped_edges_counted),
        cmocka_unit_test(test_pwm_strobe),
#endif
        cmocka_unit_test(test_emmc_store),
        cmocka_unit_test(test_ffs_link),
        cmocka_unit_test(test_hal_contract_ffs),
        cmocka_unit_test(test_nand_bad_block_skipped),
        cmocka_unit_test(test_flash_layout_refused),
        cmocka_unit_test(test_hal_contract_flash_and_clock),
        cmocka_unit_test(test_hal_contract_v4l2),
        cmocka_unit_test(test_ffs_descriptors),
        cmocka_unit_test(test_ffs_host_stops_reading),
        cmocka_unit_test(test_ffs_ep0_sessions_and_setup),
        cmocka_unit_test(test_firmware_host_stops_reading),
    };
    return cmocka_run_group_tests_name("cm4 board drivers (aarch64, qemu)", tests, NULL, NULL);
}
