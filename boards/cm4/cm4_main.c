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

static void usage(void)
{
    printf("usage: ballcal-fw [--video DEV] [--width W --height H --bits B] [--gpiochip CHIP]\n"
           "                  [--trigger-line N] [--strobe-line N] [--ffs DIR]\n"
           "                  [--flash DEV] [--flash-type mtd|emmc]\n"
           "The board firmware on a Raspberry Pi CM4: V4L2 capture (default /dev/video0,\n"
           "1280x800 8-bit), stage trigger on gpiochip0 line 17 (GPIO17), strobe on\n"
           "line 27 (GPIO27), USB FunctionFS link at /dev/ffs-ballcal, parameters on\n"
           "/dev/mtd0 (or an eMMC partition, 64 KiB, with --flash-type emmc).\n"
           "Runs until SIGTERM; a power cut at any moment keeps the committed parameters.\n");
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
    const char *video = "/dev/video0", *chip = "gpiochip0", *ffsdir = "/dev/ffs-ballcal", *fdev = "/dev/mtd0";
    const char *ftype = "mtd";
    unsigned tline = 17, sline = 27, w = 1280, h = 800, bits = 8;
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
    b.sensor = &cm4_v4l2_ops;
    b.sensor_ctx = &cam;
    b.clock = &bc_linux_clock_ops;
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
    b.trigger = &cm4_trigger_ops;
    b.trigger_ctx = &gpio;
    if ((err = cm4_ffs_open(&ffs, &cm4_sys_linux, ffsdir)) != 0) {
        fprintf(stderr, "ballcal-fw: %s: cannot set up the FunctionFS link (is it mounted?)\n", ffsdir);
        return 1;
    }
    b.link = &cm4_ffs_ops;
    b.link_ctx = &ffs;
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
