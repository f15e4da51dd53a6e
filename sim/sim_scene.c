#include "sim_scene.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct pctx {
    char *err;
    size_t cap;
    int failed;
} pctx;

static void fail(pctx *c, const char *fmt, ...)
{
    va_list ap;
    if (c->failed) return; /* the first error is the one reported */
    c->failed = 1;
    va_start(ap, fmt);
    vsnprintf(c->err, c->cap, fmt, ap);
    va_end(ap);
}

/* A finite number in [lo, hi], or the default when absent. */
static double num(pctx *c, const cJSON *o, const char *key, double def, double lo, double hi)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    if (!v) return def;
    if (!cJSON_IsNumber(v) || !isfinite(v->valuedouble)) {
        fail(c, "%s must be a number", key);
        return def;
    }
    if (v->valuedouble < lo || v->valuedouble > hi) {
        fail(c, "%s = %g is outside %g..%g", key, v->valuedouble, lo, hi);
        return def;
    }
    return v->valuedouble;
}
static int inum(pctx *c, const cJSON *o, const char *key, int def, int lo, int hi)
{
    double d = num(c, o, key, def, lo, hi);
    if (d != floor(d)) fail(c, "%s must be a whole number", key);
    return (int)d;
}
/* An array of exactly n (or, with upto, at most n) finite numbers. */
static int vec(pctx *c, const cJSON *v, double *out, int n, int upto, const char *what)
{
    int k = 0, size;
    const cJSON *e;
    if (!cJSON_IsArray(v)) {
        fail(c, "%s must be an array of %s%d numbers", what, upto ? "up to " : "", n);
        return -1;
    }
    size = cJSON_GetArraySize(v);
    if (size > n || (!upto && size != n)) {
        fail(c, "%s must be an array of %s%d numbers (has %d)", what, upto ? "up to " : "", n, size);
        return -1;
    }
    cJSON_ArrayForEach(e, v)
    {
        if (!cJSON_IsNumber(e) || !isfinite(e->valuedouble) || fabs(e->valuedouble) > 1e7) {
            fail(c, "%s[%d] must be a finite number within +-1e7", what, k);
            return -1;
        }
        out[k++] = e->valuedouble;
    }
    return 0;
}

void sim_rodrigues(const double r[3], double R[9])
{
    double th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]), k[3], c, s, v;
    int i, j;
    if (th < 1e-15) {
        for (i = 0; i < 9; i++) R[i] = (i % 4 == 0) ? 1.0 : 0.0;
        return;
    }
    for (i = 0; i < 3; i++) k[i] = r[i] / th;
    c = cos(th);
    s = sin(th);
    v = 1 - c;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) R[3 * i + j] = v * k[i] * k[j] + (i == j ? c : 0.0);
    R[1] -= s * k[2];
    R[2] += s * k[1];
    R[3] += s * k[2];
    R[5] -= s * k[0];
    R[6] -= s * k[1];
    R[7] += s * k[0];
}

/* "camera": {width, height, fx, fy, cx, cy, distortion[<= 5]} (docs/formats.md, scene files) */
static void parse_camera(pctx *c, const cJSON *cam, bcr_scene *b)
{
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(cam, "distortion");
    if (!cJSON_IsObject(cam)) fail(c, "camera must be an object");
    b->cam.width = inum(c, cam, "width", b->cam.width, 8, 8192);
    b->cam.height = inum(c, cam, "height", b->cam.height, 8, 8192);
    b->cam.fx = num(c, cam, "fx", b->cam.fx, 1, 1e6);
    b->cam.fy = num(c, cam, "fy", b->cam.fx, 1, 1e6);
    b->cam.cx = num(c, cam, "cx", (b->cam.width - 1) / 2.0, -1e5, 1e5);
    b->cam.cy = num(c, cam, "cy", (b->cam.height - 1) / 2.0, -1e5, 1e5);
    if (d) {
        memset(b->cam.dist, 0, sizeof b->cam.dist);
        (void)vec(c, d, b->cam.dist, 5, 1, "camera.distortion");
    }
}

/* "spheres": [{center_mm [x, y, z], radius_mm}], at most BCR_MAX_SPHERES */
static void parse_spheres(pctx *c, const cJSON *sp, bcr_scene *b)
{
    const cJSON *e;
    if (!cJSON_IsArray(sp)) fail(c, "spheres must be an array");
    b->nspheres = 0;
    cJSON_ArrayForEach(e, sp)
    {
        bcr_sphere *o;
        const cJSON *cc = cJSON_GetObjectItemCaseSensitive(e, "center_mm");
        if (b->nspheres >= BCR_MAX_SPHERES) {
            fail(c, "more than %d spheres", BCR_MAX_SPHERES);
            break;
        }
        o = &b->s[b->nspheres];
        if (!cc) {
            fail(c, "spheres[%d] needs center_mm [x, y, z]", b->nspheres);
            break;
        }
        (void)vec(c, cc, o->c, 3, 0, "spheres[].center_mm");
        o->r = num(c, e, "radius_mm", 10, 1e-3, 1e5);
        b->nspheres++;
    }
}

