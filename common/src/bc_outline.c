/*
 * Stage 2: subpixel outline along rays from the blob centroid.
 *
 * Each ray first finds the outline coarsely: it walks inwards in 1 px steps
 * from the blob's bounding box (grown by 2 px) to the first foreground pixel,
 * which makes it immune to glints and holes inside the sphere. bc_ray_edge
 * then measures the edge on the pixel row or column through that point
 * (15 exact pixels, Gaussian-smoothed, 50% crossing on a cubic; see there).
 *
 * Scaling and overflow:
 *  - positions are Q16 px (|x| < 2^29 for frames <= 8192 px); directions
 *    are Q30 unit vectors; t * d products are < 2^14 * 2^16 * 2^30 = 2^60.
 *  - the edge window's scaling is stated at bc_ray_edge.
 */
#include <string.h>

#include "ballcal/bc_core.h"

#define RAY_HALF_Q16 ((int64_t)3 * BC_Q16_ONE) /* coarse window half width: 3 px */
#define RAY_SAMPLES 13u                        /* 6 px at 0.5 px              */

#define is_fg(v, ws, x, y, o) bc_is_fg_blob((ws), (v), (x), (y), (o)->polarity, (o)->thr)

/* Distance (Q16) along unit direction d (Q30) from c to the line x = bound.
 * |bound - c| < 2^30 (Q16 of < 16384 px), so the shifted numerator is < 2^60. */
static int64_t t_to(int64_t bound_q16, int64_t c_q16, int64_t d_q30)
{
    int64_t num = bound_q16 - c_q16, t;
    if (d_q30 == 0 || (num < 0) != (d_q30 < 0)) return INT64_MAX;
    t = (num * BC_Q30_ONE) / d_q30;
    return t < 0 ? INT64_MAX : t;
}

static int ray_window(const bc_frame *f, int64_t cx, int64_t cy, int64_t c, int64_t s, int64_t tc, uint32_t k,
                      bc_ray *r);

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
            if (is_fg(bc_frame_px(f, (uint32_t)ix, (uint32_t)iy), ws, ix, iy, b)) {
                if (t == tmax) return BC_ERR_NOT_FOUND; /* starts inside another blob */
                tc = t + BC_Q16_ONE / 2;
                break;
            }
        }
    }
    if (tc < 0) return BC_ERR_NOT_FOUND;
    return ray_window(f, b->cx, b->cy, c, s, tc, k, r);
}

/* The fine window of a ray from (cx, cy) along (c, s) (Q30) whose coarse
 * crossing is tc (Q16 px) from the origin. */
static int ray_window(const bc_frame *f, int64_t cx, int64_t cy, int64_t c, int64_t s, int64_t tc, uint32_t k,
                      bc_ray *r)
{
    int64_t t = tc - RAY_HALF_Q16, x_s, y_s, x_e, y_e;
    if (t < 0) return BC_ERR_NOT_FOUND;
    x_s = cx + bc_rshr(t * c, 30);
    y_s = cy + bc_rshr(t * s, 30);
    x_e = cx + bc_rshr((tc + RAY_HALF_Q16) * c, 30);
    y_e = cy + bc_rshr((tc + RAY_HALF_Q16) * s, 30);
    /* The window's centre must leave bc_ray_edge its 15-pixel row or
     * column (7 px on either side) and one more pixel inside the frame. */
    {
        int64_t m = 7 * (int64_t)BC_Q16_ONE, xm = (int64_t)f->width * BC_Q16_ONE - m - BC_Q16_ONE;
        int64_t ym = (int64_t)f->height * BC_Q16_ONE - m - BC_Q16_ONE;
        int64_t xcn = (x_s + x_e) / 2, ycn = (y_s + y_e) / 2;
        if (xcn < m || ycn < m || xcn > xm || ycn > ym) return BC_ERR_BOUNDS;
    }
    r->ox = (bc_q16_t)x_s;
    r->oy = (bc_q16_t)y_s;
    r->dx = (bc_q16_t)bc_rshr(c, 15); /* 0.5 px * c: Q30 -> Q16 is >> 14, half is >> 15 */
    r->dy = (bc_q16_t)bc_rshr(s, 15);
    r->n = RAY_SAMPLES;
    r->index = (uint16_t)k;
    return BC_OK;
}

