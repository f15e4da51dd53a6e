/*
 * ballcal-fw for the Raspberry Pi CM4 capture board (boards/cm4/board.mk).
 * `ballcal-fw --help` for the options; defaults are the board.mk pins.
 */
#include <signal.h>
#include <stdio.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cm4.h"
#include "fw.h"
#include "fw_linux.h"

/* The defaults are boards/cm4/board.mk's settings, passed by the build (tools/cross.mk). */
#if !defined(BC_BOARD_GPIOCHIP) || !defined(BC_BOARD_LINE_TRIGGER_IN) || !defined(BC_BOARD_VIDEO_DEV)
#error "build cm4_main.c with boards/cm4/board.mk's BOARD_DEFS (make cross)"
#endif
#define STR_(x) #x
#define STR(x) STR_(x)

static void usage(void)
{
    printf("usage: ballcal-fw [--video DEV] [--media DEV|none] [--width W --height H --bits B] [--gpiochip "
           "CHIP]\n"
           "                  [--trigger-line N] [--strobe-line N] [--ffs DIR]\n"
           "                  [--flash DEV] [--flash-type mtd|emmc] [--trigger-edge E] [--trigger-bias B]\n"
           "                  [--strobe-active L] [--strobe-us N] [--debounce-us N] [--trigger-delay-us D]\n"
           "                  [--match-window-us W] [--strobe-pwm CHIP:CH --pwm-hz F]\n");
    printf("The board firmware on a Raspberry Pi CM4: V4L2 capture (default %s, %sx%s %s-bit),\n",
           BC_BOARD_VIDEO_DEV, STR(BC_BOARD_WIDTH), STR(BC_BOARD_HEIGHT), STR(BC_BOARD_BITS));
    printf("stage trigger on %s line %s (%s), strobe on line %s (%s),\n", BC_BOARD_GPIOCHIP,
           STR(BC_BOARD_LINE_TRIGGER_IN), BC_BOARD_PIN_TRIGGER_IN, STR(BC_BOARD_LINE_STROBE_OUT),
           BC_BOARD_PIN_STROBE_OUT);
    printf(
        "  --media DEV|none       the media controller whose camera sensor pad is set to the capture\n"
        "                        format before streaming (default %s; skipped when absent)\n"
        "  --trigger-edge rising|falling|both  the stage output's edge that triggers (default rising)\n"
        "  --trigger-bias as-is|pull-up|pull-down  the input's bias: pull-up for an open-collector output\n"
        "  --strobe-active high|low  the strobe's active level (low for the Pi Global Shutter camera's\n"
        "                        trigger input; default high)\n"
        "  --strobe-us N          the strobe pulse's width (default %s; the Pi Global Shutter camera\n"
        "                        exposes for N + 14.26 us)\n"
        "  --debounce-us N        input edges closer than N us to an accepted one are bounces (default %s)\n"
        "  --trigger-delay-us D, --match-window-us W  a trigger at e takes the first frame stamped in\n"
        "                        [e + D, e + D + W] (docs/timing.md; default D %s, W %s)\n"
        "  --strobe-pwm CHIP:CH --pwm-hz F  clock the camera from hardware PWM channel CH of pwmchipCHIP\n"
        "                        (dtoverlay=pwm; GPIO18 is chip 0 channel 0) at F Hz, each pulse exactly\n"
        "                        --strobe-us wide, instead of one strobe per software trigger; triggers\n"
        "                        take their frames by time (the window is at least a period)\n",
        BC_BOARD_MEDIA_DEV, STR(BC_BOARD_STROBE_US), STR(BC_BOARD_DEBOUNCE_US),
        STR(BC_BOARD_TRIGGER_DELAY_US), STR(BC_BOARD_MATCH_WINDOW_US));
    printf("USB FunctionFS link at %s, parameters on %s (or an eMMC partition, 64 KiB,\n"
           "with --flash-type emmc).\n"
           "Runs until SIGTERM; a power cut at any moment keeps the committed parameters.\n",
           BC_BOARD_FFS_DIR, BC_BOARD_MTD_DEV);
}

/* The command line; defaults from board.mk. */
typedef struct cm4_args {
    const char *video, *media, *chip, *ffsdir, *fdev, *ftype;
    unsigned tline, sline, w, h, bits, delay_us, window_us, strobe_us, debounce_us, pwm_hz;
    int window_given;
    cm4_gpio_cfg gpio;
} cm4_args;

/* The index of v in names (n of them), or -1. */
static int choice(const char *v, const char *const *names, int n)
{
    int k;
    for (k = 0; k < n; k++)
        if (!strcmp(v, names[k])) return k;
    return -1;
}

/* A whole number in [lo, hi]; else 0. */
static int parse_uint(const char *s, unsigned long lo, unsigned long hi, unsigned *out)
{
    char *end = NULL;
    unsigned long v;
    if (!s[0] || s[0] == '-') return 0;
    v = strtoul(s, &end, 10);
    if (*end != '\0' || v < lo || v > hi) return 0;
    *out = (unsigned)v;
    return 1;
}

