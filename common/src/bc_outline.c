/*
 * Stage 2: subpixel outline by 1D gradient fits along rays from the blob
 * centroid.
 *
 * Each ray first finds the outline coarsely: it walks inwards in 1 px steps
 * from the blob's bounding box (grown by 2 px) to the first foreground pixel,
 * which makes it immune to glints and holes inside the sphere. It then
 * samples a 7 px window around that crossing every 0.5 px with bilinear
 * interpolation and takes the peak of the central-difference gradient,
 * refined by a parabola through the three samples around it.
 *
 * Scaling and overflow:
 *  - positions are Q16 px (|x| < 2^29 for frames <= 8192 px); directions
 *    are Q30 unit vectors; t * d products are < 2^14 * 2^16 * 2^30 = 2^60.
 *  - bilinear weights are Q10; a 16-bit pixel times two weights is
 *    < 2^16 * 2^20 = 2^36 (int64); samples are stored as DN in Q8 (< 2^24).
 *  - gradients are differences of two samples (< 2^25); the parabola offset
 *    is a ratio computed by bc_div_shift, |offset| <= 0.5 sample.
 */
#include <string.h>

#include "ballcal/bc_core.h"

#define RAY_HALF_Q16 (3 * BC_Q16_ONE) /* fine window half width: 3 px */
#define RAY_SAMPLES 13u               /* 6 px at 0.5 px              */

static inline uint32_t pix(const bc_frame *f, int32_t x, int32_t y)
{
    const uint8_t *row = (const uint8_t *)f->data + (size_t)y * f->stride;
    if (f->bits == 8) return row[x];
    {
        uint16_t v;
        bc_memcpy(&v, row + 2 * (size_t)x, 2);
        return v;
    }
}

static inline int is_fg(uint32_t v, const bc_workspace *ws)
{
    return ws->polarity == BC_POL_DARK ? v <= ws->threshold : v > ws->threshold;
}

/* Distance (Q16) along unit direction d (Q30) from c to the line x = bound.
 * |bound - c| < 2^30 (Q16 of < 16384 px), so the shifted numerator is < 2^60. */
static int64_t t_to(int64_t bound_q16, int64_t c_q16, int64_t d_q30)
{
    int64_t num = bound_q16 - c_q16, t;
    if (d_q30 == 0 || (num < 0) != (d_q30 < 0)) return INT64_MAX;
    t = (num * BC_Q30_ONE) / d_q30;
    return t < 0 ? INT64_MAX : t;
}

void bc_ray_dirs(bc_workspace *ws, uint32_t n)
{
    int64_t cd, sd, c = BC_Q30_ONE, s = 0;
    uint32_t k;
    if (n == 0 || n > BC_MAX_EDGE_POINTS) return;
    bc_sincos_q30((uint32_t)(((uint64_t)1 << 32) / n), &cd, &sd);
    for (k = 0; k < n; k++) {
        int64_t nc, ns;
        ws->dir_c[k] = (int32_t)c;
        ws->dir_s[k] = (int32_t)s;
        /* |c|, |s|, |cd|, |sd| <= 2^30: products < 2^60 */
        nc = bc_rshr(c * cd - s * sd, 30);
        ns = bc_rshr(s * cd + c * sd, 30);
        c = nc;
        s = ns;
    }
}

