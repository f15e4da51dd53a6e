/*
 * core_run: the core's per-frame job (bc_detect_spheres) on PGM frames, with
 * every field of the result printed as integers, so that a bare-metal run on
 * an emulated Cortex-M7 (mps2_an500.c) and an x86 run of the same source
 * (host.c) can be compared line by line (tools/core_mcu_run.sh).
 *
 *   core_run [--count-check] FRAME[@fx,fy,cx,cy,k1,k2,p1,p2,k3,radius_mm] ...
 *
 * A camera after '@' is given as the core holds it: fx, fy, cx, cy and
 * radius_mm in Q16, k1..k3 in Q28 (decimal integers); with it the exact
 * correction and the 3D centre run too. Each frame prints
 *   frame NAME WxH bits B count N blobs M ...     the bc_result header
 *   sphere I u v ...                             one line per sphere
 *   measure NAME instructions N blob_pass B stack S workspace W
 * (B: bc_find_blobs alone, the threshold and component pass bc_detect_spheres
 * begins with; the rest of N is the spheres' outlines and fits)
 * (--count-check counts a loop of 10^6 two-instruction iterations: "count-check
 * loop iterations 1000000 expected 2000000 counted N")
 * and the program exits non-zero on the first frame it cannot read or the
 * core refuses (its line says why).
 */
#include <string.h>

#include "ballcal/bc_core.h"
#include "core_run_plat.h"

/* Caller-owned state of the core (no heap: static storage of the harness). */
static bc_workspace g_ws;
static bc_result g_res;

/* ---- output ---------------------------------------------------------------- */
typedef struct line {
    char s[1024];
    size_t n;
} line;

static void put_s(line *l, const char *s)
{
    while (*s && l->n + 1 < sizeof l->s) l->s[l->n++] = *s++;
    l->s[l->n] = 0;
}

static void put_i(line *l, int64_t v)
{
    char t[24];
    int k = 0;
    uint64_t m = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    do {
        t[k++] = (char)('0' + (int)(m % 10u));
        m /= 10u;
    } while (m);
    if (v < 0) t[k++] = '-';
    put_s(l, " ");
    while (k) {
        char c[2] = {t[--k], 0};
        put_s(l, c);
    }
}

static void put_kv(line *l, const char *k, int64_t v)
{
    put_s(l, " ");
    put_s(l, k);
    put_i(l, v);
}

static void emit(line *l)
{
    put_s(l, "\n");
    plat_write(l->s);
    l->n = 0;
    l->s[0] = 0;
}

/* ---- input ----------------------------------------------------------------- */
/* Parses a decimal integer at *p (optional '-'), bounded to +-2^40. */
static int parse_int(const char **p, int64_t *v)
{
    const char *s = *p;
    int neg = (*s == '-');
    int64_t x = 0;
    int digits = 0;
    if (neg) s++;
    while (*s >= '0' && *s <= '9') {
        x = x * 10 + (*s++ - '0');
        if (x > ((int64_t)1 << 40)) return -1;
        digits++;
    }
    if (!digits) return -1;
    *v = neg ? -x : x;
    *p = s;
    return 0;
}

/* Binary PGM (P5), maxval 1..65535, one image; 16-bit samples big-endian,
 * converted in place to host order. Bounded by len at every step. */