/* Chamfer 3-4 distance transform of the blob's box on a grid of cells of
 * `cell` px (at most BC_DT_SIDE - 2 along the box's longer side, one
 * background cell around it). A cell is foreground when the pixel at its
 * centre is. Values are in thirds of a cell: at most 4 * BC_DT_SIDE < 2^10,
 * uint16 never saturates. */
#define DT_SWEEPS 8u /* enough for a sphere on a stem; a blob that needs more is left partly unreached */

/* Over 80 lines by design: the grid, the two-pass transform and the disc search share the cell size and
 * the value bound stated above. */
int bc_disc_seed(const bc_frame *f, bc_workspace *ws, const bc_blob_info *b, bc_disc *d)
{
    uint32_t bw = (uint32_t)b->x1 - b->x0 + 1u, bh = (uint32_t)b->y1 - b->y0 + 1u, lng = bw > bh ? bw : bh;
    uint32_t cell = (lng + BC_DT_SIDE - 3u) / (BC_DT_SIDE - 2u), gw, gh, i, j, best = 0, bi = 0, bj = 0,
             second = 0;
    uint16_t *g = ws->dt;
    if (b->x1 < b->x0 || b->y1 < b->y0 || b->x1 >= f->width || b->y1 >= f->height) return BC_ERR_ARG;
    if (cell == 0) cell = 1;
    gw = (bw + cell - 1u) / cell + 2u;
    gh = (bh + cell - 1u) / cell + 2u;
    for (j = 0; j < gh; j++)
        for (i = 0; i < gw; i++) {
            uint16_t v = 0;
            if (i > 0 && j > 0 && i + 1u < gw && j + 1u < gh) {
                uint32_t x = b->x0 + (i - 1u) * cell + cell / 2u, y = b->y0 + (j - 1u) * cell + cell / 2u;
                if (x > b->x1) x = b->x1;
                if (y > b->y1) y = b->y1;
                if (is_fg(bc_frame_px(f, x, y), ws, (int32_t)x, (int32_t)y, b)) v = 1u;
            }
            g[j * gw + i] = v;
        }
    /* Keep only the blob's own cells (another blob may reach into its box):
     * flood from the cell of the blob's pixel (px, py), or a foreground
     * neighbour of it, by alternating sweeps (2 = reached) until none
     * changes, at most DT_SWEEPS pairs (cells not reached count as outside:
     * the disc found is then smaller, never another blob's). */
    {
        uint32_t si = (b->px - b->x0) / cell + 1u, sj = (b->py - b->y0) / cell + 1u, sweep, changed = 1;
        int di, dj, found = 0;
        if (b->px < b->x0 || b->py < b->y0 || si + 1u >= gw || sj + 1u >= gh) return BC_ERR_ARG;
        for (dj = -1; dj <= 1 && !found; dj++)
            for (di = -1; di <= 1 && !found; di++) {
                uint32_t q = (uint32_t)((int32_t)sj + dj) * gw + (uint32_t)((int32_t)si + di);
                if (g[q] == 1u) {
                    g[q] = 2u;
                    found = 1;
                }
            }
        if (!found) return BC_ERR_NOT_FOUND;
        for (sweep = 0; sweep < DT_SWEEPS && changed; sweep++) {
            changed = 0;
            for (j = 1; j + 1u < gh; j++)
                for (i = 1; i + 1u < gw; i++) {
                    uint32_t q = j * gw + i;
                    if (g[q] == 1u && (g[q - 1u] == 2u || g[q - gw] == 2u || g[q - gw - 1u] == 2u ||
                                       g[q - gw + 1u] == 2u)) {
                        g[q] = 2u;
                        changed = 1;
                    }
                }
            for (j = gh - 2u; j >= 1u; j--)
                for (i = gw - 2u; i >= 1u; i--) {
                    uint32_t q = j * gw + i;
                    if (g[q] == 1u && (g[q + 1u] == 2u || g[q + gw] == 2u || g[q + gw + 1u] == 2u ||
                                       g[q + gw - 1u] == 2u)) {
                        g[q] = 2u;
                        changed = 1;
                    }
                }
        }
        for (i = 0; i < gw * gh; i++) g[i] = g[i] == 2u ? (uint16_t)0xFFFFu : (uint16_t)0u;
    }
    /* forward and backward passes; border cells are 0 so neighbours exist */
    for (j = 1; j + 1u < gh; j++)
        for (i = 1; i + 1u < gw; i++) {
            uint32_t m = g[j * gw + i], q;
            if (!m) continue;
            q = g[j * gw + i - 1u] + 3u;
            if (q < m) m = q;
            q = g[(j - 1u) * gw + i] + 3u;
            if (q < m) m = q;
            q = g[(j - 1u) * gw + i - 1u] + 4u;
            if (q < m) m = q;
            q = g[(j - 1u) * gw + i + 1u] + 4u;
            if (q < m) m = q;
            g[j * gw + i] = (uint16_t)m;
        }
    for (j = gh - 2u; j >= 1u; j--)
        for (i = gw - 2u; i >= 1u; i--) {
            uint32_t m = g[j * gw + i], q;
            if (!m) continue;
            q = g[j * gw + i + 1u] + 3u;
            if (q < m) m = q;
            q = g[(j + 1u) * gw + i] + 3u;
            if (q < m) m = q;
            q = g[(j + 1u) * gw + i + 1u] + 4u;
            if (q < m) m = q;
            q = g[(j + 1u) * gw + i - 1u] + 4u;
            if (q < m) m = q;
            g[j * gw + i] = (uint16_t)m;
            if (m > best) {
                best = m;
                bi = i;
                bj = j;
            }
        }
    if (best == 0) return BC_ERR_NOT_FOUND;
    /* The largest other disc: a local maximum farther than the disc's radius
     * plus two cells, of at least half the disc's value, that stands out
     * from the lowest value on the straight path back to the disc by a
     * quarter of its own value and a cell (3). A second sphere touching this
     * one does (its neck is narrow); a stem or a rod is a ridge that falls
     * from the disc and stays level, and does not (along a straight, radial
     * stem the path follows the ridge). Each path is at most BC_DT_SIDE
     * cells; candidates only above the best found so far. */
    {
        uint32_t rr = best / 3u + 2u;
        for (j = 1; j + 1u < gh; j++)
            for (i = 1; i + 1u < gw; i++) {
                uint32_t di = i > bi ? i - bi : bi - i, dj = j > bj ? j - bj : bj - j, q = j * gw + i;
                uint32_t v = g[q], lo = v, n, k;
                if (di * di + dj * dj <= rr * rr || v <= second || v * 2u < best) continue;
                if (g[q - 1u] > v || g[q + 1u] > v || g[q - gw] > v || g[q + gw] > v || g[q - gw - 1u] > v ||
                    g[q - gw + 1u] > v || g[q + gw - 1u] > v || g[q + gw + 1u] > v)
                    continue;
                n = di > dj ? di : dj;
                for (k = 1; k < n; k++) { /* the path's k-th cell, rounded (between the two: >= 0, < 2^16) */
                    uint32_t x = (2u * ((bi * n + i * k - bi * k)) + n) / (2u * n),
                             y = (2u * ((bj * n + j * k - bj * k)) + n) / (2u * n);
                    if (g[y * gw + x] < lo) lo = g[y * gw + x];
                }
                if ((v - lo) * 4u >= v && v - lo >= 3u) second = v;
            }
    }
    /* the sampled pixel of the best cell, Q16; radius: the distance to the
     * nearest background cell, in px */
    {
        uint32_t x = b->x0 + (bi - 1u) * cell + cell / 2u, y = b->y0 + (bj - 1u) * cell + cell / 2u;
        d->cx = (bc_q16_t)((int64_t)(x > b->x1 ? b->x1 : x) * BC_Q16_ONE);
        d->cy = (bc_q16_t)((int64_t)(y > b->y1 ? b->y1 : y) * BC_Q16_ONE);
    }
    d->r_px = (uint16_t)((best * cell + 1u) / 3u);
    d->cell = (uint16_t)cell;
    d->second_q8 = (uint16_t)(second * 256u / best);
    d->polarity = b->polarity;
    d->thr = b->thr;
    return BC_OK;
}