int bc_ray_setup(const bc_frame *f, const bc_workspace *ws, const bc_blob_info *b, uint32_t k, bc_ray *r)
{
    int64_t c, s, tmax, tx, ty, t, tc = -1;
    int64_t ex0 = ((int64_t)b->x0 - 2) * BC_Q16_ONE, ex1 = ((int64_t)b->x1 + 2) * BC_Q16_ONE;
    int64_t ey0 = ((int64_t)b->y0 - 2) * BC_Q16_ONE, ey1 = ((int64_t)b->y1 + 2) * BC_Q16_ONE;
    int64_t x_s, y_s, x_e, y_e;
    if (b->nrays == 0 || k >= b->nrays || b->nrays > BC_MAX_EDGE_POINTS) return BC_ERR_ARG;
    c = ws->dir_c[k];
    s = ws->dir_s[k];
    tx = t_to(c > 0 ? ex1 : ex0, b->cx, c);
    ty = t_to(s > 0 ? ey1 : ey0, b->cy, s);
    tmax = tx < ty ? tx : ty;
    if (tmax == INT64_MAX || tmax > (int64_t)(2 * BC_MAX_RADIUS_PX + 8) * BC_Q16_ONE) return BC_ERR_NOT_FOUND;
    /* Coarse: inwards from the grown box to the first foreground pixel,
     * 1 px per step (the step vector is the Q30 direction in Q16). */
    {
        int64_t x = b->cx + bc_rshr(tmax * c, 30) + BC_Q16_ONE / 2,
                y = b->cy + bc_rshr(tmax * s, 30) + BC_Q16_ONE / 2;
        int64_t sx = bc_rshr(c, 14), sy = bc_rshr(s, 14);
        for (t = tmax; t >= 0; t -= BC_Q16_ONE, x -= sx, y -= sy) {
            int32_t ix = (int32_t)(x >> 16), iy = (int32_t)(y >> 16);
            if (x < 0 || y < 0 || ix >= (int32_t)f->width || iy >= (int32_t)f->height) continue;
            if (is_fg(pix(f, ix, iy), ws)) {
                if (t == tmax) return BC_ERR_NOT_FOUND; /* starts inside another blob */
                tc = t + BC_Q16_ONE / 2;
                break;
            }
        }
    }
    if (tc < 0) return BC_ERR_NOT_FOUND;
    t = tc - RAY_HALF_Q16;
    if (t < 0) return BC_ERR_NOT_FOUND;
    x_s = b->cx + bc_rshr(t * c, 30);
    y_s = b->cy + bc_rshr(t * s, 30);
    x_e = b->cx + bc_rshr((tc + RAY_HALF_Q16) * c, 30);
    y_e = b->cy + bc_rshr((tc + RAY_HALF_Q16) * s, 30);
    /* Bilinear needs x in [0, width - 1), y in [0, height - 1). */
    {
        int64_t wmax = ((int64_t)f->width - 1) * BC_Q16_ONE, hmax = ((int64_t)f->height - 1) * BC_Q16_ONE;
        if (x_s < 0 || x_e < 0 || y_s < 0 || y_e < 0 || x_s >= wmax || x_e >= wmax || y_s >= hmax ||
            y_e >= hmax)
            return BC_ERR_BOUNDS;
    }
    r->ox = (bc_q16_t)x_s;
    r->oy = (bc_q16_t)y_s;
    r->dx = (bc_q16_t)bc_rshr(c, 15); /* 0.5 px * c: Q30 -> Q16 is >> 14, half is >> 15 */
    r->dy = (bc_q16_t)bc_rshr(s, 15);
    r->n = RAY_SAMPLES;
    r->index = (uint16_t)k;
    return BC_OK;
}