/* "occluders": [{x0, y0, x1, y1, level}] in pixels, at most BCR_MAX_OCCLUDERS. The shape of parse_spheres (an
 * array with a capacity); the fields, bounds and messages differ. */
static void parse_occluders(pctx *c, const cJSON *e, bcr_scene *b)
{
    const cJSON *oc;
    if (!cJSON_IsArray(e)) fail(c, "occluders must be an array");
    b->nocc = 0;
    cJSON_ArrayForEach(oc, e)
    {
        bcr_rect *r;
        if (b->nocc >= BCR_MAX_OCCLUDERS) {
            fail(c, "more than %d occluders", BCR_MAX_OCCLUDERS);
            break;
        }
        r = &b->occ[b->nocc++];
        r->x0 = num(c, oc, "x0", 0, -1e5, 1e5);
        r->y0 = num(c, oc, "y0", 0, -1e5, 1e5);
        r->x1 = num(c, oc, "x1", 0, -1e5, 1e5);
        r->y1 = num(c, oc, "y1", 0, -1e5, 1e5);
        r->level = num(c, oc, "level", 0, 0, 65535);
    }
}

/* The top level's levels and noise: bg, fg, shade, noise, blur, bits, seed */
static void parse_levels(pctx *c, const cJSON *j, bcr_scene *b)
{
    double sd;
    b->bg = num(c, j, "bg", b->bg, 0, 65535);
    b->fg = num(c, j, "fg", b->fg, 0, 65535);
    b->shade = num(c, j, "shade", b->shade, -65535, 65535);
    b->noise = num(c, j, "noise", b->noise, 0, 65535);
    b->blur = num(c, j, "blur", b->blur, 0, 8);
    b->bits = inum(c, j, "bits", b->bits, 8, 16);
    sd = num(c, j, "seed", (double)b->seed, 0, 9e15);
    if (sd != floor(sd)) fail(c, "seed must be a whole number in 0..9e15");
    b->seed = (uint64_t)sd;
}

/* "pose": {rvec, tvec_mm}, the stage-to-camera pose */
static void parse_pose(pctx *c, const cJSON *e, sim_scene *s)
{
    double r[3] = {0, 0, 0};
    const cJSON *rv = cJSON_GetObjectItemCaseSensitive(e, "rvec"),
                *tv = cJSON_GetObjectItemCaseSensitive(e, "tvec_mm");
    if (!cJSON_IsObject(e)) fail(c, "pose must be an object {rvec, tvec_mm}");
    if (rv) (void)vec(c, rv, r, 3, 0, "pose.rvec");
    if (tv) (void)vec(c, tv, s->T, 3, 0, "pose.tvec_mm");
    sim_rodrigues(r, s->R);
}

/* "stage": {positions_mm [[x, y, z], ...], rate_hz}, at most SIM_MAX_POSITIONS */
static void parse_stage(pctx *c, const cJSON *stage, sim_scene *s)
{
    const cJSON *pl = cJSON_GetObjectItemCaseSensitive(stage, "positions_mm"), *p;
    if (!cJSON_IsObject(stage)) fail(c, "stage must be an object {positions_mm, rate_hz}");
    s->rate_hz = num(c, stage, "rate_hz", 0, 0, 1000);
    if (!cJSON_IsArray(pl) || cJSON_GetArraySize(pl) < 1) {
        fail(c, "stage.positions_mm must be a non-empty array of [x, y, z]");
        return;
    }
    s->npos = 0;
    cJSON_ArrayForEach(p, pl)
    {
        if (s->npos >= SIM_MAX_POSITIONS) {
            fail(c, "stage.positions_mm has more than %d positions", SIM_MAX_POSITIONS);
            break;
        }
        if (vec(c, p, s->pos[s->npos], 3, 0, "stage.positions_mm[]")) break;
        s->npos++;
    }
}

