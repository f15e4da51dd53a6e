/* Trigger lines through libgpiod: the 1.6 (v1) API Debian 12 ships, or the 2.x API where the board's
 * system has it (tools/cross.mk defines BC_GPIOD_V2 when pkg-config finds libgpiod >= 2). The two
 * differ only in four functions below (open, close, the next edge, the strobe's level); the PWM strobe,
 * the pulse timing and the edge filter are shared. Edge timestamps are the kernel's (CLOCK_MONOTONIC
 * since Linux 5.7; asked for explicitly on v2), the board clock's base. */
#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cm4.h"

#ifndef BC_GPIOD_V2
/* ---- libgpiod 1.6 ---- */
const cm4_gpiod_api cm4_gpiod_real = {gpiod_chip_open_by_name, gpiod_chip_close,      gpiod_chip_get_line,
                                      gpiod_line_request,      gpiod_line_event_wait, gpiod_line_event_read,
                                      gpiod_line_set_value};

static int lines_open(cm4_gpio *g, const char *chip, unsigned in_line, unsigned out_line,
                      const cm4_gpio_cfg *cfg)
{
    const cm4_gpiod_api *api = g->api;
    struct gpiod_line_request_config in_cfg, out_cfg;
    g->chip = api->chip_open_by_name(chip);
    if (!g->chip) {
        snprintf(g->err, sizeof g->err, "%s: %s", chip, strerror(errno));
        return BC_ERR_IO;
    }
    g->in = api->chip_get_line(g->chip, in_line);
    g->out = cfg->pwm_hz ? NULL : api->chip_get_line(g->chip, out_line);
    memset(&in_cfg, 0, sizeof in_cfg);
    in_cfg.consumer = "ballcal-trigger";
    in_cfg.request_type = GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES; /* both: drops show (see cm4.h) */
    in_cfg.flags = cfg->bias == CM4_BIAS_PULL_UP     ? GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP
                   : cfg->bias == CM4_BIAS_PULL_DOWN ? GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN
                                                     : 0;
    memset(&out_cfg, 0, sizeof out_cfg);
    out_cfg.consumer = "ballcal-strobe";
    out_cfg.request_type = GPIOD_LINE_REQUEST_DIRECTION_OUTPUT;
    out_cfg.flags = cfg->strobe_active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
    /* the strobe's logical value 0 is its idle level: low, or high when active-low */
    if (!g->in || api->request(g->in, &in_cfg, 0) < 0 ||
        (!cfg->pwm_hz && (!g->out || api->request(g->out, &out_cfg, 0) < 0))) {
        snprintf(g->err, sizeof g->err, "%s lines %u/%u: cannot request them: %s", chip, in_line, out_line,
                 strerror(errno));
        api->chip_close(g->chip);
        g->chip = NULL;
        return BC_ERR_IO;
    }
    return BC_OK;
}

static void lines_close(cm4_gpio *g)
{
    if (g->chip) g->api->chip_close(g->chip); /* releases the lines */
    g->chip = NULL;
}

/* The next edge: 1 with its direction and time, 0 after the timeout (or a signal), < 0 on an error. A
 * break in the rising/falling alternation is a dropped event (v1 has no sequence numbers). */
static int edge_next(cm4_gpio *g, uint32_t timeout_ms, int *rising, uint64_t *ts_ns)
{
    struct timespec to;
    struct gpiod_line_event ev;
    int r;
    to.tv_sec = (time_t)(timeout_ms / 1000u);
    to.tv_nsec = (long)(timeout_ms % 1000u) * 1000000L;
    r = g->api->event_wait(g->in, &to);
    if (r == 0) return 0;
    if (r < 0) return errno == EINTR ? 0 : BC_ERR_IO; /* a signal: the loop checks its stop flag */
    if (g->api->event_read(g->in, &ev) < 0) return BC_ERR_IO;
    if (g->last_type && ev.event_type == g->last_type) g->lost++; /* its opposite edge was dropped */
    g->last_type = ev.event_type;
    *rising = ev.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
    *ts_ns = (uint64_t)ev.ts.tv_sec * 1000000000u + (uint64_t)ev.ts.tv_nsec;
    return 1;
}

static int strobe_set(cm4_gpio *g, int active)
{
    return g->api->set_value(g->out, active) < 0 ? BC_ERR_IO : BC_OK;
}

