#include "bc_render.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void bcr_scene_default(bcr_scene *s)
{
    memset(s, 0, sizeof *s);
    s->cam.width = 1392;
    s->cam.height = 1040;
    s->cam.fx = s->cam.fy = 3600;
    s->cam.cx = 695.5;
    s->cam.cy = 519.5;
    s->bg = 30;
    s->fg = 200;
    s->noise = 2;
    s->blur = 0.7;
    s->bits = 8;
    s->ss = 16;
    s->seed = 1;
}

void bcr_distort(const bcr_camera *c, double x, double y, double *xd, double *yd)
{
    double r2 = x * x + y * y;
    double rad = 1 + c->dist[0] * r2 + c->dist[1] * r2 * r2 + c->dist[4] * r2 * r2 * r2;
    *xd = x * rad + 2 * c->dist[2] * x * y + c->dist[3] * (r2 + 2 * x * x);
    *yd = y * rad + c->dist[2] * (r2 + 2 * y * y) + 2 * c->dist[3] * x * y;
}

void bcr_undistort(const bcr_camera *c, double xd, double yd, double *x, double *y)
{
    double u = xd, v = yd;
    int i;
    if (!(c->dist[0] || c->dist[1] || c->dist[2] || c->dist[3] || c->dist[4])) {
        *x = xd;
        *y = yd;
        return;
    }
    for (i = 0; i < 50; i++) {
        double fx, fy;
        bcr_distort(c, u, v, &fx, &fy);
        u -= fx - xd;
        v -= fy - yd;
        if (fabs(fx - xd) < 1e-15 && fabs(fy - yd) < 1e-15) break;
    }
    *x = u;
    *y = v;
}

void bcr_truth(const bcr_scene *s, int i, double *u, double *v, double *uu, double *vu)
{
    const bcr_sphere *sp = &s->s[i];
    double x = sp->c[0] / sp->c[2], y = sp->c[1] / sp->c[2], xd, yd;
    bcr_distort(&s->cam, x, y, &xd, &yd);
    *u = s->cam.fx * xd + s->cam.cx;
    *v = s->cam.fy * yd + s->cam.cy;
    *uu = s->cam.fx * x + s->cam.cx;
    *vu = s->cam.fy * y + s->cam.cy;
}

typedef struct {
    double d[3];
    double cosa;
    double rimg;
    double cu, cv;
} cone_t;

static int inside(const bcr_camera *c, const cone_t *k, double u, double v)
{
    double x, y, n;
    bcr_undistort(c, (u - c->cx) / c->fx, (v - c->cy) / c->fy, &x, &y);
    n = sqrt(x * x + y * y + 1);
    return (x * k->d[0] + y * k->d[1] + k->d[2]) / n >= k->cosa;
}

/* The samples inside the outline among the n x n supersamples (a0 .. a0+n-1, b0 .. b0+n-1) of pixel
 * (px, py), ss per side (a power of two), given inside() at the cell's corners c00 (top left), c10,
 * c01, c11. When the four corners agree, every sample in the cell agrees: the caller uses this only
 * for outlines over 8 px in radius, which are convex with a curvature radius of several pixels, so an
 * outline passing between two corners reaches into a cell of at most half a pixel by less than
 * 0.5^2 / (8 * 5) = 0.006 px, and the nearest sample is 0.5 / ss (1/32 px) inside the cell's edge.
 * Gives the count of testing every sample (the same inside() at the same coordinates, so the same
 * image bits) in about a third of the calls at ss = 16. */
