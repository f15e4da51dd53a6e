/*
 * The sim board: the firmware as a Linux process (`ballcal-fw --help`).
 * Sensor: a camera on the simulated precision stage (sim_sensor.c); trigger:
 * emulated GPIO lines (sim_gpio.c); link: a Unix socket (sim_link.c); flash:
 * a file with NOR or eMMC geometry (sim_flash.c); clock: CLOCK_MONOTONIC.
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fw.h"
#include "fw_linux.h"
#include "sim_board.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_link.h"
#include "sim_sensor.h"

#define SIM_FLASH_SIZE (64u * 1024u)

typedef struct offline_ctx {
    sim_sensor *sen;
    int json;
    double sum2, worst;
    uint32_t matched, flagged, missed;
} offline_ctx;

/* Offline mode: each frame's centres against the simulator's ground truth. */
static void offline_sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *r, uint32_t proc_us)
{
    offline_ctx *c = ctx;
    const bcr_scene *sc = &c->sen->cur;
    uint32_t k;
    int i;
    if (err) {
        printf("{\"seq\":%u,\"error\":\"%s\"}\n", seq, bc_strerror(err));
        return;
    }
    if (c->json)
        printf("{\"seq\":%u,\"ts_us\":%llu,\"proc_us\":%u,\"spheres\":[", seq, (unsigned long long)ts,
               proc_us);
    for (k = 0; k < r->count; k++) {
        const bc_sphere *s = &r->s[k];
        double u = s->u / 65536.0, v = s->v / 65536.0, best = 1e30;
        for (i = 0; i < sc->nspheres; i++) {
            double tu, tv, uu, vu, d;
            bcr_truth(sc, i, &tu, &tv, &uu, &vu);
            d = hypot(tu - u, tv - v);
            if (d < best) best = d;
        }
        if (c->json)
            printf("%s{\"u\":%.4f,\"v\":%.4f,\"flags\":%u,\"err_px\":%.4f,\"levels_px\":[%.5f,%.5f,%.5f]}",
                   k ? "," : "", u, v, s->flags, best, s->level_shift[0] / 65536.0, s->level_shift[1] / 65536.0,
                   s->level_noise / 65536.0);
        if (s->flags) {
            c->flagged++;
            continue;
        }
        c->matched++;
        c->sum2 += best * best;
        if (best > c->worst) c->worst = best;
    }
    if (r->count < (uint32_t)sc->nspheres) c->missed += (uint32_t)sc->nspheres - r->count;
    if (c->json) printf("]}\n");
}

static void usage(void)
{
    printf("usage: ballcal-fw --link unix:PATH --flash FILE [--scene SCENE.json] [options]\n"
           "       ballcal-fw --frames N [--scene SCENE.json] [--json]\n"
           "\n"
           "The board firmware on the sim board (an x86 process).\n"
           "\n"
           "Service mode (--link): boots the parameters from FILE (two slots; factory\n"
           "defaults, flagged, when neither is valid), listens on the Unix socket PATH for\n"
           "the host (`ballcal board ... --device unix:PATH`), and on every trigger\n"
           "captures a frame of the simulated stage, measures it and streams the results.\n"
           "Runs until SIGTERM or SIGINT. Every flash write goes straight to FILE, so a\n"
           "kill at any moment is a power cut: committed parameters are never lost.\n"
           "\n"
           "  --link unix:PATH     socket to listen on (one host at a time)\n"
           "  --flash FILE         parameter flash image (created erased when missing)\n"
           "  --flash-type T       nor (64 KiB, 4 KiB sectors, 256 B pages; default) or\n"
           "                       emmc (64 KiB partition of 512 B blocks)\n"
           "  --scene SCENE.json   camera, spheres on the stage carriage, stage pose and\n"
           "                       positions (docs/formats.md); default: 12 spheres of\n"
           "                       15 mm on a plate, 32 stage positions, f = 2000 px\n"
           "  --rate HZ            the stage triggers by itself at HZ (default: the\n"
           "                       scene's stage.rate_hz; 0 = host software triggers);\n"
           "                       above 0 implies --prewarm\n"
           "  --prewarm            render every stage position before serving\n"
           "  --free-run HZ        the camera runs free at HZ instead of being triggered by\n"
           "                       the stage's line; each trigger takes the frame that\n"
           "                       started in its window (docs/timing.md); implies --prewarm\n"
           "  --frame-jitter-us J  free-running: frame timestamps off by up to +-J us (0)\n"
           "  --stage-jitter-us J  the stage's trigger period varies by up to +-J us (0)\n"
           "\n"
           "Offline mode (--frames N): measures N frames (exact correction, the scene's\n"
           "camera) with triggers at 15 fps and prints the accuracy against the\n"
           "simulator's ground truth and the processing time (--json: a line per frame,\n"
           "each sphere's u, v, flags, err_px against the truth and levels_px: the\n"
           "levels test's cos and sin terms and their 1 sigma, px).\n");
}