int bc_ray_setup_out(const bc_frame *f, const bc_workspace *ws, const bc_disc *d, uint32_t k, uint32_t nrays,
                     bc_ray *r)
{
    /* Outwards from the seed, 1 px per step, to the first background pixel
     * within 2 r + 2 cells + 8 px: rays along a stem find none and are not
     * used. Positions stay < 2^30 (Q16 of < 16384 px). */
    int64_t c, s, tmax = ((int64_t)2 * d->r_px + (int64_t)2 * d->cell + 8) * BC_Q16_ONE, t;
    int64_t x = d->cx + BC_Q16_ONE / 2, y = d->cy + BC_Q16_ONE / 2, sx, sy;
    const int64_t reach = ((int64_t)d->r_px * 7 / 5 + d->cell) * BC_Q16_ONE; /* 1.4 r + a cell */
    if (nrays == 0 || k >= nrays || nrays > BC_MAX_EDGE_POINTS) return BC_ERR_ARG;
    c = ws->dir_c[k];
    s = ws->dir_s[k];
    sx = bc_rshr(c, 14);
    sy = bc_rshr(s, 14);
    for (t = 0; t <= tmax; t += BC_Q16_ONE, x += sx, y += sy) {
        int32_t ix = (int32_t)(x >> 16), iy = (int32_t)(y >> 16);
        if (x < 0 || y < 0 || ix >= (int32_t)f->width || iy >= (int32_t)f->height)
            /* off the frame inside the disc's reach: the sphere is cut by the
             * border; farther out the ray followed a stem off the frame */
            return t < reach ? BC_ERR_BOUNDS : BC_ERR_NOT_FOUND;
        if (!is_fg(bc_frame_px(f, (uint32_t)ix, (uint32_t)iy), ws, ix, iy, d)) {
            int e;
            if (t == 0) return BC_ERR_NOT_FOUND; /* the seed is not inside */
            e = ray_window(f, d->cx, d->cy, c, s, t - BC_Q16_ONE / 2, k, r);
            /* a crossing too near the border beyond the disc's reach is a stem's side */
            if (e == BC_ERR_BOUNDS && t >= reach) return BC_ERR_NOT_FOUND;
            return e;
        }
    }
    return BC_ERR_NOT_FOUND;
}