static int parse_pgm(uint8_t *buf, size_t len, bc_frame *f, const char **why)
{
    size_t i = 2;
    int64_t v[3];
    int k;
    if (len < 2 || buf[0] != 'P' || buf[1] != '5') {
        *why = "not a binary PGM (P5)";
        return -1;
    }
    for (k = 0; k < 3; k++) {
        int64_t x = 0;
        int digits = 0;
        for (;;) { /* whitespace and comments */
            if (i >= len) {
                *why = "header ends early";
                return -1;
            }
            if (buf[i] == '#') {
                while (i < len && buf[i] != '\n') i++;
            } else if (buf[i] == ' ' || buf[i] == '\t' || buf[i] == '\n' || buf[i] == '\r') {
                i++;
            } else {
                break;
            }
        }
        while (i < len && buf[i] >= '0' && buf[i] <= '9' && digits < 6) {
            x = x * 10 + (buf[i++] - '0');
            digits++;
        }
        if (!digits || i >= len || x < 1) {
            *why = "bad width, height or maxval";
            return -1;
        }
        v[k] = x;
    }
    i++; /* the single whitespace before the samples */
    if (v[0] > (int64_t)BC_MAX_WIDTH || v[1] > (int64_t)BC_MAX_HEIGHT || v[2] > 65535) {
        *why = "width, height or maxval beyond the core's bounds";
        return -1;
    }
    {
        size_t bpp = v[2] > 255 ? 2u : 1u;
        size_t need = (size_t)v[0] * (size_t)v[1] * bpp;
        uint8_t bits = 1;
        if (len - i < need) {
            *why = "fewer samples than width x height";
            return -1;
        }
        while (bits < 16 && ((int64_t)1 << bits) <= v[2]) bits++;
        if (bpp == 2) {
            /* to host order, and to a 2-byte aligned start */
            size_t j;
            uint8_t *dst = buf;
            for (j = 0; j < need; j += 2) {
                uint16_t s = (uint16_t)((buf[i + j] << 8) | buf[i + j + 1]);
                memcpy(dst + j, &s, 2);
            }
        } else {
            memmove(buf, buf + i, need);
            bits = 8;
        }
        f->data = buf;
        f->width = (uint32_t)v[0];
        f->height = (uint32_t)v[1];
        f->stride = (uint32_t)((size_t)v[0] * bpp);
        f->bits = bpp == 2 ? (bits < 9 ? 9 : bits) : 8;
    }
    return 0;
}

/* "@fx,fy,cx,cy,k1,k2,p1,p2,k3,radius_mm" after a frame's name */
static int parse_camera(const char *s, bc_params *p)
{
    int64_t v[10];
    int k;
    for (k = 0; k < 10; k++) {
        if (parse_int(&s, &v[k])) return -1;
        if (k < 9 && *s++ != ',') return -1;
    }
    if (*s) return -1;
    p->has_camera = 1;
    p->cam.fx = (bc_q16_t)v[0];
    p->cam.fy = (bc_q16_t)v[1];
    p->cam.cx = (bc_q16_t)v[2];
    p->cam.cy = (bc_q16_t)v[3];
    for (k = 0; k < 5; k++) p->cam.dist[k] = (bc_q28_t)v[4 + k];
    p->radius_mm = (bc_q16_t)v[9];
    p->correction = BC_CORR_EXACT;
    return 0;
}

