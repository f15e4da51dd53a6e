/*
 * ballcal-fw for the Raspberry Pi CM4 capture board (boards/cm4/board.mk).
 * `ballcal-fw --help` for the options; defaults are the board.mk pins.
 */
#include <signal.h>
#include <stdio.h>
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
    printf(
        "usage: ballcal-fw [--video DEV] [--width W --height H --bits B] [--gpiochip CHIP]\n"
        "                  [--trigger-line N] [--strobe-line N] [--ffs DIR]\n"
        "                  [--flash DEV] [--flash-type mtd|emmc]\n"
        "The board firmware on a Raspberry Pi CM4: V4L2 capture (default " BC_BOARD_VIDEO_DEV
        ",\n" STR(BC_BOARD_WIDTH) "x" STR(BC_BOARD_HEIGHT) " " STR(
            BC_BOARD_BITS) "-bit), stage trigger on " BC_BOARD_GPIOCHIP
                           " line " STR(
                               BC_BOARD_LINE_TRIGGER_IN) " (" BC_BOARD_PIN_TRIGGER_IN "), strobe on\n"
                                                         "line " STR(
                                                             BC_BOARD_LINE_STROBE_OUT) " "
                                                                                       "(" BC_BOARD_PIN_STROBE_OUT
                                                                                       "), USB FunctionFS "
                                                                                       "link "
                                                                                       "at " BC_BOARD_FFS_DIR
                                                                                       ", parameters "
                                                                                       "on\n" BC_BOARD_MTD_DEV
                                                                                       " (or an eMMC "
                                                                                       "partition, 64 KiB, "
                                                                                       "with --flash-type "
                                                                                       "emmc).\n"
                                                                                       "Runs until SIGTERM; "
                                                                                       "a power cut at any "
                                                                                       "moment keeps the "
                                                                                       "committed "
                                                                                       "parameters.\n");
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
    const char *video = BC_BOARD_VIDEO_DEV, *chip = BC_BOARD_GPIOCHIP, *ffsdir = BC_BOARD_FFS_DIR;
    const char *fdev = BC_BOARD_MTD_DEV, *ftype = "mtd";
    unsigned tline = BC_BOARD_LINE_TRIGGER_IN, sline = BC_BOARD_LINE_STROBE_OUT;
    unsigned w = BC_BOARD_WIDTH, h = BC_BOARD_HEIGHT, bits = BC_BOARD_BITS;
    int i, err;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage();
            return 0;
        }
        if (!v) {
            fprintf(stderr, "ballcal-fw: %s needs a value (see --help)\n", a);
            return 2;
        }
        i++;
        if (!strcmp(a, "--video"))
            video = v;
        else if (!strcmp(a, "--gpiochip"))
            chip = v;
        else if (!strcmp(a, "--ffs"))
            ffsdir = v;
        else if (!strcmp(a, "--flash"))
            fdev = v;
        else if (!strcmp(a, "--flash-type"))
            ftype = v;
        else if (!strcmp(a, "--trigger-line"))
            tline = (unsigned)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--strobe-line"))
            sline = (unsigned)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--width"))
            w = (unsigned)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--height"))
            h = (unsigned)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--bits"))
            bits = (unsigned)strtoul(v, NULL, 10);
        else {
            fprintf(stderr, "ballcal-fw: unknown option %s (see --help)\n", a);
            return 2;
        }
    }
    memset(&b, 0, sizeof b);
    b.name = "cm4";
    cm4_v4l2_init(&cam, &cm4_sys_linux, video);
    b.sensor = (bc_sensor){&cm4_v4l2_ops, &cam};
    b.clock = bc_linux_clock;
    b.width = w;
    b.height = h;
    b.bits = (uint8_t)bits;
    if ((err = cm4_mtd_open(&mtd, &cm4_sys_linux, fdev, !strcmp(ftype, "emmc"), 64u * 1024u, &flash)) != 0) {
        fprintf(stderr, "ballcal-fw: %s: cannot open the parameter flash (%s)\n", fdev, bc_strerror(err));
        return 1;
    }
    b.flash = &flash;
    if ((err = cm4_gpio_open(&gpio, &cm4_gpiod_real, chip, tline, sline)) != 0) {
        fprintf(stderr, "ballcal-fw: %s lines %u/%u: cannot request the trigger lines\n", chip, tline, sline);
        return 1;
    }
    b.trigger = (bc_trigger){&cm4_trigger_ops, &gpio};
    if ((err = cm4_ffs_open(&ffs, &cm4_sys_linux, ffsdir)) != 0) {
        fprintf(stderr, "ballcal-fw: %s: cannot set up the FunctionFS link (is it mounted?)\n", ffsdir);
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