/* Gaussian (sigma 0.8 px) 7-tap smoothing weights, Q12, summing to 4096. */
static const int32_t kSmooth[4] = {2044, 935, 90, 2};

/* Where the smoothed profile crosses `level` between samples j and j + 1:
 * t in [0, 1] Q16 on the cubic through sm[j - 1 .. j + 2], two Newton
 * steps from the linear estimate. sm and level are DN Q8 (< 2^25 apart);
 * the Q16 basis keeps the products < 2^42. */
static int64_t cross_t(const int32_t *sm, int32_t j, int64_t level)
{
    int64_t w0 = sm[j - 1] - level, w1 = sm[j] - level, w2 = sm[j + 1] - level, w3 = sm[j + 2] - level;
    int64_t t = (w1 * BC_Q16_ONE) / (w1 - w2); /* linear start, [0, 1] in Q16 */
    int it;
    for (it = 0; it < 2; it++) {
        int64_t t2 = (t * t) >> 16, t3 = (t2 * t) >> 16, P, D;
        int64_t L0 = -(t3 - 3 * t2 + 2 * t) / 6, L1 = (t3 - 2 * t2 - t + (int64_t)2 * BC_Q16_ONE) / 2;
        int64_t L2 = -(t3 - t2 - 2 * t) / 2, L3 = (t3 - t) / 6;
        int64_t D0 = -(3 * t2 - 6 * t + (int64_t)2 * BC_Q16_ONE) / 6, D1 = (3 * t2 - 4 * t - BC_Q16_ONE) / 2;
        int64_t D2 = -(3 * t2 - 2 * t - (int64_t)2 * BC_Q16_ONE) / 2, D3 = (3 * t2 - BC_Q16_ONE) / 6;
        P = w0 * L0 + w1 * L1 + w2 * L2 + w3 * L3;
        D = w0 * D0 + w1 * D1 + w2 * D2 + w3 * D3;
        if (D == 0) break;
        t -= (P * BC_Q16_ONE) / D;
        if (t < 0) t = 0;
        if (t > BC_Q16_ONE) t = BC_Q16_ONE;
    }
    return t;
}