int bc_ray_edge(const bc_frame *f, const bc_ray *r, int polarity, int32_t *prof, bc_edge_pt *e)
{
    uint32_t j, jb = 0, n = r->n;
    int32_t gb = 0, gm, gp, g0;
    int64_t den, delta, pos;
    int sign = polarity == BC_POL_DARK ? -1 : 1;
    uint32_t full = f->bits == 8 ? 255u : 65535u;
    if (n < 7 || n > BC_MAX_PROFILE) return BC_ERR_ARG;
    if (f->bits == 8) {
        /* 8-bit: weights Q10, 255 * 2^20 < 2^28 fits int32 arithmetic. */
        const uint8_t *base = (const uint8_t *)f->data;
        int32_t x = r->ox, y = r->oy;
        for (j = 0; j < n; j++, x += r->dx, y += r->dy) {
            const uint8_t *p0 = base + (size_t)(y >> 16) * f->stride + (size_t)(x >> 16);
            const uint8_t *p1 = p0 + f->stride;
            int32_t fx = (x >> 6) & 1023, fy = (y >> 6) & 1023;
            int32_t top = p0[0] * (1024 - fx) + p0[1] * fx, bot = p1[0] * (1024 - fx) + p1[1] * fx;
            /* top, bot < 2^18; the weighted sum < 2^28 */
            prof[j] = (top * (1024 - fy) + bot * fy + 2048) >> 12;
        }
    } else {
        for (j = 0; j < n; j++) {
            int64_t x = (int64_t)r->ox + (int64_t)j * r->dx, y = (int64_t)r->oy + (int64_t)j * r->dy;
            int32_t ix = (int32_t)(x >> 16), iy = (int32_t)(y >> 16);
            int64_t fx = (x >> 6) & 1023, fy = (y >> 6) & 1023;
            int64_t v00 = pix(f, ix, iy), v10 = pix(f, ix + 1, iy);
            int64_t v01 = pix(f, ix, iy + 1), v11 = pix(f, ix + 1, iy + 1);
            int64_t top = v00 * (1024 - fx) + v10 * fx, bot = v01 * (1024 - fx) + v11 * fx;
            prof[j] = (int32_t)((top * (1024 - fy) + bot * fy + 2048) >> 12); /* Q20 -> DN Q8 */
        }
    }
    for (j = 1; j + 1 < n; j++) {
        int32_t g = sign * (prof[j - 1] - prof[j + 1]);
        if (g > gb) {
            gb = g;
            jb = j;
        }
    }
    if (jb < 2 || jb + 2 >= n || gb <= 0) return BC_ERR_NOT_FOUND;
#if BC_EDGE_PARABOLA
    gm = sign * (prof[jb - 2] - prof[jb]);
    g0 = gb;
    gp = sign * (prof[jb] - prof[jb + 2]);
    den = (int64_t)gm - 2 * (int64_t)g0 + gp;
    if (den >= 0) return BC_ERR_NOT_FOUND;
    BC_TRY(bc_div_shift((int64_t)gm - gp, 2 * den, 16, &delta)); /* Q16 samples */
    if (delta > BC_Q16_ONE / 2 || delta < -BC_Q16_ONE / 2) return BC_ERR_NOT_FOUND;
    pos = ((int64_t)jb << 16) + delta; /* parabola vertex, Q16 samples */
#else
    /* Subpixel: the crossing of the mid level between the local plateaus
     * (a 1D fit of a symmetric blurred step), searched next to the
     * gradient peak. At the inflection point the profile is locally linear,
     * so linear interpolation between samples is unbiased there. */
    {
        int64_t lin = (int64_t)prof[0] + prof[1] + prof[2],
                lout = (int64_t)prof[n - 1] + prof[n - 2] + prof[n - 3];
        int64_t mid2 = lin + lout; /* 6 x mid level */
        uint32_t kk, kb = 0;
        int found = 0;
        (void)gm;
        (void)gp;
        (void)g0;
        for (kk = jb - 1; kk <= jb; kk++) {
            int64_t a6 = 6 * (int64_t)prof[kk] - mid2, b6 = 6 * (int64_t)prof[kk + 1] - mid2;
            if ((sign > 0 && a6 >= 0 && b6 < 0) || (sign < 0 && a6 <= 0 && b6 > 0)) {
                kb = kk;
                found = 1;
                break;
            }
        }
        if (!found) return BC_ERR_NOT_FOUND;
        den = 6 * ((int64_t)prof[kb] - prof[kb + 1]);
        /* 0 <= num/den < 1 and |den| < 2^28: plain division in Q16 */
        delta = ((6 * (int64_t)prof[kb] - mid2) * BC_Q16_ONE) / den;
        pos = ((int64_t)kb << 16) + delta;
    }
#endif
    e->x = (bc_q16_t)(r->ox + bc_rshr(pos * r->dx, 16));
    e->y = (bc_q16_t)(r->oy + bc_rshr(pos * r->dy, 16));
    e->grad = gb;
    e->contrast = sign * ((prof[0] + prof[1] + prof[2]) - (prof[n - 1] + prof[n - 2] + prof[n - 3])) / 3;
    e->ray = r->index;
    e->inlier = 1;
    {
        uint32_t inner = (uint32_t)prof[0];
        e->sat = (uint8_t)(polarity == BC_POL_DARK ? inner <= 256u : inner >= (full - 1u) * 256u);
    }
    return BC_OK;
}

int32_t bc_select_i32(int32_t *v, size_t n, size_t k)
{
    size_t lo = 0, hi = n - 1;
    while (lo < hi) {
        int32_t piv = v[lo + (hi - lo) / 2];
        size_t i = lo, j = hi;
        while (i <= j) {
            while (v[i] < piv) i++;
            while (v[j] > piv) j--;
            if (i <= j) {
                int32_t t = v[i];
                v[i] = v[j];
                v[j] = t;
                i++;
                if (j == 0) break;
                j--;
            }
        }
        if (k <= j)
            hi = j;
        else if (k >= i)
            lo = i;
        else
            break;
    }
    return v[k];
}

size_t bc_reject_outliers(bc_edge_pt *pts, const int32_t *resid2, size_t n, int32_t *scratch)
{
    /* resid2 are squared distances (px^2, Q16): the median of d^2 is the
     * square of the median |d|, so thr^2 = (3.5 * 1.4826)^2 * MAD^2,
     * floored at (0.1 px)^2. */
    size_t i, m = 0, kept = 0;
    int64_t mad2, thr2;
    for (i = 0; i < n; i++)
        if (pts[i].inlier) scratch[m++] = resid2[i];
    if (m < 5) return m;
    mad2 = bc_select_i32(scratch, m, m / 2);
    thr2 = mad2 * 2693 / 100; /* (3.5 * 1.4826)^2 = 26.93 */
    if (thr2 < BC_Q16_ONE / 100) thr2 = BC_Q16_ONE / 100;
    for (i = 0; i < n; i++) {
        if (pts[i].inlier && resid2[i] > thr2) pts[i].inlier = 0;
        if (pts[i].inlier) kept++;
    }
    return kept;
}