static int cover_count(const bcr_camera *c, const cone_t *k, double px, double py, int ss, int a0, int b0,
                       int n, int c00, int c10, int c01, int c11)
{
    int h, ct, cl, cm, cr, cb;
    double x0, xm, x1, y0, ym, y1;
    if (c00 == c10 && c00 == c01 && c00 == c11) return c00 * n * n;
    if (n == 2) {
        int a, b, cnt = 0;
        for (b = b0; b < b0 + 2; b++)
            for (a = a0; a < a0 + 2; a++)
                cnt += inside(c, k, px - 0.5 + (a + 0.5) / ss, py - 0.5 + (b + 0.5) / ss);
        return cnt;
    }
    h = n / 2;
    x0 = px - 0.5 + (double)a0 / ss;
    xm = px - 0.5 + (double)(a0 + h) / ss;
    x1 = px - 0.5 + (double)(a0 + n) / ss;
    y0 = py - 0.5 + (double)b0 / ss;
    ym = py - 0.5 + (double)(b0 + h) / ss;
    y1 = py - 0.5 + (double)(b0 + n) / ss;
    ct = inside(c, k, xm, y0);
    cl = inside(c, k, x0, ym);
    cm = inside(c, k, xm, ym);
    cr = inside(c, k, x1, ym);
    cb = inside(c, k, xm, y1);
    return cover_count(c, k, px, py, ss, a0, b0, h, c00, ct, cl, cm) +
           cover_count(c, k, px, py, ss, a0 + h, b0, h, ct, c10, cm, cr) +
           cover_count(c, k, px, py, ss, a0, b0 + h, h, cl, cm, c01, cb) +
           cover_count(c, k, px, py, ss, a0 + h, b0 + h, h, cm, cr, cb, c11);
}

static uint64_t rng_next(uint64_t *st)
{
    uint64_t x = *st;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *st = x;
    return x * 0x2545F4914F6CDD1Dull;
}

static double rng_gauss(uint64_t *st)
{
    double u1 = ((double)(rng_next(st) >> 11) + 0.5) / 9007199254740992.0;
    double u2 = ((double)(rng_next(st) >> 11) + 0.5) / 9007199254740992.0;
    return sqrt(-2 * log(u1)) * cos(6.283185307179586 * u2);
}

/* Outputs i0 .. i1 of the Gaussian blur (taps k[0 .. 2 kr]) of in[0 .. n-1], mirrored at the ends. */
static void blur_1d(const double *in, double *out, int n, int step, const double *k, int kr, int i0, int i1)
{
    int i, j;
    for (i = i0; i <= i1; i++) {
        double acc = 0;
        if (i >= kr && i + kr < n) { /* no reflection: the same taps in the same order */
            const double *p = in + (long)(i - kr) * step;
            for (j = 0; j <= 2 * kr; j++) acc += k[j] * p[(long)j * step];
        } else
            for (j = -kr; j <= kr; j++) {
                int t = i + j;
                if (t < 0) t = -t;
                if (t >= n) t = 2 * n - 2 - t;
                if (t < 0) t = 0;
                acc += k[j + kr] * in[(long)t * step];
            }
        out[(long)i * step] = acc;
    }
}

/* blur_1d down every column of a W x H image at once, row by row: the same
 * sums in the same order per pixel (so the same bits), with the image read
 * along its rows instead of with a stride of W. */
/* Columns x0 .. x1 are blurred in the rows whose window meets rows y0 .. y1; every other output is cbb. */
static void blur_cols(const double *in, double *out, int W, int H, const double *k, int kr, int x0, int x1,
                      int y0, int y1, double cbb)
{
    int i, j, x;
    const double *rows[64];
    for (i = 0; i < H; i++) {
        double *o = out + (long)i * W;
        if (x0 > x1 || i + kr < y0 || i - kr > y1) { /* every tap is cb */
            for (x = 0; x < W; x++) o[x] = cbb;
            continue;
        }
        for (j = -kr; j <= kr; j++) {
            int t = i + j;
            if (t < 0) t = -t;
            if (t >= H) t = 2 * H - 2 - t;
            if (t < 0) t = 0;
            rows[j + kr] = in + (long)t * W;
        }
        /* each output pixel's sum kept in a register, the taps added in blur_1d's order */
        for (x = 0; x < x0; x++) o[x] = cbb;
        for (x = x0; x <= x1; x++) {
            double acc = 0;
            for (j = 0; j <= 2 * kr; j++) acc += k[j] * rows[j][x];
            o[x] = acc;
        }
        for (x = x1 + 1; x < W; x++) o[x] = cbb;
    }
}