/* The frame bilinearly at (x, y), Q16 px, x and y within [0, size - 1):
 * DN Q16. Each row's blend is Q16 weights (summing to 2^16) times pixels
 * < 2^16: < 2^32; blended again < 2^48 before the shift. */
static int64_t px_bilinear(const bc_frame *f, int64_t x, int64_t y)
{
    uint32_t x0 = (uint32_t)(x >> 16), y0 = (uint32_t)(y >> 16);
    int64_t fx = x & 0xFFFF, fy = y & 0xFFFF;
    int64_t top = (BC_Q16_ONE - fx) * bc_frame_px(f, x0, y0) + fx * bc_frame_px(f, x0 + 1u, y0);
    int64_t bot = (BC_Q16_ONE - fx) * bc_frame_px(f, x0, y0 + 1u) + fx * bc_frame_px(f, x0 + 1u, y0 + 1u);
    return ((BC_Q16_ONE - fy) * top + fy * bot) >> 16;
}

/* Over 80 lines by design: the window, the smoothing, the plateaus and the subpixel crossing are one pass
 * over one profile buffer, with the Q formats stated in the body. */
int bc_ray_edge(const bc_frame *f, const bc_ray *r, int polarity, int32_t *prof, bc_edge_pt *e)
{
    /* The edge is measured on the pixel row (or column) through the coarse
     * crossing, along the axis closer to the ray: pixel values there are
     * exact samples, so no 2D interpolation biases the result. The 15
     * pixels from -7 to +7 px around the crossing are smoothed by a
     * Gaussian of sigma 0.8 px (which leaves a symmetric edge where it is
     * and makes it well sampled), and the 50% crossing between the local
     * plateaus (4-6 px in and out along the ray, not the line, bilinearly)
     * is found on the cubic through
     * the four samples around it. Scaling: pixels are DN (< 2^16), the
     * smoothed profile is DN Q8 (< 2^24, weights Q12 summing to 2^12), the
     * cubic's values are DN Q8 and its Q16 basis keeps products < 2^42. */
    int32_t *v = prof, sm[BC_EDGE_WIN];
    int64_t xc = (int64_t)r->ox + (int64_t)(r->n / 2) * r->dx,
            yc = (int64_t)r->oy + (int64_t)(r->n / 2) * r->dy;
    int horiz = (r->dx < 0 ? -r->dx : r->dx) >= (r->dy < 0 ? -r->dy : r->dy);
    int step = horiz ? (r->dx >= 0 ? 1 : -1) : (r->dy >= 0 ? 1 : -1);
    int sign = polarity == BC_POL_DARK ? -1 : 1, pass;
    int32_t ic = (int32_t)(((horiz ? xc : yc) + BC_Q16_ONE / 2) >> 16);
    int32_t line = (int32_t)(((horiz ? yc : xc) + BC_Q16_ONE / 2) >> 16);
    int32_t len = (int32_t)(horiz ? f->width : f->height), other = (int32_t)(horiz ? f->height : f->width);
    int32_t jb = 0, gb = 0, j, kb = -1, H = BC_EDGE_WIN / 2;
    int64_t lin, lout, mid, t;
    uint32_t full = ((uint32_t)1 << f->bits) - 1u; /* saturation at the data's depth, not the container's */
    if (line < 0 || line >= other) return BC_ERR_BOUNDS;
    for (pass = 0; pass < 2; pass++) {
        int32_t lo_i = ic - H, hi_i = ic + H;
        if (lo_i < 0 || hi_i >= len) return BC_ERR_BOUNDS;
        {
            /* walk the line with a pointer: pixel pitch along it in bytes */
            size_t bpp = f->bits > 8 ? 2u : 1u;
            ptrdiff_t pitch = (ptrdiff_t)(horiz ? bpp : f->stride) * step;
            const uint8_t *q = (const uint8_t *)f->data + (size_t)(horiz ? line : ic - step * H) * f->stride +
                               (size_t)(horiz ? ic - step * H : line) * bpp;
            if (bpp == 1) {
                for (j = 0; j < BC_EDGE_WIN; j++, q += pitch) v[j] = *q;
            } else {
                for (j = 0; j < BC_EDGE_WIN; j++, q += pitch) {
                    uint16_t w;
                    bc_memcpy(&w, q, 2);
                    v[j] = w;
                }
            }
        }
        /* non-negative sums < 2^16 * 2^12 = 2^28: int32, rounded shift to Q8 */
        for (j = 3; j < BC_EDGE_WIN - 3; j++)
            sm[j] = (kSmooth[0] * v[j] + kSmooth[1] * (v[j - 1] + v[j + 1]) +
                     kSmooth[2] * (v[j - 2] + v[j + 2]) + kSmooth[3] * (v[j - 3] + v[j + 3]) + 8) >>
                    4;
        jb = 0;
        gb = 0;
        for (j = 4; j < BC_EDGE_WIN - 4; j++) {
            int32_t g = sign * (sm[j - 1] - sm[j + 1]);
            if (g > gb) {
                gb = g;
                jb = j;
            }
        }
        if (gb <= 0) return BC_ERR_NOT_FOUND;
        /* re-centre once on the gradient peak */
        if (pass == 0 && (jb - H > 1 || jb - H < -1)) {
            ic += step * (jb - H);
            continue;
        }
        break;
    }
    if (jb < 5 || jb > BC_EDGE_WIN - 6) return BC_ERR_NOT_FOUND;
    /* The plateaus: 4-6 px in and out of the window's centre along the ray
     * (on a row at 45 deg the window's ends are only 2.8-4.2 px from the
     * edge, and within a blur's reach of it), interpolated bilinearly (a
     * plateau is flat: the interpolation does not move it; the nearest
     * pixel's jitter of up to 0.7 px along a slope would) */
    {
        int64_t wx = (int64_t)(horiz ? ic : line) * BC_Q16_ONE, wy = (int64_t)(horiz ? line : ic) * BC_Q16_ONE;
        int64_t ux = 2 * (int64_t)r->dx, uy = 2 * (int64_t)r->dy; /* the unit direction, Q16 */
        int64_t si = 0, so = 0;
        int32_t d;
        for (d = 4; d <= 6; d++) {
            si += px_bilinear(f, wx - d * ux, wy - d * uy);
            so += px_bilinear(f, wx + d * ux, wy + d * uy);
        }
        lin = (si * 256 / 3 + BC_Q16_ONE / 2) >> 16;
        lout = (so * 256 / 3 + BC_Q16_ONE / 2) >> 16;
    }
    mid = (lin + lout) / 2;
    for (j = jb - 1; j <= jb; j++) {
        int64_t a = sm[j] - mid, b = sm[j + 1] - mid;
        if ((sign > 0 && a >= 0 && b < 0) || (sign < 0 && a <= 0 && b > 0)) {
            kb = j;
            break;
        }
    }
    if (kb < 4 || kb > BC_EDGE_WIN - 6) return BC_ERR_NOT_FOUND; /* sm[kb - 1 .. kb + 2] exist */
    t = cross_t(sm, kb, mid);
    {
        /* position along the line, Q16: ic + step * (kb - H + t) */
        int64_t along = (int64_t)ic * BC_Q16_ONE + step * (((int64_t)(kb - H) * BC_Q16_ONE) + t);
        e->x = (bc_q16_t)(horiz ? along : (int64_t)line * BC_Q16_ONE);
        e->y = (bc_q16_t)(horiz ? (int64_t)line * BC_Q16_ONE : along);
    }
    e->grad = gb;
    e->contrast = (int32_t)(sign * (lin - lout));
    /* interior rise: pixels 5-6 px inside the crossing against 2-3 px inside
     * (kb - 2 >= 2 and kb - 6 >= 0 hold for kb >= 6; else the window's end) */
    {
        int32_t jd = kb - 6 < 0 ? 0 : kb - 6, jn = kb - 3 < jd + 2 ? jd + 2 : kb - 3;
        e->slope = (int32_t)sign * (((v[jd] + v[jd + 1]) - (v[jn] + v[jn + 1])) * 128);
    }
    /* exterior fall, the mirror of the rise: pixels kb + 3, kb + 4 (2-4 px
     * out of the crossing at kb + t) against kb + 6, kb + 7 (5-7 px out);
     * over the outline's points (t uniform in [0, 1)) the distances are those
     * of the rise's pixels, so a blurred flat edge has fall = rise on average.
     * Near the window's end (kb >= 8) the pixels shift in as the rise's do. */
    {
        int32_t jf = kb + 6 > BC_EDGE_WIN - 2 ? BC_EDGE_WIN - 2 : kb + 6, jm = kb + 3 > jf - 2 ? jf - 2 : kb + 3;
        e->fall = (int32_t)sign * (((v[jm] + v[jm + 1]) - (v[jf] + v[jf + 1])) * 128);
    }
    /* the distances from the 50 % crossing in to that of 80 % of the way
     * from the outer plateau to the inner one, and out to that of 20 %, on the smoothed profile
     * (the cubic, as the 50 % one): a blurred step with flat plateaus has the
     * same width all round, whatever the blur; a lamp's shading steepens the
     * inside of the edge on one side only (bc_sphere.level_shift). Levels
     * and samples are DN Q8; the positions are Q16 in [4, BC_EDGE_WIN - 5].
     * Both 0 when a level is not crossed in the window. */
    e->lv_in = e->lv_out = 0;
    {
        int64_t l80 = lin - (lin - lout) / 5, l20 = lout + (lin - lout) / 5, p50 = (int64_t)kb * BC_Q16_ONE + t,
                p80 = -1, p20 = -1;
        for (j = kb; j >= 4 && p80 < 0; j--)
            if (sign * (sm[j] - l80) >= 0 && sign * (sm[j + 1] - l80) < 0)
                p80 = (int64_t)j * BC_Q16_ONE + cross_t(sm, j, l80);
        for (j = kb; j <= BC_EDGE_WIN - 6 && p20 < 0; j++)
            if (sign * (sm[j] - l20) > 0 && sign * (sm[j + 1] - l20) <= 0)
                p20 = (int64_t)j * BC_Q16_ONE + cross_t(sm, j, l20);
        if (p80 >= 0 && p20 > p50 && p50 > p80) {
            e->lv_in = (int32_t)(p50 - p80);
            e->lv_out = (int32_t)(p20 - p50);
        }
    }
    e->lout = (int32_t)lout;
    {
        /* D, the outer plateau's distance from the crossing along the line (Q16 px, < 2^20).
         * The 20 % level rises 0.8 D g and the 80 % one 0.2 D g; the ramp
         * itself, blurred, stands 1.0 g above the edge's level at the 20 %
         * crossing and 0.1 g at the 80 % one (0.9 px out and in, a 1.1 px
         * spread): (0.6 D - 0.9) / (0.7 gb / 2 / 256) px per DN/px =
         * (0.6 D - 0.9) 731 / gb; gb > 0, the product < 2^30. A bright
         * sphere's levels rise with the plateau, which moves the 20 %
         * crossing in: the width falls (the sign) */
        int64_t a = 2 * (int64_t)(horiz ? r->dx : r->dy), D;
        if (a < 0) a = -a; /* the ray's share along the line, Q16 in [0.7, 1] (bc_ray dx, dy: 0.5 px) */
        if (a < BC_Q16_ONE / 2) a = BC_Q16_ONE / 2;
        /* the plateau sits 5 px from the window's centre along the ray: 5 / a along the line */
        D = ((int64_t)5 << 32) / a - ((int64_t)(kb - H) * BC_Q16_ONE + t);
        e->ramp = (int32_t)(-(int64_t)sign * (D * 3 / 5 - 58982) * 731 / gb);
    }
    e->dn = v[BC_EDGE_WIN - 2] > v[BC_EDGE_WIN - 3] ? v[BC_EDGE_WIN - 2] - v[BC_EDGE_WIN - 3]
                                                    : v[BC_EDGE_WIN - 3] - v[BC_EDGE_WIN - 2];
    e->ray = r->index;
    e->inlier = 1;
    e->weak = 0;
    e->sat = (uint8_t)(polarity == BC_POL_DARK ? (uint32_t)v[1] == 0u : (uint32_t)v[1] >= full);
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