static void parse(pctx *c, const cJSON *j, sim_scene *s)
{
    const cJSON *e, *stage;
    bcr_scene *b = &s->base;
    if (!cJSON_IsObject(j)) {
        fail(c, "scene must be a JSON object");
        return;
    }
    if ((e = cJSON_GetObjectItemCaseSensitive(j, "camera")) != NULL) parse_camera(c, e, b);
    stage = cJSON_GetObjectItemCaseSensitive(j, "stage");
    s->staged = stage != NULL;
    if ((e = cJSON_GetObjectItemCaseSensitive(j, "spheres")) != NULL) parse_spheres(c, e, b);
    if ((e = cJSON_GetObjectItemCaseSensitive(j, "occluders")) != NULL) parse_occluders(c, e, b);
    parse_levels(c, j, b);
    if ((e = cJSON_GetObjectItemCaseSensitive(j, "pose")) != NULL) parse_pose(c, e, s);
    if (stage) parse_stage(c, stage, s);
}

int sim_scene_parse(const char *text, size_t n, sim_scene *out, char *err, size_t errcap)
{
    pctx c;
    cJSON *j;
    const char *end = NULL;
    c.err = err;
    c.cap = errcap;
    c.failed = 0;
    if (errcap) err[0] = 0;
    memset(out, 0, sizeof *out);
    bcr_scene_default(&out->base);
    out->R[0] = out->R[4] = out->R[8] = 1;
    out->npos = 1;
    if (n > SIM_SCENE_MAX_BYTES) {
        fail(&c, "file is %zu bytes; scenes are limited to %u", n, SIM_SCENE_MAX_BYTES);
        return -1;
    }
    j = cJSON_ParseWithLengthOpts(text, n, &end, 0);
    if (!j) {
        fail(&c, "not valid JSON (near byte %ld)", end ? (long)(end - text) : 0L);
        return -1;
    }
    parse(&c, j, out);
    cJSON_Delete(j);
    if (!c.failed && out->staged && out->base.nspheres == 0) fail(&c, "a stage scene needs spheres");
    return c.failed ? -1 : 0;
}

int sim_scene_load(const char *path, sim_scene *out, char *err, size_t errcap)
{
    FILE *f = fopen(path, "rb");
    char *buf;
    size_t n;
    int r;
    if (!f) {
        snprintf(err, errcap, "%s: cannot open", path);
        return -1;
    }
    buf = malloc(SIM_SCENE_MAX_BYTES + 1u);
    if (!buf) {
        fclose(f);
        snprintf(err, errcap, "%s: out of memory", path);
        return -1;
    }
    n = fread(buf, 1, SIM_SCENE_MAX_BYTES + 1u, f);
    fclose(f);
    {
        char msg[256];
        r = sim_scene_parse(buf, n, out, msg, sizeof msg);
        if (r) snprintf(err, errcap, "%s: %s", path, msg);
    }
    free(buf);
    return r;
}

void sim_scene_default(sim_scene *s)
{
    static const double rv[3] = {0.02, -0.03, 0.01};
    int gx, gy, n = 0, k;
    memset(s, 0, sizeof *s);
    bcr_scene_default(&s->base);
    s->base.cam.fx = s->base.cam.fy = 2000;
    s->base.noise = 2;
    s->staged = 1;
    sim_rodrigues(rv, s->R);
    s->T[0] = -5;
    s->T[1] = -3;
    s->T[2] = 900;
    /* 12 spheres of 15 mm on a 4 x 3 plate with 30 mm height steps */
    for (gy = 0; gy < 3; gy++)
        for (gx = 0; gx < 4; gx++) {
            bcr_sphere *b = &s->base.s[n++];
            b->c[0] = -210.0 + 140.0 * gx;
            b->c[1] = -150.0 + 150.0 * gy;
            b->c[2] = 30.0 * ((gx + gy) % 3);
            b->r = 15.0;
        }
    s->base.nspheres = n;
    /* 32 carriage positions: an 8 x 4 raster, 14 mm by 20 mm steps */
    s->npos = 32;
    for (k = 0; k < 32; k++) {
        s->pos[k][0] = -49.0 + 14.0 * (k % 8);
        s->pos[k][1] = -30.0 + 20.0 * (k / 8);
        s->pos[k][2] = 0;
    }
}

void sim_scene_at(const sim_scene *s, int k, bcr_scene *out)
{
    int i, a;
    *out = s->base;
    if (!s->staged) return;
    k = s->npos > 0 ? k % s->npos : 0;
    for (i = 0; i < s->base.nspheres; i++) {
        double p[3];
        for (a = 0; a < 3; a++) p[a] = s->base.s[i].c[a] + s->pos[k][a];
        for (a = 0; a < 3; a++)
            out->s[i].c[a] = s->R[3 * a] * p[0] + s->R[3 * a + 1] * p[1] + s->R[3 * a + 2] * p[2] + s->T[a];
    }
}