/* ---- one frame ------------------------------------------------------------- */
static int run_frame(char *arg)
{
    char *at = strchr(arg, '@');
    const char *why = "";
    size_t cap;
    uint8_t *buf = plat_frame_buf(&cap);
    bc_params p;
    bc_frame f;
    line l = {{0}, 0};
    long n;
    int err;
    uint32_t i;
    uint64_t insns, blobs_insns;
    uint32_t stack;

    bc_params_default(&p);
    if (at) {
        *at = 0;
        if (parse_camera(at + 1, &p)) {
            put_s(&l, "error ");
            put_s(&l, arg);
            put_s(&l, ": bad camera after '@' (want 10 integers: fx,fy,cx,cy Q16, k1,k2,p1,p2,k3 Q28, "
                      "radius_mm Q16)");
            emit(&l);
            return 1;
        }
    }
    n = plat_read_file(arg, buf, cap);
    if (n < 0) {
        put_s(&l, "error ");
        put_s(&l, arg);
        put_s(&l, n == -2 ? ": larger than the frame buffer" : ": cannot open");
        emit(&l);
        return 1;
    }
    if (parse_pgm(buf, (size_t)n, &f, &why)) {
        put_s(&l, "error ");
        put_s(&l, arg);
        put_s(&l, ": ");
        put_s(&l, why);
        emit(&l);
        return 1;
    }
    /* the blob pass alone first (threshold, components): its share of the frame's instructions */
    plat_count_start();
    err = bc_find_blobs(&f, &p, &g_ws);
    blobs_insns = plat_count_stop();
    if (err == BC_OK) {
        plat_stack_paint();
        plat_count_start();
        err = bc_detect_spheres(&f, &p, &g_ws, &g_res);
    }
    insns = plat_count_stop();
    stack = plat_stack_used();
    if (err) {
        put_s(&l, "error ");
        put_s(&l, arg);
        put_s(&l, ": bc_detect_spheres: ");
        put_s(&l, bc_strerror(err));
        emit(&l);
        return 1;
    }
    put_s(&l, "frame ");
    put_s(&l, arg);
    put_kv(&l, "w", f.width);
    put_kv(&l, "h", f.height);
    put_kv(&l, "bits", f.bits);
    put_kv(&l, "count", g_res.count);
    put_kv(&l, "blobs", g_res.blobs);
    put_kv(&l, "dropped", g_res.dropped);
    put_kv(&l, "small", g_res.too_small);
    put_kv(&l, "large", g_res.too_large);
    put_kv(&l, "flat", g_res.flat);
    put_kv(&l, "thr", g_res.threshold);
    put_kv(&l, "local", g_res.local_threshold);
    put_kv(&l, "pol", g_res.polarity);
    put_kv(&l, "other", g_res.other_polarity);
    put_kv(&l, "overflow", g_res.label_overflow);
    put_kv(&l, "noise", g_res.noise);
    emit(&l);
    for (i = 0; i < g_res.count; i++) {
        const bc_sphere *s = &g_res.s[i];
        put_s(&l, "sphere");
        put_i(&l, i);
        put_kv(&l, "uv", s->u);
        put_i(&l, s->v);
        put_kv(&l, "und", s->u_und);
        put_i(&l, s->v_und);
        put_kv(&l, "ell", s->ellipse.cx);
        put_i(&l, s->ellipse.cy);
        put_i(&l, s->ellipse.a);
        put_i(&l, s->ellipse.b);
        put_i(&l, s->ellipse.angle_deg);
        put_kv(&l, "rms", s->fit_rms_px);
        put_kv(&l, "mm", s->center_mm[0]);
        put_i(&l, s->center_mm[1]);
        put_i(&l, s->center_mm[2]);
        put_kv(&l, "pts", s->edge_points);
        put_i(&l, s->rays);
        put_kv(&l, "arc", s->arc_deg);
        put_kv(&l, "contrast", s->contrast);
        put_kv(&l, "area", s->area_px);
        put_kv(&l, "shade", s->shade[0]);
        put_i(&l, s->shade[1]);
        put_i(&l, s->shade_noise);
        put_i(&l, s->shade_mean);
        put_kv(&l, "level", s->level_shift[0]);
        put_i(&l, s->level_shift[1]);
        put_i(&l, s->level_noise);
        put_kv(&l, "pred", s->fit_pred_px);
        put_kv(&l, "sigma", s->center_sigma[0]);
        put_i(&l, s->center_sigma[1]);
        put_i(&l, s->center_rho);
        put_kv(&l, "has3d", s->has_3d);
        put_kv(&l, "corr", s->correction);
        put_kv(&l, "pol", s->polarity);
        put_kv(&l, "flags", (int64_t)s->flags);
        emit(&l);
    }
    put_s(&l, "measure ");
    put_s(&l, arg);
    put_kv(&l, "instructions", (int64_t)insns);
    put_kv(&l, "blob_pass", (int64_t)blobs_insns);
    put_kv(&l, "stack", stack);
    put_kv(&l, "workspace", (int64_t)(sizeof g_ws + sizeof g_res));
    emit(&l);
    return 0;
}

int core_run_main(void)
{
    static char cmd[4096];
    char *s = cmd;
    int rc = 0;
    if (plat_cmdline(cmd, sizeof cmd)) {
        plat_write("error: command line longer than 4096 bytes\n");
        plat_exit(2);
    }
    while (*s && !rc) {
        char *e;
        while (*s == ' ') s++;
        if (!*s) break;
        e = s;
        while (*e && *e != ' ') e++;
        if (*e) *e++ = 0;
        if (!strcmp(s, "--count-check")) {
            /* the instruction count against a loop of known length */
            line l = {{0}, 0};
            put_s(&l, "count-check loop");
            put_kv(&l, "iterations", 1000000);
            put_kv(&l, "expected", 2000000);
            put_kv(&l, "counted", (int64_t)plat_count_loop(1000000u));
            emit(&l);
        } else {
            rc = run_frame(s);
        }
        s = e;
    }
    plat_exit(rc);
    return rc;
}