#else
/* ---- libgpiod 2.x ---- */
/* One request per line, each from its own settings; NULL and a message on failure. */
static struct gpiod_line_request *request_line(cm4_gpio *g, const char *chip, unsigned line, int output,
                                               const cm4_gpio_cfg *cfg)
{
    struct gpiod_line_settings *ls = gpiod_line_settings_new();
    struct gpiod_line_config *lc = gpiod_line_config_new();
    struct gpiod_request_config *rc = gpiod_request_config_new();
    struct gpiod_line_request *req = NULL;
    int bad = !ls || !lc || !rc;
    if (!bad && output) {
        bad = gpiod_line_settings_set_direction(ls, GPIOD_LINE_DIRECTION_OUTPUT) < 0 ||
              gpiod_line_settings_set_output_value(ls, GPIOD_LINE_VALUE_INACTIVE) < 0;
        gpiod_line_settings_set_active_low(ls, cfg->strobe_active_low != 0);
        gpiod_request_config_set_consumer(rc, "ballcal-strobe");
    } else if (!bad) {
        bad = gpiod_line_settings_set_direction(ls, GPIOD_LINE_DIRECTION_INPUT) < 0 ||
              gpiod_line_settings_set_edge_detection(ls, GPIOD_LINE_EDGE_BOTH) < 0 ||
              gpiod_line_settings_set_event_clock(ls, GPIOD_LINE_CLOCK_MONOTONIC) < 0 ||
              gpiod_line_settings_set_bias(ls, cfg->bias == CM4_BIAS_PULL_UP     ? GPIOD_LINE_BIAS_PULL_UP
                                               : cfg->bias == CM4_BIAS_PULL_DOWN ? GPIOD_LINE_BIAS_PULL_DOWN
                                                                                 : GPIOD_LINE_BIAS_AS_IS) < 0;
        gpiod_request_config_set_consumer(rc, "ballcal-trigger");
        gpiod_request_config_set_event_buffer_size(rc, 64); /* the kernel's queue for this line */
    }
    if (!bad && gpiod_line_config_add_line_settings(lc, &line, 1, ls) == 0)
        req = gpiod_chip_request_lines(g->chip, rc, lc);
    if (!req)
        snprintf(g->err, sizeof g->err, "%s line %u: cannot request it: %s", chip, line, strerror(errno));
    if (rc) gpiod_request_config_free(rc);
    if (lc) gpiod_line_config_free(lc);
    if (ls) gpiod_line_settings_free(ls);
    return req;
}

static void lines_close(cm4_gpio *g)
{
    if (g->req_in) gpiod_line_request_release(g->req_in);
    if (g->req_out) gpiod_line_request_release(g->req_out);
    if (g->events) gpiod_edge_event_buffer_free(g->events);
    if (g->chip) gpiod_chip_close(g->chip);
    g->req_in = g->req_out = NULL;
    g->events = NULL;
    g->chip = NULL;
}

static int lines_open(cm4_gpio *g, const char *chip, unsigned in_line, unsigned out_line,
                      const cm4_gpio_cfg *cfg)
{
    char path[64];
    snprintf(path, sizeof path, "%s%s", strchr(chip, '/') ? "" : "/dev/", chip); /* v2 opens by path */
    g->out_line = out_line;
    g->chip = gpiod_chip_open(path);
    if (!g->chip) {
        snprintf(g->err, sizeof g->err, "%s: %s", path, strerror(errno));
        return BC_ERR_IO;
    }
    g->events = gpiod_edge_event_buffer_new(1);
    g->req_in = g->events ? request_line(g, path, in_line, 0, cfg) : NULL;
    g->req_out = g->req_in && !cfg->pwm_hz ? request_line(g, path, out_line, 1, cfg) : NULL;
    if (!g->req_in || (!cfg->pwm_hz && !g->req_out)) {
        lines_close(g);
        return BC_ERR_IO;
    }
    return BC_OK;
}