static int fail(const char *msg, const char *what)
{
    fprintf(stderr, "ballcal-fw: %s%s%s\n", msg, what ? ": " : "", what ? what : "");
    return 2;
}

/* A number option's value, whole and finite, in [lo, hi]; else 0 (the caller names the option). */
static int parse_num(const char *s, double lo, double hi, double *out)
{
    char *end = NULL;
    double v = strtod(s, &end);
    if (end == s || *end != '\0' || !isfinite(v) || v < lo || v > hi) return 0;
    *out = v;
    return 1;
}

/* The command line. */
typedef struct sim_args {
    const char *link, *flash, *scene, *ftype;
    long frames; /* -1: service mode */
    double rate; /* -1: the scene's */
    double free_run_hz, frame_jitter_us, stage_jitter_us;
    int json, prewarm;
} sim_args;

/* Parses argv into a; returns -1 to go on, else the exit status (0 after --help, 2 on a bad option). */
static int parse_args(int argc, char **argv, sim_args *a)
{
    double num;
    int i;
    a->link = a->flash = a->scene = NULL;
    a->ftype = "nor";
    a->frames = -1;
    a->rate = -1;
    a->free_run_hz = a->frame_jitter_us = a->stage_jitter_us = 0;
    a->json = a->prewarm = 0;
    for (i = 1; i < argc; i++) {
        const char *o = argv[i];
        int more = i + 1 < argc;
        if (!strcmp(o, "--help") || !strcmp(o, "-h")) {
            usage();
            return 0;
        } else if (!strcmp(o, "--link") && more)
            a->link = argv[++i];
        else if (!strcmp(o, "--flash") && more)
            a->flash = argv[++i];
        else if (!strcmp(o, "--flash-type") && more)
            a->ftype = argv[++i];
        else if (!strcmp(o, "--scene") && more)
            a->scene = argv[++i];
        else if (!strcmp(o, "--rate") && more) {
            if (!parse_num(argv[++i], 0, 1e5, &a->rate))
                return fail("--rate: needs a number of triggers per second in [0, 100000]", argv[i]);
        } else if (!strcmp(o, "--free-run") && more) {
            if (!parse_num(argv[++i], 0.1, 1000, &a->free_run_hz))
                return fail("--free-run: needs a frame rate in [0.1, 1000] Hz", argv[i]);
            a->prewarm = 1;
        } else if (!strcmp(o, "--frame-jitter-us") && more) {
            if (!parse_num(argv[++i], 0, 100000, &a->frame_jitter_us))
                return fail("--frame-jitter-us: needs a number of microseconds in [0, 100000]", argv[i]);
        } else if (!strcmp(o, "--stage-jitter-us") && more) {
            if (!parse_num(argv[++i], 0, 100000, &a->stage_jitter_us))
                return fail("--stage-jitter-us: needs a number of microseconds in [0, 100000]", argv[i]);
        } else if (!strcmp(o, "--frames") && more) {
            if (!parse_num(argv[++i], 0, 1e9, &num) || num != floor(num))
                return fail("--frames: needs a whole number in [0, 1000000000]", argv[i]);
            a->frames = (long)num;
        } else if (!strcmp(o, "--json"))
            a->json = 1;
        else if (!strcmp(o, "--prewarm"))
            a->prewarm = 1;
        else
            return fail("unknown option or missing value (see --help)", o);
    }
    if (a->frames >= 0 && (a->free_run_hz > 0 || a->frame_jitter_us > 0 || a->stage_jitter_us > 0))
        return fail(
            "--free-run, --frame-jitter-us and --stage-jitter-us are for service mode (--link), not --frames",
            NULL);
    if (a->frame_jitter_us > 0 && a->free_run_hz <= 0)
        return fail("--frame-jitter-us needs --free-run (a triggered camera's stamps are the edge's)", NULL);
    return -1;
}

/* The board's parts: one instance, in static storage (the workspace and flash image are large). */
typedef struct sim_parts {
    sim_scene scene;
    sim_sensor sen;
    sim_gpio gpio;
    sim_link link;
    sim_flash flash;
    uint8_t flash_mem[SIM_FLASH_SIZE];
    bc_workspace ws;
    bc_result res;
    bc_fw fw;
    bc_flash fdev;
} sim_parts;