/* Parses argv into a; returns -1 to go on, else the exit status (0 after --help, 2 on a bad option). A table,
 * over 80 lines by design: one branch per option, in --help's order. */
static int parse_args(int argc, char **argv, cm4_args *a)
{
    /* the number options: name, range, and the field of cm4_args each one sets */
    static const struct {
        const char *name;
        unsigned long lo, hi;
        size_t field;
    } nums[] = {{"--trigger-line", 0, 1023, offsetof(cm4_args, tline)},
                {"--strobe-line", 0, 1023, offsetof(cm4_args, sline)},
                {"--width", 8, BC_MAX_WIDTH, offsetof(cm4_args, w)},
                {"--height", 8, BC_MAX_HEIGHT, offsetof(cm4_args, h)},
                {"--bits", 8, 16, offsetof(cm4_args, bits)},
                {"--trigger-delay-us", 0, 10000000, offsetof(cm4_args, delay_us)},
                {"--match-window-us", 1, 10000000, offsetof(cm4_args, window_us)},
                {"--strobe-us", 1, 1000000, offsetof(cm4_args, strobe_us)},
                {"--debounce-us", 0, 1000000, offsetof(cm4_args, debounce_us)},
                {"--pwm-hz", 1, 10000, offsetof(cm4_args, pwm_hz)}};
    int i;
    size_t k;
    a->video = BC_BOARD_VIDEO_DEV;
    a->media = BC_BOARD_MEDIA_DEV;
    a->chip = BC_BOARD_GPIOCHIP;
    a->ffsdir = BC_BOARD_FFS_DIR;
    a->fdev = BC_BOARD_MTD_DEV;
    a->ftype = "mtd";
    a->tline = BC_BOARD_LINE_TRIGGER_IN;
    a->sline = BC_BOARD_LINE_STROBE_OUT;
    a->w = BC_BOARD_WIDTH;
    a->h = BC_BOARD_HEIGHT;
    a->bits = BC_BOARD_BITS;
    a->delay_us = BC_BOARD_TRIGGER_DELAY_US;
    a->window_us = BC_BOARD_MATCH_WINDOW_US;
    a->strobe_us = BC_BOARD_STROBE_US;
    a->debounce_us = BC_BOARD_DEBOUNCE_US;
    a->gpio.edge = CM4_EDGE_RISING;
    a->gpio.bias = CM4_BIAS_AS_IS;
    a->gpio.strobe_active_low = 0;
    a->gpio.pwm_root = NULL;
    a->gpio.pwm_chip = a->gpio.pwm_channel = 0;
    a->gpio.pwm_hz = a->gpio.pwm_width_us = 0;
    a->pwm_hz = 0;
    a->window_given = 0;
    for (i = 1; i < argc; i++) {
        const char *o = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(o, "--help") || !strcmp(o, "-h")) {
            usage();
            return 0;
        }
        if (!v) {
            fprintf(stderr, "ballcal-fw: %s needs a value (see --help)\n", o);
            return 2;
        }
        i++;
        for (k = 0; k < sizeof nums / sizeof nums[0]; k++)
            if (!strcmp(o, nums[k].name)) break;
        if (k < sizeof nums / sizeof nums[0]) {
            if (!parse_uint(v, nums[k].lo, nums[k].hi, (unsigned *)(void *)((char *)a + nums[k].field))) {
                fprintf(stderr, "ballcal-fw: %s: '%s' is not a whole number in [%lu, %lu]\n", o, v,
                        nums[k].lo, nums[k].hi);
                return 2;
            }
            if (!strcmp(o, "--match-window-us")) a->window_given = 1;
        } else if (!strcmp(o, "--strobe-pwm")) {
            char *end = NULL;
            const unsigned long c = strtoul(v, &end, 10);
            unsigned long ch = 1000;
            if (end != v && *end == ':' && end[1] >= '0' && end[1] <= '9') ch = strtoul(end + 1, &end, 10);
            if (c > 63 || ch > 63 || *end != '\0') {
                fprintf(stderr, "ballcal-fw: --strobe-pwm must be CHIP:CHANNEL (e.g. 0:0), not '%s'\n", v);
                return 2;
            }
            a->gpio.pwm_chip = (unsigned)c;
            a->gpio.pwm_channel = (unsigned)ch;
            a->gpio.pwm_hz = 1; /* set below, once --pwm-hz is known */
        } else if (!strcmp(o, "--trigger-edge") || !strcmp(o, "--trigger-bias") ||
                   !strcmp(o, "--strobe-active")) {
            static const char *const edges[] = {"rising", "falling", "both"},
                                     *const bias[] = {"as-is", "pull-up", "pull-down"},
                                     *const act[] = {"high", "low"};
            const int is_edge = !strcmp(o, "--trigger-edge"), is_bias = !strcmp(o, "--trigger-bias");
            const int c = choice(v, is_edge ? edges : is_bias ? bias : act, is_edge || is_bias ? 3 : 2);
            if (c < 0) {
                fprintf(stderr, "ballcal-fw: %s must be %s, not '%s'\n", o,
                        is_edge   ? "rising, falling or both"
                        : is_bias ? "as-is, pull-up or pull-down"
                                  : "high or low",
                        v);
                return 2;
            }
            if (is_edge)
                a->gpio.edge = c;
            else if (is_bias)
                a->gpio.bias = c;
            else
                a->gpio.strobe_active_low = c;
        } else if (!strcmp(o, "--video"))
            a->video = v;
        else if (!strcmp(o, "--media"))
            a->media = !strcmp(v, "none") ? "" : v;
        else if (!strcmp(o, "--gpiochip"))
            a->chip = v;
        else if (!strcmp(o, "--ffs"))
            a->ffsdir = v;
        else if (!strcmp(o, "--flash"))
            a->fdev = v;
        else if (!strcmp(o, "--flash-type")) {
            if (strcmp(v, "mtd") != 0 && strcmp(v, "emmc") != 0) {
                fprintf(stderr, "ballcal-fw: --flash-type must be mtd or emmc, not '%s'\n", v);
                return 2;
            }
            a->ftype = v;
        } else {
            fprintf(stderr, "ballcal-fw: unknown option %s (see --help)\n", o);
            return 2;
        }
    }
    if (!a->gpio.pwm_hz != !a->pwm_hz) {
        fprintf(stderr, "ballcal-fw: --strobe-pwm and --pwm-hz go together (see --help)\n");
        return 2;
    }
    if (a->pwm_hz) {
        const unsigned period_us = 1000000u / a->pwm_hz;
        a->gpio.pwm_hz = a->pwm_hz;
        a->gpio.pwm_width_us = a->strobe_us;
        if (a->strobe_us >= period_us) {
            fprintf(stderr, "ballcal-fw: --strobe-us %u does not fit a %u Hz period (%u us)\n", a->strobe_us,
                    a->pwm_hz, period_us);
            return 2;
        }
        if (!a->window_given) a->window_us = period_us + a->strobe_us;
        if (a->window_us < period_us)
            fprintf(stderr,
                    "ballcal-fw: note: a %u us match window is shorter than the PWM period (%u us): triggers "
                    "between frames will be late\n",
                    a->window_us, period_us);
    }
    return -1;
}