/* As v1's, but a dropped event shows in the line's sequence numbers, each one counted. */
static int edge_next(cm4_gpio *g, uint32_t timeout_ms, int *rising, uint64_t *ts_ns)
{
    struct gpiod_edge_event *ev;
    unsigned long seq;
    int r = gpiod_line_request_wait_edge_events(g->req_in, (int64_t)timeout_ms * 1000000);
    if (r == 0) return 0;
    if (r < 0) return errno == EINTR ? 0 : BC_ERR_IO;
    if (gpiod_line_request_read_edge_events(g->req_in, g->events, 1) < 1) return BC_ERR_IO;
    ev = gpiod_edge_event_buffer_get_event(g->events, 0);
    if (!ev) return BC_ERR_IO;
    seq = gpiod_edge_event_get_line_seqno(ev);
    if (g->last_seqno && seq > g->last_seqno + 1u) g->lost += (uint32_t)(seq - g->last_seqno - 1u);
    g->last_seqno = seq;
    *rising = gpiod_edge_event_get_event_type(ev) == GPIOD_EDGE_EVENT_RISING_EDGE;
    *ts_ns = gpiod_edge_event_get_timestamp_ns(ev);
    return 1;
}

static int strobe_set(cm4_gpio *g, int active)
{
    return gpiod_line_request_set_value(g->req_out, g->out_line,
                                        active ? GPIOD_LINE_VALUE_ACTIVE : GPIOD_LINE_VALUE_INACTIVE) < 0
               ? BC_ERR_IO
               : BC_OK;
}
#endif

/* ---- shared by both APIs ---- */
/* Writes text to the PWM channel's attribute (or to the chip's "export"); 0 or -errno. */
static int pwm_write(const char *dir, const char *attr, const char *text)
{
    char path[200];
    int fd, e = 0;
    const size_t n = strlen(text);
    snprintf(path, sizeof path, "%s/%s", dir, attr);
    fd = open(path, O_WRONLY | O_TRUNC | O_CLOEXEC); /* as a shell's > does */
    if (fd < 0) return -errno;
    if (write(fd, text, n) != (ssize_t)n) e = -errno;
    close(fd);
    return e;
}

/* The PWM strobe, set up in the order the kernel accepts: duty 0 first (a duty above the new period is
 * refused), then the period, the duty, the polarity (only while disabled), and enable. */
static int pwm_open(cm4_gpio *g, const cm4_gpio_cfg *cfg)
{
    const char *root = cfg->pwm_root ? cfg->pwm_root : "/sys/class/pwm";
    const uint64_t period_ns = 1000000000u / cfg->pwm_hz, width_ns = (uint64_t)cfg->pwm_width_us * 1000u;
    char chip[128], num[24];
    int e, i;
    if (width_ns >= period_ns) {
        snprintf(g->err, sizeof g->err, "PWM strobe: a %u us pulse does not fit a period of %llu us (%u Hz)",
                 (unsigned)cfg->pwm_width_us, (unsigned long long)(period_ns / 1000u), (unsigned)cfg->pwm_hz);
        return BC_ERR_BOUNDS;
    }
    snprintf(chip, sizeof chip, "%s/pwmchip%u", root, cfg->pwm_chip);
    snprintf(g->pwm, sizeof g->pwm, "%s/pwm%u", chip, cfg->pwm_channel);
    if (access(g->pwm, F_OK) != 0) {
        snprintf(num, sizeof num, "%u", cfg->pwm_channel);
        e = pwm_write(chip, "export", num);
        if (e && e != -EBUSY) {
            snprintf(g->err, sizeof g->err, "%s/export: %s (is dtoverlay=pwm set?)", chip, strerror(-e));
            g->pwm[0] = '\0';
            return BC_ERR_IO;
        }
        for (i = 0; i < 100 && access(g->pwm, F_OK) != 0; i++) usleep(10000); /* udev makes it */
    }
    pwm_write(g->pwm, "enable", "0");
    if ((e = pwm_write(g->pwm, "duty_cycle", "0")) == 0) {
        snprintf(num, sizeof num, "%llu", (unsigned long long)period_ns);
        if ((e = pwm_write(g->pwm, "period", num)) == 0) {
            snprintf(num, sizeof num, "%llu", (unsigned long long)width_ns);
            if ((e = pwm_write(g->pwm, "duty_cycle", num)) == 0 &&
                (e = pwm_write(g->pwm, "polarity", cfg->strobe_active_low ? "inversed" : "normal")) == 0)
                e = pwm_write(g->pwm, "enable", "1");
        }
    }
    if (e) {
        snprintf(g->err, sizeof g->err, "%s: cannot set %u Hz, %u us: %s", g->pwm, (unsigned)cfg->pwm_hz,
                 (unsigned)cfg->pwm_width_us, strerror(-e));
        g->pwm[0] = '\0';
        return BC_ERR_IO;
    }
    return BC_OK;
}

