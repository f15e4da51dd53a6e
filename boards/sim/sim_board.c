/*
 * The sim board: the firmware as a Linux process. Its sensor renders frames
 * of spheres on a simulated precision stage (bc_render.c) and its clock is
 * CLOCK_MONOTONIC. `ballcal-fw --help` for the options.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "app.h"
#include "bc_render.h"

typedef struct sim_sensor {
    bcr_scene base;    /* spheres at stage position 0 */
    double step_mm[3]; /* stage step per frame */
    uint32_t frame, nframes;
    uint16_t *px;
    double *work;
    uint8_t *buf; /* frame buffer handed to the core */
    int open, started, busy;
    bcr_scene cur; /* scene of the frame in flight (ground truth) */
} sim_sensor;

static int s_open(void *ctx)
{
    sim_sensor *s = ctx;
    size_t n = (size_t)s->base.cam.width * (size_t)s->base.cam.height;
    s->px = malloc(n * sizeof *s->px);
    s->work = malloc(2 * n * sizeof *s->work);
    s->buf = malloc(n * 2);
    if (!s->px || !s->work || !s->buf) return BC_ERR_IO;
    s->open = 1;
    return BC_OK;
}
static int s_set_format(void *ctx, uint32_t w, uint32_t h, uint8_t bits)
{
    sim_sensor *s = ctx;
    if (s->open) return BC_ERR_BUSY;
    if (w < 8 || h < 8 || w > BC_MAX_WIDTH || h > BC_MAX_HEIGHT || bits < 8 || bits > 16) return BC_ERR_ARG;
    s->base.cam.width = (int)w;
    s->base.cam.height = (int)h;
    s->base.bits = bits;
    return BC_OK;
}
static int s_start(void *ctx)
{
    sim_sensor *s = ctx;
    if (!s->open) return BC_ERR_ARG;
    s->started = 1;
    return BC_OK;
}
static int s_dequeue(void *ctx, bc_frame *f, uint32_t *seq, uint64_t *ts, uint32_t timeout_ms)
{
    sim_sensor *s = ctx;
    int i, k;
    size_t n, j;
    (void)timeout_ms;
    if (!s->started) return BC_ERR_ARG;
    if (s->busy) return BC_ERR_BUSY;
    if (s->frame >= s->nframes) return BC_ERR_NOT_FOUND;
    s->cur = s->base;
    s->cur.seed = s->base.seed + s->frame;
    for (i = 0; i < s->cur.nspheres; i++)
        for (k = 0; k < 3; k++) s->cur.s[i].c[k] += s->step_mm[k] * s->frame;
    if (bcr_render(&s->cur, s->px, s->work)) return BC_ERR_IO;
    n = (size_t)s->cur.cam.width * (size_t)s->cur.cam.height;
    if (s->cur.bits == 8)
        for (j = 0; j < n; j++) s->buf[j] = (uint8_t)s->px[j];
    else
        memcpy(s->buf, s->px, n * 2);
    f->data = s->buf;
    f->width = (uint32_t)s->cur.cam.width;
    f->height = (uint32_t)s->cur.cam.height;
    f->bits = (uint8_t)s->cur.bits;
    f->stride = f->width * (f->bits > 8 ? 2u : 1u);
    *seq = s->frame;
    *ts = (uint64_t)s->frame * 66667u; /* 15 fps trigger timestamps */
    s->frame++;
    s->busy = 1;
    return BC_OK;
}
static int s_requeue(void *ctx, const bc_frame *f)
{
    sim_sensor *s = ctx;
    if (!s->busy || f->data != s->buf) return BC_ERR_ARG;
    s->busy = 0;
    return BC_OK;
}
static int s_stop(void *ctx)
{
    sim_sensor *s = ctx;
    free(s->px);
    free(s->work);
    free(s->buf);
    s->px = NULL;
    s->work = NULL;
    s->buf = NULL;
    s->open = s->started = 0;
    return BC_OK;
}
static const bc_sensor_ops sim_sensor_ops = {s_open, s_set_format, s_start, s_dequeue, s_requeue, s_stop};

static uint64_t c_now(void *ctx)
{
    struct timespec t;
    (void)ctx;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000u + (uint64_t)t.tv_nsec / 1000u;
}
static const bc_clock_ops sim_clock_ops = {c_now};

typedef struct sink_ctx {
    sim_sensor *sen;
    int json;
    double sum2_exact, worst;
    uint32_t matched, flagged, missed;
} sink_ctx;