/* Offline mode: frames triggers at 15 fps, the exact correction with the scene's camera, and the accuracy
 * against the simulator's truth. Exit status 1 when no sphere was measured. */
static int run_offline(sim_parts *sp, bc_board *board, long frames, int json)
{
    offline_ctx oc;
    bc_fw *fw = &sp->fw;
    const sim_scene *scene = &sp->scene;
    bc_params *p = &fw->store.params;
    uint32_t k;
    uint64_t t0;
    int err;
    memset(&oc, 0, sizeof oc);
    oc.sen = &sp->sen;
    oc.json = json;
    fw->sink = offline_sink;
    fw->sink_ctx = &oc;
    if ((err = bc_fw_init(fw, board, &sp->ws, &sp->res)) != 0)
        return fail("board init failed", bc_strerror(err));
    p->correction = BC_CORR_EXACT;
    p->has_camera = 1;
    p->cam.fx = (bc_q16_t)lround(scene->base.cam.fx * 65536.0);
    p->cam.fy = (bc_q16_t)lround(scene->base.cam.fy * 65536.0);
    p->cam.cx = (bc_q16_t)lround(scene->base.cam.cx * 65536.0);
    p->cam.cy = (bc_q16_t)lround(scene->base.cam.cy * 65536.0);
    for (k = 0; k < 5; k++) p->cam.dist[k] = (bc_q28_t)lround(scene->base.cam.dist[k] * 268435456.0);
    p->radius_mm = (bc_q16_t)lround(scene->base.s[0].r * 65536.0);
    if ((err = bc_params_check(p)) != 0)
        return fail("scene camera does not fit the fixed-point ranges", bc_strerror(err));
    fw->period_us = 66667u;
    if ((err = sim_sensor_prewarm(&sp->sen)) != 0) return fail("render failed", bc_strerror(err));
    t0 = bc_linux_now_us();
    for (k = 0; k < (uint32_t)frames; k++) {
        uint64_t ts = t0 + (uint64_t)k * 66667u;
        sim_sensor_expose(&sp->sen, ts); /* the stage's trigger line also triggers the camera */
        if ((err = bc_fw_on_edge(fw, ts)) != 0) return fail("frame failed", bc_strerror(err));
    }
    if (oc.matched == 0) { /* no accuracy to report: say so, not "rms 0.0000" */
        fprintf(
            stderr,
            "ballcal-fw: %u frames, no sphere measured (%u flagged, %u missed): nothing to score against the "
            "truth\n",
            fw->stat[BC_STAT_FRAMES], oc.flagged, oc.missed);
    } else
        printf(
            "sim board: %u frames, %u spheres measured, %u flagged, %u missed; exact rms %.4f px, worst %.4f "
            "px; core %.2f ms/frame mean, %.2f ms worst; overruns %u at 15 fps\n",
            fw->stat[BC_STAT_FRAMES], oc.matched, oc.flagged, oc.missed, sqrt(oc.sum2 / oc.matched), oc.worst,
            fw->stat[BC_STAT_FRAMES] ? (double)fw->total_us / fw->stat[BC_STAT_FRAMES] / 1000.0 : 0.0,
            (double)fw->worst_us / 1000.0, fw->stat[BC_STAT_OVERRUNS]);
    bc_fw_shutdown(fw);
    sim_sensor_free(&sp->sen);
    return oc.matched == 0 ? 1 : 0;
}

/* Service mode: the flash file, the GPIO trigger, the Unix-socket link, then the firmware's loop until
 * SIGTERM or SIGINT. */