int cm4_gpio_open(cm4_gpio *g, const cm4_gpiod_api *api, const char *chip, unsigned in_line,
                  unsigned out_line, const cm4_gpio_cfg *cfg)
{
    static const cm4_gpio_cfg defaults = {CM4_EDGE_RISING, CM4_BIAS_AS_IS, 0, NULL, 0, 0, 0, 0};
    int err;
    if (!cfg) cfg = &defaults;
    memset(g, 0, sizeof *g);
    g->api = api;
    g->edge = cfg->edge;
    if ((err = lines_open(g, chip, in_line, out_line, cfg)) != 0) return err;
    if (cfg->pwm_hz && (err = pwm_open(g, cfg)) != 0) {
        lines_close(g);
        return err;
    }
    return BC_OK;
}

void cm4_gpio_close(cm4_gpio *g)
{
    if (g->pwm[0]) pwm_write(g->pwm, "enable", "0");
    g->pwm[0] = '\0';
    lines_close(g);
}

/* Nanoseconds, not the board clock's microseconds: a pulse timed in whole microseconds can end up to 1 us
 * short, and "never shorter than asked" is the contract. */
static uint64_t mono_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

/* The next edge asked for, or BC_ERR_TIMEOUT once timeout_ms has passed (hal.h). Both edges are requested
 * so that drops show: the other one is read and passed over, and the wait goes on for the rest of the
 * timeout (it returned BC_ERR_TIMEOUT at once, with the asked edge still queued behind it). */
static int t_wait(void *ctx, uint32_t timeout_ms, uint64_t *ts_us)
{
    cm4_gpio *g = ctx;
    const uint64_t end = mono_ns() + (uint64_t)timeout_ms * 1000000u;
    uint32_t left = timeout_ms;
    for (;;) {
        uint64_t ts_ns = 0, now;
        int rising = 0;
        const int r = edge_next(g, left, &rising, &ts_ns);
        if (r <= 0) return r < 0 ? r : BC_ERR_TIMEOUT;
        if (g->edge == CM4_EDGE_BOTH || rising == (g->edge == CM4_EDGE_RISING)) {
            *ts_us = ts_ns / 1000u;
            return BC_OK;
        }
        now = mono_ns();
        if (now >= end) return BC_ERR_TIMEOUT;
        left = (uint32_t)((end - now + 999999u) / 1000000u);
    }
}

/* The strobe: active for width_us, never less. nanosleep alone overshoots by 50-100 us on a Pi and by
 * whatever the scheduler adds; on the Pi Global Shutter camera the width is the exposure, so the pulse
 * sleeps to within 200 us of its end and spins the rest on CLOCK_MONOTONIC. */
static int t_pulse(void *ctx, uint32_t width_us)
{
    cm4_gpio *g = ctx;
    const uint64_t width = (uint64_t)width_us * 1000u;
    uint64_t t0, end;
    if (g->pwm[0]) return BC_OK;            /* the PWM clocks the camera: the next frame is the trigger's */
    if (strobe_set(g, 1)) return BC_ERR_IO; /* logical: active (low when active-low) */
    t0 = mono_ns();
    end = t0 + width;
    if (width > 200000u) {
        struct timespec d;
        const uint64_t nap = width - 200000u;
        d.tv_sec = (time_t)(nap / 1000000000u);
        d.tv_nsec = (long)(nap % 1000000000u);
        nanosleep(&d, NULL);
    }
    while (mono_ns() < end) {}
    if (strobe_set(g, 0)) return BC_ERR_IO;
    g->last_width_ns = mono_ns() - t0;
    return BC_OK;
}

/* Edges the kernel dropped: on v1 the breaks in the alternation (at least one edge each), on v2 the
 * gaps in the line's sequence numbers. */
static uint32_t t_lost(void *ctx)
{
    const cm4_gpio *g = ctx;
    return g->lost;
}

const bc_trigger_ops cm4_trigger_ops = {t_wait, t_pulse, t_lost};