/* The bounding box {x0, x1, y0, y1} of the pixels that are not exactly bg (x0 > x1 when none). */
static void drawn_box(const double *img, int W, int H, double bg, int box[4])
{
    int x, y;
    box[0] = W;
    box[1] = -1;
    box[2] = H;
    box[3] = -1;
    for (y = 0; y < H; y++)
        for (x = 0; x < W; x++)
            if (img[(long)y * W + x] != bg) {
                if (x < box[0]) box[0] = x;
                if (x > box[1]) box[1] = x;
                if (y < box[2]) box[2] = y;
                if (y > box[3]) box[3] = y;
            }
}

/* One sphere drawn into img (W x H) over what is there: the exact tangent-cone coverage of each pixel of its
 * bounding box, at the level fg (+ the scene's shade across it, + its lamp's Lambert term); tmp is scratch for two rows of pixel-corner
 * tests. */
/* Over 80 lines: the coverage of each pixel and the shading of its level in one pass over the box. */
static void draw_sphere(const bcr_scene *s, const bcr_sphere *sp, double *img, double *tmp)
{
    const bcr_camera *c = &s->cam;
    int W = c->width, H = c->height, x, y, ss = s->ss > 0 ? s->ss : 16;
    double L = sqrt(sp->c[0] * sp->c[0] + sp->c[1] * sp->c[1] + sp->c[2] * sp->c[2]);
    double sina, umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30, e1[3], e2[3], nrm, *top, *bot;
    cone_t k;
    int j, x0, x1, y0, y1;
    double cv;
    if (sp->c[2] <= sp->r || L <= sp->r) return; /* behind the camera or around it */
    k.d[0] = sp->c[0] / L;
    k.d[1] = sp->c[1] / L;
    k.d[2] = sp->c[2] / L;
    sina = sp->r / L;
    k.cosa = sqrt(1 - sina * sina);
    /* outline rays: d cos a + (cos t e1 + sin t e2) sin a */
    e1[0] = -k.d[1];
    e1[1] = k.d[0];
    e1[2] = 0;
    nrm = sqrt(e1[0] * e1[0] + e1[1] * e1[1]);
    if (nrm < 1e-12) {
        e1[0] = 1;
        e1[1] = 0;
        nrm = 1;
    }
    e1[0] /= nrm;
    e1[1] /= nrm;
    e2[0] = k.d[1] * e1[2] - k.d[2] * e1[1];
    e2[1] = k.d[2] * e1[0] - k.d[0] * e1[2];
    e2[2] = k.d[0] * e1[1] - k.d[1] * e1[0];
    for (j = 0; j < 256; j++) {
        double t = 6.283185307179586 * j / 256, r[3], xd, yd, u, v;
        int a;
        for (a = 0; a < 3; a++) r[a] = k.d[a] * k.cosa + (cos(t) * e1[a] + sin(t) * e2[a]) * sina;
        if (r[2] <= 0) continue;
        bcr_distort(c, r[0] / r[2], r[1] / r[2], &xd, &yd);
        u = c->fx * xd + c->cx;
        v = c->fy * yd + c->cy;
        if (u < umin) umin = u;
        if (u > umax) umax = u;
        if (v < vmin) vmin = v;
        if (v > vmax) vmax = v;
    }
    k.rimg = 0.5 * (umax - umin);
    k.cu = 0.5 * (umax + umin);
    cv = 0.5 * (vmax + vmin);
    x0 = (int)floor(umin) - 2;
    x1 = (int)ceil(umax) + 2;
    y0 = (int)floor(vmin) - 2;
    y1 = (int)ceil(vmax) + 2;
    if (x0 < 0) x0 = 0;
    if (y0 < 0) y0 = 0;
    if (x1 > W - 1) x1 = W - 1;
    if (y1 > H - 1) y1 = H - 1;
    /* inside() at the pixel corners, two rows at a time in the scratch half of work (each corner
     * is shared by four pixels; x + 0.5 is (x + 1) - 0.5 exactly, so the bits are the same) */
    top = tmp;
    bot = tmp + (x1 - x0 + 2);
    for (x = x0; x <= x1 + 1; x++) top[x - x0] = inside(c, &k, x - 0.5, y0 - 0.5);
    for (y = y0; y <= y1; y++) {
        double *t;
        for (x = x0; x <= x1 + 1; x++) bot[x - x0] = inside(c, &k, x - 0.5, y + 0.5);
        for (x = x0; x <= x1; x++) {
            int c00 = (int)top[x - x0], c10 = (int)top[x - x0 + 1];
            int c01 = (int)bot[x - x0], c11 = (int)bot[x - x0 + 1];
            double cov, level = s->fg + (k.rimg > 0 ? s->shade * (x - k.cu) / k.rimg : 0);
            if (s->lamp != 0 && k.rimg > 0) {
                const double nx = (x - k.cu) / k.rimg, ny = (y - cv) / k.rimg, q = 1 - nx * nx - ny * ny;
                const double ln = s->lamp_dir[0] * nx + s->lamp_dir[1] * ny + s->lamp_dir[2] * sqrt(q > 0 ? q : 0);
                level += s->lamp * (ln > 0 ? ln : 0);
            }
            if (c00 == c10 && c00 == c01 && c00 == c11 && k.rimg > 2) {
                cov = c00;
            } else if (k.rimg > 8 && ss >= 2 && (ss & (ss - 1)) == 0) {
                cov = (double)cover_count(c, &k, x, y, ss, 0, 0, ss, c00, c10, c01, c11) / (ss * ss);
            } else {
                int a, b, n = 0;
                for (b = 0; b < ss; b++)
                    for (a = 0; a < ss; a++)
                        n += inside(c, &k, x - 0.5 + (a + 0.5) / ss, y - 0.5 + (b + 0.5) / ss);
                cov = (double)n / (ss * ss);
            }
            if (cov > 0) img[(long)y * W + x] = img[(long)y * W + x] * (1 - cov) + level * cov;
        }
        t = top;
        top = bot;
        bot = t;
    }
}

