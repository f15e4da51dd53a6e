/* Trigger lines through libgpiod 1.6 (the v1 API Debian 12 ships). Edge
 * events queue in the kernel; their timestamps are the kernel's
 * (CLOCK_MONOTONIC since Linux 5.7), the board clock's base. */
#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cm4.h"

const cm4_gpiod_api cm4_gpiod_real = {gpiod_chip_open_by_name, gpiod_chip_close,      gpiod_chip_get_line,
                                      gpiod_line_request,      gpiod_line_event_wait, gpiod_line_event_read,
                                      gpiod_line_set_value};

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
    struct gpiod_line_request_config in_cfg, out_cfg;
    int err;
    if (!cfg) cfg = &defaults;
    memset(g, 0, sizeof *g);
    g->api = api;
    g->edge = cfg->edge;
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
    if (cfg->pwm_hz && (err = pwm_open(g, cfg)) != 0) {
        api->chip_close(g->chip);
        g->chip = NULL;
        return err;
    }
    return BC_OK;
}

void cm4_gpio_close(cm4_gpio *g)
{
    if (g->pwm[0]) pwm_write(g->pwm, "enable", "0");
    g->pwm[0] = '\0';
    if (g->chip) g->api->chip_close(g->chip); /* releases the lines */
    g->chip = NULL;
}

static int t_wait(void *ctx, uint32_t timeout_ms, uint64_t *ts_us)
{
    cm4_gpio *g = ctx;
    struct timespec to;
    struct gpiod_line_event ev;
    int r;
    to.tv_sec = (time_t)(timeout_ms / 1000u);
    to.tv_nsec = (long)(timeout_ms % 1000u) * 1000000L;
    r = g->api->event_wait(g->in, &to);
    if (r == 0) return BC_ERR_TIMEOUT;
    if (r < 0)
        return errno == EINTR ? BC_ERR_TIMEOUT : BC_ERR_IO; /* a signal: the loop checks its stop flag */
    if (g->api->event_read(g->in, &ev) < 0) return BC_ERR_IO;
    if (g->last_type && ev.event_type == g->last_type) g->lost++; /* its opposite edge was dropped */
    g->last_type = ev.event_type;
    if (g->edge != CM4_EDGE_BOTH &&
        ev.event_type !=
            (g->edge == CM4_EDGE_FALLING ? GPIOD_LINE_EVENT_FALLING_EDGE : GPIOD_LINE_EVENT_RISING_EDGE))
        return BC_ERR_TIMEOUT; /* not the edge asked for */
    *ts_us = (uint64_t)ev.ts.tv_sec * 1000000u + (uint64_t)ev.ts.tv_nsec / 1000u;
    return BC_OK;
}

/* Nanoseconds, not the board clock's microseconds: a pulse timed in whole microseconds can end up to 1 us
 * short, and "never shorter than asked" is the contract. */
static uint64_t mono_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

/* The strobe: active for width_us, never less. nanosleep alone overshoots by 50-100 us on a Pi and by
 * whatever the scheduler adds; on the Pi Global Shutter camera the width is the exposure, so the pulse
 * sleeps to within 200 us of its end and spins the rest on CLOCK_MONOTONIC. */
static int t_pulse(void *ctx, uint32_t width_us)
{
    cm4_gpio *g = ctx;
    const uint64_t width = (uint64_t)width_us * 1000u;
    uint64_t t0, end;
    if (g->pwm[0]) return BC_OK; /* the PWM clocks the camera: the next frame is the trigger's */
    if (g->api->set_value(g->out, 1) < 0) return BC_ERR_IO; /* logical: active (low when active-low) */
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
    if (g->api->set_value(g->out, 0) < 0) return BC_ERR_IO;
    g->last_width_ns = mono_ns() - t0;
    return BC_OK;
}

/* libgpiod v1 has no sequence numbers: a dropped event shows as two rising (or falling) edges in a row,
 * at least one edge lost each time. */
static uint32_t t_lost(void *ctx)
{
    const cm4_gpio *g = ctx;
    return g->lost;
}

const bc_trigger_ops cm4_trigger_ops = {t_wait, t_pulse, t_lost};