static void sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *r, uint64_t proc_us)
{
    sink_ctx *c = ctx;
    const bcr_scene *sc = &c->sen->cur;
    int i;
    uint32_t k;
    if (err) {
        printf("{\"seq\":%u,\"error\":\"%s\"}\n", seq, bc_strerror(err));
        return;
    }
    if (c->json)
        printf("{\"seq\":%u,\"ts_us\":%llu,\"proc_us\":%llu,\"spheres\":[", seq, (unsigned long long)ts,
               (unsigned long long)proc_us);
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
            printf("%s{\"u\":%.4f,\"v\":%.4f,\"flags\":%u,\"err_px\":%.4f}", k ? "," : "", u, v, s->flags,
                   best);
        if (s->flags) {
            c->flagged++;
            continue;
        }
        c->matched++;
        c->sum2_exact += best * best;
        if (best > c->worst) c->worst = best;
    }
    if (r->count < (uint32_t)sc->nspheres) c->missed += (uint32_t)sc->nspheres - r->count;
    if (c->json) printf("]}\n");
}

static void usage(void)
{
    printf("usage: ballcal-fw [--frames N] [--seed S] [--bits 8|16] [--k1 K] [--json]\n"
           "Runs the board application on the sim board: the sensor renders frames of 12\n"
           "spheres (r = 15 mm, z = 700..1000 mm, f = 1500 px, 1392x1040) stepped by a\n"
           "simulated stage, the core measures every frame (exact correction), and the\n"
           "firmware reports per-frame results (--json) and an accuracy summary against\n"
           "the simulator's ground truth.\n");
}

int main(int argc, char **argv)
{
    static sim_sensor sen;
    static bc_workspace ws;
    static bc_result res;
    bc_board board = {"sim", &sim_sensor_ops, &sen, &sim_clock_ops, NULL, NULL};
    bc_params p;
    bc_app_stats st;
    sink_ctx sc;
    uint32_t frames = 20;
    unsigned long seed = 1;
    int bits = 8, json = 0, i, err;
    double k1 = -0.05;
    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--frames") && i + 1 < argc)
            frames = (uint32_t)strtoul(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
            seed = strtoul(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--bits") && i + 1 < argc)
            bits = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--k1") && i + 1 < argc)
            k1 = atof(argv[++i]);
        else if (!strcmp(argv[i], "--json"))
            json = 1;
        else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage();
            return 0;
        } else {
            fprintf(stderr, "ballcal-fw: unknown option %s (see --help)\n", argv[i]);
            return 2;
        }
    }
    if (bits != 8 && bits != 16) {
        fprintf(stderr, "ballcal-fw: --bits must be 8 or 16\n");
        return 2;
    }
    memset(&sen, 0, sizeof sen);
    bcr_scene_default(&sen.base);
    sen.base.cam.fx = sen.base.cam.fy = 1500;
    sen.base.cam.dist[0] = k1;
    sen.base.bits = bits;
    if (bits == 16) {
        sen.base.bg *= 256;
        sen.base.fg *= 256;
        sen.base.noise *= 256;
    }
    sen.base.seed = seed;
    {
        /* 12 spheres on a 4 x 3 grid of the stage plate, tilted in depth */
        int gx, gy, n = 0;
        for (gy = 0; gy < 3; gy++)
            for (gx = 0; gx < 4; gx++) {
                bcr_sphere *s = &sen.base.s[n++];
                s->c[0] = -330.0 + 220.0 * gx + 7.0 * gy;
                s->c[1] = -190.0 + 190.0 * gy;
                s->c[2] = 760.0 + 40.0 * gx + 30.0 * gy;
                s->r = 15.0;
            }
        sen.base.nspheres = n;
    }
    sen.step_mm[0] = 1.7;
    sen.step_mm[1] = -1.1;
    sen.step_mm[2] = 4.0;
    sen.nframes = frames;
    bc_params_default(&p);
    p.correction = BC_CORR_EXACT;
    p.has_camera = 1;
    p.cam.fx = p.cam.fy = (bc_q16_t)lround(sen.base.cam.fx * 65536.0);
    p.cam.cx = (bc_q16_t)lround(sen.base.cam.cx * 65536.0);
    p.cam.cy = (bc_q16_t)lround(sen.base.cam.cy * 65536.0);
    p.cam.dist[0] = (bc_q28_t)lround(k1 * 268435456.0);
    p.radius_mm = 15 * 65536;
    memset(&sc, 0, sizeof sc);
    sc.sen = &sen;
    sc.json = json;
    err = bc_app_run(&board, &p, &ws, &res, frames, 66667u, sink, &sc, &st);
    if (err) {
        fprintf(stderr, "ballcal-fw: %s\n", bc_strerror(err));
        return 1;
    }
    printf(
        "sim board: %u frames, %u spheres measured, %u flagged, %u missed; exact rms %.4f px, worst %.4f px; "
        "core %.2f ms/frame mean, %.2f ms worst; overruns %u at 15 fps\n",
        st.frames, sc.matched, sc.flagged, sc.missed, sc.matched ? sqrt(sc.sum2_exact / sc.matched) : 0.0,
        sc.worst, st.frames ? (double)st.total_us / st.frames / 1000.0 : 0.0, (double)st.worst_us / 1000.0,
        st.overruns);
    return (sc.matched == 0) ? 1 : 0;
}