/* The scene's rectangular occluders, each at its level, with exact area coverage at their edges. */
static void draw_occluders(const bcr_scene *s, double *img)
{
    int W = s->cam.width, H = s->cam.height, i, x, y;
    for (i = 0; i < s->nocc; i++) {
        const bcr_rect *r = &s->occ[i];
        for (y = 0; y < H; y++) {
            double oy = fmin(y + 0.5, r->y1) - fmax(y - 0.5, r->y0);
            if (oy <= 0) continue;
            if (oy > 1) oy = 1;
            for (x = 0; x < W; x++) {
                double ox = fmin(x + 0.5, r->x1) - fmax(x - 0.5, r->x0), cov;
                if (ox <= 0) continue;
                if (ox > 1) ox = 1;
                cov = ox * oy;
                img[(long)y * W + x] = img[(long)y * W + x] * (1 - cov) + r->level * cov;
            }
        }
    }
}

/* The scene's Gaussian blur (sigma s->blur px), separable, with tmp (W x H) as scratch. */
static void blur_image(const bcr_scene *s, double *img, double *tmp)
{
    int W = s->cam.width, H = s->cam.height, x, y;
    double k[64], sum = 0;
    int kr = (int)ceil(3.5 * s->blur), j;
    if (kr > 31) kr = 31;
    for (j = -kr; j <= kr; j++) {
        k[j + kr] = exp(-0.5 * j * j / (s->blur * s->blur));
        sum += k[j + kr];
    }
    int box[4], x0, x1;
    double cb = 0, cbb = 0;
    for (j = 0; j <= 2 * kr; j++) k[j] /= sum;
    /* Away from what was drawn every tap reads bg: such a pixel's sum is cb (the row pass) and
     * cbb (the column pass), added in the same order, so only the box around the drawing is
     * blurred, with the bits of blurring everything. */
    drawn_box(img, W, H, s->bg, box);
    for (j = 0; j <= 2 * kr; j++) cb += k[j] * s->bg;
    for (j = 0; j <= 2 * kr; j++) cbb += k[j] * cb;
    x0 = box[0] - kr < 0 ? 0 : box[0] - kr;
    x1 = box[1] + kr > W - 1 ? W - 1 : box[1] + kr;
    if (box[0] > box[1]) x0 = 0, x1 = -1; /* nothing drawn */
    for (y = 0; y < H; y++) {
        double *o = tmp + (long)y * W;
        if (box[0] > box[1] || y < box[2] || y > box[3]) {
            for (x = 0; x < W; x++) o[x] = cb;
            continue;
        }
        for (x = 0; x < x0; x++) o[x] = cb;
        blur_1d(img + (long)y * W, o, W, 1, k, kr, x0, x1);
        for (x = x1 + 1; x < W; x++) o[x] = cb;
    }
    blur_cols(tmp, img, W, H, k, kr, x0, x1, box[2], box[3], cbb);
}