static int run_service(sim_parts *sp, bc_board *board, const sim_args *a)
{
    bc_fw *fw = &sp->fw;
    int err, created = 0;
    if (!a->link || strncmp(a->link, "unix:", 5) != 0 || !a->link[5])
        return fail("--link unix:PATH is required (or --frames N for an offline run)", a->link);
    if (!a->flash) return fail("--flash FILE is required", NULL);
    {
        uint32_t es = 4096, ps = 256;
        if (!strcmp(a->ftype, "emmc"))
            es = ps = 512;
        else if (strcmp(a->ftype, "nor") != 0)
            return fail("--flash-type must be nor or emmc", a->ftype);
        err = sim_flash_open_file(&sp->flash, sp->flash_mem, a->flash, SIM_FLASH_SIZE, es, ps, &created);
        if (err == BC_ERR_FORMAT)
            return fail("flash file has another size than the 64 KiB region; left untouched", a->flash);
        if (err) return fail("cannot open the flash file", a->flash);
        sp->fdev = sim_flash_dev(&sp->flash);
        board->flash = &sp->fdev;
    }
    sim_gpio_init(&sp->gpio, bc_linux_clock, a->rate >= 0 ? a->rate : sp->scene.rate_hz, 1);
    if (a->stage_jitter_us > 0 && (sp->gpio.rate_hz <= 0 || a->stage_jitter_us >= 0.5e6 / sp->gpio.rate_hz))
        return fail(
            "--stage-jitter-us must be under half the stage's trigger period (and needs --rate or the "
            "scene's rate_hz)",
            NULL);
    sim_gpio_stage_jitter(&sp->gpio, (uint32_t)a->stage_jitter_us, sp->scene.base.seed + 29u);
    board->trigger = sim_trigger_dev(&sp->gpio);
    if (a->free_run_hz > 0) {
        const uint32_t period = (uint32_t)lround(1e6 / a->free_run_hz), jit = (uint32_t)a->frame_jitter_us;
        if (jit >= period / 4u)
            return fail("--frame-jitter-us must be under a quarter of the frame period", NULL);
        sim_sensor_free_run(&sp->sen, period, jit, &sp->gpio, bc_linux_clock, 1, sp->scene.base.seed + 31u);
        sim_free_run_window(period, jit, board);
    } else {
        sp->gpio.wire = sim_sensor_expose; /* the stage's line and the strobe trigger the camera */
        sp->gpio.wire_ctx = &sp->sen;
    }
    /* A stage that triggers by itself needs frames at the camera's pace from the first trigger: rendered
     * lazily, each position's first frame took 30-60 ms and a 30 Hz stream lost half its first round as
     * late frames (35 of 128). Rendered before the link opens, so that a host that connects is answered
     * at once (it waits for the socket to appear). */
    if ((a->prewarm || sp->gpio.rate_hz > 0) && (err = sim_sensor_prewarm(&sp->sen)) != 0)
        return fail("render failed", bc_strerror(err));
    if ((err = sim_link_open(&sp->link, a->link + 5)) != 0)
        return fail(err == BC_ERR_BUSY ? "another ballcal-fw serves this link (stop it first)"
                                       : "cannot listen on (not a socket there, or a path too long)",
                    a->link);
    board->link = sim_link_dev(&sp->link);
    bc_linux_catch_stop_signals();
    if ((err = bc_fw_init(fw, board, &sp->ws, &sp->res)) != 0) {
        sim_link_close(&sp->link);
        return fail("board init failed", bc_strerror(err));
    }
    fprintf(
        stderr,
        "ballcal-fw: sim board %ux%u %u-bit, %d spheres, %d stage positions; flash %s (%s%s); parameters: %s "
        "(seq %u); listening on %s\n",
        sp->sen.width, sp->sen.height, sp->sen.bits, sp->scene.base.nspheres,
        sp->scene.staged ? sp->scene.npos : 1, a->flash, a->ftype, created ? ", new" : "",
        fw->store.factory ? "factory defaults"
        : fw->store.slot  ? "slot B"
                          : "slot A",
        fw->store.seq, a->link);
    while (!bc_linux_stop_requested()) {
        err = bc_fw_step(fw, 2, 3);
        if (err) {
            fprintf(stderr, "ballcal-fw: %s\n", bc_strerror(err));
            break;
        }
    }
    bc_fw_shutdown(fw);
    fprintf(stderr, "ballcal-fw: stopped (%u frames, %u commands, %u overruns)\n", fw->stat[BC_STAT_FRAMES],
            fw->stat[BC_STAT_COMMANDS], fw->stat[BC_STAT_OVERRUNS]);
    sim_link_close(&sp->link);
    sim_flash_close(&sp->flash);
    sim_sensor_free(&sp->sen);
    return err ? 1 : 0;
}

int main(int argc, char **argv)
{
    static sim_parts sp;
    sim_args a;
    bc_board board;
    int rc = parse_args(argc, argv, &a);
    if (rc >= 0) return rc;
    if (a.scene) {
        char msg[512];
        if (sim_scene_load(a.scene, &sp.scene, msg, sizeof msg)) return fail(msg, NULL);
    } else
        sim_scene_default(&sp.scene);
    sim_sensor_init(&sp.sen, &sp.scene);
    board = sim_board("sim", &sp.sen, bc_linux_clock);
    return a.frames >= 0 ? run_offline(&sp, &board, a.frames, a.json) : run_service(&sp, &board, &a);
}