int main(int argc, char **argv)
{
    static cm4_v4l2 cam;
    static cm4_gpio gpio;
    static cm4_ffs ffs;
    static cm4_mtd mtd;
    static bc_workspace ws;
    static bc_result res;
    static bc_fw fw;
    bc_board b;
    bc_flash flash;
    cm4_args a;
    int err = parse_args(argc, argv, &a);
    if (err >= 0) return err;
    memset(&b, 0, sizeof b);
    b.name = "cm4";
    cm4_v4l2_init(&cam, &cm4_sys_linux, a.video);
    cam.media = a.media;
    b.sensor = (bc_sensor){&cm4_v4l2_ops, &cam};
    b.clock = bc_linux_clock;
    b.width = a.w;
    b.height = a.h;
    b.bits = (uint8_t)a.bits;
    b.trigger_delay_us = a.delay_us;
    b.match_window_us = a.window_us;
    b.strobe_us = a.strobe_us;
    b.debounce_us = a.debounce_us;
    if ((err = cm4_mtd_open(&mtd, &cm4_sys_linux, a.fdev, !strcmp(a.ftype, "emmc"), 64u * 1024u, &flash)) !=
        0) {
        fprintf(stderr, "ballcal-fw: %s: cannot open the parameter flash (%s)\n", a.fdev, bc_strerror(err));
        return 1;
    }
    {
        char msg[320];
        if (cm4_flash_layout(&flash, a.fdev, msg, sizeof msg)) {
            fprintf(stderr, "ballcal-fw: %s\n", msg);
            return 1;
        }
        if (mtd.nbad) fprintf(stderr, "ballcal-fw: %s: %u bad erase blocks skipped\n", a.fdev, mtd.nbad);
    }
    b.flash = &flash;
    if ((err = cm4_gpio_open(&gpio, CM4_GPIOD_REAL, a.chip, a.tline, a.sline, &a.gpio)) != 0) {
        fprintf(stderr, "ballcal-fw: trigger lines: %s\n", gpio.err);
        return 1;
    }
    b.trigger = (bc_trigger){&cm4_trigger_ops, &gpio};
    if ((err = cm4_ffs_open(&ffs, &cm4_sys_linux, a.ffsdir)) != 0) {
        fprintf(stderr, "ballcal-fw: %s: cannot set up the FunctionFS link (is it mounted?)\n", a.ffsdir);
        return 1;
    }
    b.link = (bc_link){&cm4_ffs_ops, &ffs};
    bc_linux_catch_stop_signals();
    if ((err = bc_fw_init(&fw, &b, &ws, &res)) != 0) {
        fprintf(stderr, "ballcal-fw: board init failed: %s%s%s\n", bc_strerror(err), cam.err[0] ? ": " : "",
                cam.err);
        return 1;
    }
    while (!bc_linux_stop_requested() && (err = bc_fw_step(&fw, 1, 5)) == 0) {}
    bc_fw_shutdown(&fw);
    cm4_ffs_close(&ffs);
    cm4_gpio_close(&gpio);
    return err ? 1 : 0;
}