int bcr_render_clean(const bcr_scene *s, double *work)
{
    const bcr_camera *c = &s->cam;
    int W = c->width, H = c->height, i;
    double *img = work, *tmp = work + (long)W * H;
    if (W < 8 || H < 8 || s->bits < 8 || s->bits > 16 || s->nspheres > BCR_MAX_SPHERES ||
        s->nocc > BCR_MAX_OCCLUDERS)
        return -1;
    for (i = 0; i < W * H; i++) img[i] = s->bg;
    for (i = 0; i < s->nspheres; i++) draw_sphere(s, &s->s[i], img, tmp);
    draw_occluders(s, img);
    if (s->blur > 0) blur_image(s, img, tmp);
    return 0;
}

/* One quantiser for both clean-image types (the sim sensor caches floats). */
#define BCR_QUANTISE(IMG)                                                                                    \
    do {                                                                                                     \
        double full = (double)((1 << s->bits) - 1);                                                          \
        uint64_t st = seed ? seed * 0x9E3779B97F4A7C15ull : 0x1234567ull;                                    \
        long i, n = (long)s->cam.width * s->cam.height;                                                      \
        for (i = 0; i < n; i++) {                                                                            \
            double v = (IMG)[i] + (s->noise > 0 ? s->noise * rng_gauss(&st) : 0);                            \
            v = floor(v + 0.5);                                                                              \
            if (v < 0) v = 0;                                                                                \
            if (v > full) v = full;                                                                          \
            out[i] = (uint16_t)v;                                                                            \
        }                                                                                                    \
    } while (0)

void bcr_quantise(const bcr_scene *s, const double *img, uint16_t *out, uint64_t seed)
{
    BCR_QUANTISE(img);
}

void bcr_quantise_f(const bcr_scene *s, const float *img, uint16_t *out, uint64_t seed)
{
    BCR_QUANTISE(img);
}

void bcr_gauss_table(float *t, uint32_t n, uint64_t seed)
{
    uint64_t st = seed ? seed * 0x9E3779B97F4A7C15ull : 0x1234567ull;
    uint32_t i;
    for (i = 0; i < n; i++) t[i] = (float)rng_gauss(&st);
}

void bcr_quantise_table(const bcr_scene *s, const float *img, uint16_t *out, uint64_t seed, const float *tab,
                        uint32_t tab_bits)
{
    double full = (double)((1 << s->bits) - 1);
    uint64_t st = seed ? seed * 0x9E3779B97F4A7C15ull : 0x1234567ull;
    uint32_t mask = (1u << tab_bits) - 1u;
    long i, n = (long)s->cam.width * s->cam.height;
    for (i = 0; i < n; i += 4) {
        uint64_t r = rng_next(&st); /* 4 table indices per draw */
        int k;
        for (k = 0; k < 4 && i + k < n; k++) {
            double v = img[i + k] + s->noise * tab[(uint32_t)(r >> (16 * k)) & mask];
            v = floor(v + 0.5);
            if (v < 0) v = 0;
            if (v > full) v = full;
            out[i + k] = (uint16_t)v;
        }
    }
}

int bcr_render(const bcr_scene *s, uint16_t *out, double *work)
{
    if (bcr_render_clean(s, work)) return -1;
    bcr_quantise(s, work, out, s->seed);
    return 0;
}
