/*
 * Stage 1: the frame and parameter checks, and connected components in one
 * pass per polarity searched, on the thresholds bc_thresh.c sets.
 *
 * Scaling and overflow:
 *  - Components are found on every BC_ROW_STEP-th row, at full column
 *    resolution, as runs joined with union-find (8-connectivity between
 *    scanned rows). Moment sums are kept relative to a per-blob origin
 *    (ox, oy) so that |x - ox|, |y - oy| <= 8192: sxx <= area * 2^26 with
 *    area <= 2^25, i.e. < 2^51; they are moved to the surviving origin when
 *    two blobs join (parallel-axis identities, int64).
 */
#include <string.h>

#include "ballcal/bc_core.h"
#include "bc_thresh.h"

int bc_frame_check(const bc_frame *f)
{
    uint32_t bpp;
    if (!f || !f->data) return BC_ERR_ARG;
    if (f->width < 8 || f->height < 8) return BC_ERR_BOUNDS;
    if (f->width > BC_MAX_WIDTH || f->height > BC_MAX_HEIGHT) return BC_ERR_BOUNDS;
    if (f->bits < 8 || f->bits > 16) return BC_ERR_FORMAT;
    bpp = f->bits > 8 ? 2u : 1u;
    if (f->stride < f->width * bpp) return BC_ERR_ARG;
    return BC_OK;
}

void bc_params_default(bc_params *p)
{
    bc_memset(p, 0, sizeof *p);
    p->det.polarity = BC_POL_AUTO;
    p->det.min_contrast = 0; /* automatic: K sigma of the frame's noise */
    p->det.min_radius_px = BC_MIN_RADIUS_PX;
    p->det.max_radius_px = BC_MAX_RADIUS_PX;
    p->correction = BC_CORR_NONE;
}

int bc_params_check(const bc_params *p)
{
    int i;
    if (!p) return BC_ERR_ARG;
    if (p->det.polarity > BC_POL_DARK) return BC_ERR_ARG;
    if (p->det.min_radius_px < BC_MIN_RADIUS_PX || p->det.max_radius_px > BC_MAX_RADIUS_PX ||
        p->det.min_radius_px > p->det.max_radius_px)
        return BC_ERR_ARG;
    if (p->correction > BC_CORR_EXACT) return BC_ERR_ARG;
    if (p->correction == BC_CORR_EXACT && !p->has_camera) return BC_ERR_ARG;
    if (p->correction == BC_CORR_POLY && !p->has_poly) return BC_ERR_ARG;
    if (p->has_camera) {
        /* focal lengths 16..32767 px; principal point within half a frame of
         * the largest frame's edges */
        const bc_camera *c = &p->cam;
        const int32_t lo_x = -(int32_t)(BC_MAX_WIDTH / 2u) * BC_Q16_ONE,
                      hi_x = (int32_t)(BC_MAX_WIDTH * 3u / 2u) * BC_Q16_ONE;
        const int32_t lo_y = -(int32_t)(BC_MAX_HEIGHT / 2u) * BC_Q16_ONE,
                      hi_y = (int32_t)(BC_MAX_HEIGHT * 3u / 2u) * BC_Q16_ONE;
        if (c->fx < 16 * BC_Q16_ONE || c->fy < 16 * BC_Q16_ONE) return BC_ERR_ARG;
        if (c->cx < lo_x || c->cx > hi_x || c->cy < lo_y || c->cy > hi_y) return BC_ERR_ARG;
    }
    if (p->has_camera > 1 || p->has_poly > 1) return BC_ERR_ARG;
    if (p->radius_mm < 0) return BC_ERR_ARG;
    if (p->det.roi[2] || p->det.roi[3]) {
        if (p->det.roi[0] >= p->det.roi[2] || p->det.roi[1] >= p->det.roi[3]) return BC_ERR_ARG;
    }
    for (i = 0; i < 4; i++)
        if (p->det.roi[i] > BC_MAX_WIDTH && p->det.roi[i] > BC_MAX_HEIGHT) return BC_ERR_ARG;
    return BC_OK;
}

static uint32_t uf_find(uint32_t *parent, uint32_t a)
{
    while (parent[a] != a) {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    return a;
}

/* Re-express moment sums about a new origin: x' = x + dx, dx = old - new. */
static void blob_shift(bc_blob *b, int64_t dx, int64_t dy)
{
    int64_t n = b->area;
    b->sxx += 2 * dx * b->sx + n * dx * dx;
    b->syy += 2 * dy * b->sy + n * dy * dy;
    b->sxy += dx * b->sy + dy * b->sx + n * dx * dy;
    b->sx += n * dx;
    b->sy += n * dy;
}

static uint32_t uf_union(bc_workspace *ws, uint32_t a, uint32_t b)
{
    bc_blob *A, *B;
    a = uf_find(ws->parent, a);
    b = uf_find(ws->parent, b);
    if (a == b) return a;
    if (ws->blob[a].area < ws->blob[b].area) {
        uint32_t t = a;
        a = b;
        b = t;
    }
    A = &ws->blob[a];
    B = &ws->blob[b];
    blob_shift(B, (int64_t)B->ox - A->ox, (int64_t)B->oy - A->oy);
    A->sx += B->sx;
    A->sy += B->sy;
    A->sxx += B->sxx;
    A->syy += B->syy;
    A->sxy += B->sxy;
    A->area += B->area;
    if (B->x0 < A->x0) A->x0 = B->x0;
    if (B->y0 < A->y0) A->y0 = B->y0;
    if (B->x1 > A->x1) A->x1 = B->x1;
    if (B->y1 > A->y1) A->y1 = B->y1;
    A->border |= B->border;
    ws->parent[b] = a;
    return a;
}

static void run_add(bc_blob *b, uint32_t x0, uint32_t x1, uint32_t y)
{
    /* Sums over x = x0..x1 of (x - ox) and (x - ox)^2, closed form. */
    int64_t n = (int64_t)x1 - x0 + 1;
    int64_t a = (int64_t)x0 - b->ox, c = (int64_t)x1 - b->ox;
    int64_t sx = n * (a + c) / 2;
    /* sum_{k=a}^{c} k^2 = S(c) - S(a-1), S(m) = m(m+1)(2m+1)/6 */
    int64_t sxx = (c * (c + 1) * (2 * c + 1) - (a - 1) * a * (2 * a - 1)) / 6;
    int64_t dy = (int64_t)y - b->oy;
    b->area += (uint32_t)n;
    b->sx += sx;
    b->sxx += sxx;
    b->sy += n * dy;
    b->syy += n * dy * dy;
    b->sxy += dy * sx;
    if (x0 < b->x0) b->x0 = (uint16_t)x0;
    if (x1 > b->x1) b->x1 = (uint16_t)x1;
    if (y < b->y0) b->y0 = (uint16_t)y;
    if (y > b->y1) b->y1 = (uint16_t)y;
}

/* Appends the run [x0, x1], or records that the row had too many. */
static void push_run(bc_run *runs, uint32_t maxruns, uint32_t *n, uint32_t *overflow, uint32_t x0,
                     uint32_t x1)
{
    if (*n < maxruns) {
        runs[*n].x0 = (uint16_t)x0;
        runs[*n].x1 = (uint16_t)x1;
        (*n)++;
    } else {
        *overflow = 1;
    }
}

/* One pixel of a row's run scan, both bit depths: a foreground pixel opens a run, the next
 * background one closes it at x - 1. */
static inline void run_step(int fg, uint32_t x, int *in, uint32_t *start, bc_run *runs, uint32_t maxruns,
                            uint32_t *n, uint32_t *overflow)
{
    if (fg && !*in) {
        *in = 1;
        *start = x;
    } else if (!fg && *in) {
        *in = 0;
        push_run(runs, maxruns, n, overflow, *start, x - 1);
    }
}

/* Foreground test, branch free: bright: v > T; dark: v <= T, written as
 * (v ^ xm) > tt with xm = full scale and tt = full - T - 1 (see below). */
static uint32_t scan_row(const bc_frame *f, uint32_t y, uint32_t xa, uint32_t xb, uint32_t xm, uint32_t tt,
                         bc_run *runs, uint32_t maxruns, uint32_t *nruns)
{
    uint32_t n = 0, x = xa;
    const uint8_t *row = (const uint8_t *)f->data + (size_t)y * f->stride;
    int in = 0;
    uint32_t start = 0, overflow = 0;
    if (f->bits == 8) {
        const uint8_t *p = row;
        /* SWAR skip of 8 background pixels at a time: a byte b is
         * foreground when (b ^ xm) > tt (tt <= 254). With lo = b & 0x7F and
         * t7 = tt & 0x7F, lo > t7 sets bit 7 of lo + (127 - t7) with no carry
         * out of the byte; then b > tt is (hi | gt) for tt < 128 and
         * (hi & gt) for tt >= 128. */
        const uint64_t L = 0x0101010101010101ull, H = 0x8080808080808080ull;
        const uint64_t X = (uint64_t)(xm & 0xFFu) * L, add = (uint64_t)(127u - (tt & 0x7Fu)) * L;
        const uint64_t orm = tt >= 128u ? 0 : ~(uint64_t)0;
        while (x < xb) {
            if (!in) {
                while (x + 32 <= xb) {
                    uint64_t w[4], acc = 0;
                    int q;
                    bc_memcpy(w, p + x, 32);
                    for (q = 0; q < 4; q++) {
                        uint64_t v = w[q] ^ X, hi = v & H, gt = ((v & ~H) + add) & H;
                        acc |= (hi & gt) | (orm & (hi | gt));
                    }
                    if (acc) break;
                    x += 32;
                }
                while (x + 8 <= xb) {
                    uint64_t v, hi, gt;
                    bc_memcpy(&v, p + x, 8);
                    v ^= X;
                    hi = v & H;
                    gt = ((v & ~H) + add) & H;
                    if ((hi & gt) | (orm & (hi | gt))) break;
                    x += 8;
                }
                if (x >= xb) break;
            }
            run_step((int)((p[x] ^ xm) > tt), x, &in, &start, runs, maxruns, &n, &overflow);
            x++;
        }
    } else {
        while (x < xb) {
            uint16_t v;
            bc_memcpy(&v, row + (size_t)2u * x, 2);
            run_step((int)(((uint32_t)v ^ xm) > tt), x, &in, &start, runs, maxruns, &n, &overflow);
            x++;
        }
    }
    if (in) push_run(runs, maxruns, &n, &overflow, start, xb - 1);
    *nruns = n;
    return overflow;
}

/* scan_row over the ROI tile by tile, each with its own threshold; a run cut
 * by a tile boundary is joined again. */
static uint32_t scan_row_tiles(const bc_frame *f, const bc_workspace *ws, const uint32_t *thr_tab, int pol,
                               uint32_t y, const uint32_t roi[4], uint32_t xm, bc_run *runs, uint32_t *nruns)
{
    uint32_t tx, n = 0, overflow = 0, ty = (y - ws->tile_y0) / ws->tile_h;
    if (ty >= BC_TILES) ty = BC_TILES - 1u;
    for (tx = 0; tx < BC_TILES; tx++) {
        uint32_t xa = roi[0] + tx * ws->tile_w, xb = xa + ws->tile_w, m = 0, thr, tt;
        if (xa >= roi[2]) break;
        if (xb > roi[2] || tx == BC_TILES - 1u) xb = roi[2];
        thr = thr_tab[ty * BC_TILES + tx];
        if (thr == BC_THR_NONE || (pol == BC_POL_BRIGHT && thr >= (f->bits == 8 ? 255u : 65535u))) continue;
        tt = pol == BC_POL_BRIGHT ? thr : xm - thr - 1u;
        overflow |= scan_row(f, y, xa, xb, xm, tt, runs + n, BC_MAX_RUNS_PER_ROW - n, &m);
        if (m && n && runs[n - 1].x1 + 1u == runs[n].x0) {
            uint32_t q;
            runs[n - 1].x1 = runs[n].x1; /* joined across the boundary */
            for (q = 0; q + 1u < m; q++) runs[n + q] = runs[n + q + 1u];
            m--;
        }
        n += m;
        if (n >= BC_MAX_RUNS_PER_ROW) {
            overflow = 1;
            break;
        }
    }
    *nruns = n;
    return overflow;
}

/* One labelling pass for objects of polarity pol: runs on every BC_ROW_STEP-th row against the global
 * threshold thr (tt, xm: scan_row's form of it) or the tiles' thr_tab, joined with union-find; the blobs
 * that pass the size filter are appended to ws->found, in label (raster) order. One function over about
 * 80 lines, by design: the run scan, the label merge and the blob moments share one row's state (the
 * previous and current rows' runs, the labels in use), and the overflow bounds of docs/core.md are stated
 * for its sums; splitting it would pass that state through every call. */
/* The largest ratio tr^2 / det of a blob's second moments (Q8) that one
 * sphere's image can have at centroid (cx, cy) (Q16 px). Without a camera, an
 * axis ratio of 2 (variance ratio K = 4: up to 60 degrees off axis). With one,
 * K = 1.25^2 (1 + x^2 + y^2) where that is larger, (x, y) the centroid on the
 * normalised plane (a sphere's (a/b)^2 is 1 + x^2 + y^2 for a small one, with
 * sphere_aspect's 25 % for the fit and the lens), x^2 + y^2 capped at 63. The
 * eigenvalue ratio exceeds K when tr^2 / det > (1 + K)^2 / K. Scaling: x, y Q8
 * (|dx| < 2^30 over fx >= 2^20 in Q16: < 2^18), squares < 2^36 >> 8; K Q8 <=
 * 25600, (256 + K)^2 < 2^30. */
static int64_t elong_limit_q8(const bc_params *p, int64_t cx, int64_t cy)
{
    int64_t k8 = 1024, x8, y8;
    if (p->has_camera && bc_div_shift(cx - p->cam.cx, p->cam.fx, 8, &x8) == BC_OK &&
        bc_div_shift(cy - p->cam.cy, p->cam.fy, 8, &y8) == BC_OK && bc_abs64(x8) < ((int64_t)1 << 18) &&
        bc_abs64(y8) < ((int64_t)1 << 18)) {
        int64_t r2 = (x8 * x8 + y8 * y8) >> 8;
        if (r2 > 63 * 256) r2 = 63 * 256;
        if ((256 + r2) * 25 / 16 > k8) k8 = (256 + r2) * 25 / 16;
    }
    return (256 + k8) * (256 + k8) / k8;
}

/* Whether blob b's box meets found object q's (both inclusive). */
static int boxes_meet(const bc_blob *b, const bc_blob_info *q)
{
    return b->x0 <= q->x1 && q->x0 <= b->x1 && b->y0 <= q->y1 && q->y0 <= b->y1;
}

/* A blob of the dim or the hole pass against the objects found before it (the first nprior; inside - 1:
 * the hole's container, which it is inside by design). The dim pass finds every object found before too,
 * with its blur's skirt, and the hole pass may find again what the other polarity's thresholds found in
 * part: a blob that meets one of them is one of those (or touches one, and would be merged), and is not
 * kept (returns 0); a hole touching its box's edge is the container's exterior. Unless what it meets are
 * fragments of it: a sphere whose plateau is near a threshold leaves pieces of its noise above it, all
 * inside its box, of its polarity and under half its area (the dim pass: a brighter object's skirt holds
 * the object, of most of its area). A hole's threshold is its container's own level, where the other
 * polarity's tiles take what of it each tile's threshold reaches: whatever of its polarity it meets
 * inside its box (2 px of margin) is such a piece, or the same sphere on a threshold less its own, and what
 * of the other polarity lies inside it is its own glint or reflection (a lit spot on a dark sphere in front
 * of a bright panel), no sphere. They give way (marked gone, removed by bc_find_blobs) and the blob is kept
 * (returns 1). */
static int fragments_give_way(bc_workspace *ws, const bc_blob *b, uint32_t nprior, int pol, uint32_t inside)
{
    const int hole = ((uint32_t)pol & BC_POL_HOLE) != 0;
    const uint32_t m = hole ? 2u : 0u;
    uint32_t j, meets = 0, frags = 1;
    uint64_t farea = 0;
    if (hole && b->border) return 0;
    for (j = 0; j < nprior; j++) {
        const bc_blob_info *q = &ws->found[j];
        if (q->gone || j + 1u == inside || !boxes_meet(b, q)) continue;
        meets++;
        farea += q->area;
        if ((uint32_t)q->x0 + m < b->x0 || q->x1 > (uint32_t)b->x1 + m || (uint32_t)q->y0 + m < b->y0 ||
            q->y1 > (uint32_t)b->y1 + BC_ROW_STEP - 1u + m ||
            (!hole && BC_POL_OF(q->polarity) != BC_POL_OF(pol)))
            frags = 0;
    }
    if (meets && (!frags || (!hole && farea * 2u >= (uint64_t)b->area * BC_ROW_STEP))) return 0;
    for (j = 0; meets && j < nprior; j++) {
        bc_blob_info *q = &ws->found[j];
        if (!q->gone && j + 1u != inside && boxes_meet(b, q)) q->gone = 1;
    }
    return 1;
}

static int label_pass(const bc_frame *f, const bc_params *p, bc_workspace *ws, const uint32_t roi[4], int pol,
                      const uint32_t *thr_tab, uint32_t xm, uint32_t tt, uint32_t inside)
{
    uint32_t y, nlabels = 0, cur = 0, nprev = 0, ncur = 0, i;
    const uint32_t nprior = ws->nfound;
    /* Components: runs on every BC_ROW_STEP-th row, union-find. */
    for (y = roi[1]; y < roi[3]; y += BC_ROW_STEP) {
        uint32_t j = 0, border_row;
        bc_run *prev = ws->runs[cur ^ 1u], *now = ws->runs[cur];
        if (thr_tab ? scan_row_tiles(f, ws, thr_tab, BC_POL_OF(pol), y, roi, xm, now, &ncur)
                      : scan_row(f, y, roi[0], roi[2], xm, tt, now, BC_MAX_RUNS_PER_ROW, &ncur))
            ws->label_overflow = 1;
        border_row = (y < roi[1] + BC_ROW_STEP) || (y + BC_ROW_STEP >= roi[3]);
        for (i = 0; i < ncur; i++) {
            uint32_t lab = 0, has = 0;
            /* Previous runs overlapping [x0-1, x1+1]. */
            while (j < nprev && (uint32_t)prev[j].x1 + 1u < now[i].x0) j++;
            {
                uint32_t k = j;
                while (k < nprev && prev[k].x0 <= (uint32_t)now[i].x1 + 1u) {
                    if (prev[k].label) {
                        if (!has) {
                            lab = uf_find(ws->parent, prev[k].label);
                            has = 1;
                        } else
                            lab = uf_union(ws, lab, prev[k].label);
                    }
                    k++;
                }
            }
            if (!has) {
                if (nlabels + 1u >= BC_MAX_LABELS) {
                    ws->label_overflow = 1;
                    now[i].label = 0;
                    continue;
                }
                lab = ++nlabels;
                ws->parent[lab] = lab;
                bc_memset(&ws->blob[lab], 0, sizeof ws->blob[lab]);
                ws->blob[lab].ox = now[i].x0;
                ws->blob[lab].oy = (uint16_t)y;
                ws->blob[lab].x0 = now[i].x0;
                ws->blob[lab].x1 = now[i].x1;
                ws->blob[lab].y0 = ws->blob[lab].y1 = (uint16_t)y;
            }
            now[i].label = lab;
            run_add(&ws->blob[lab], now[i].x0, now[i].x1, y);
            if (border_row || now[i].x0 == roi[0] || (uint32_t)now[i].x1 + 1u == roi[2])
                ws->blob[lab].border = 1;
        }
        nprev = ncur;
        cur ^= 1u;
    }

    /* Blobs: roots that pass the size filter, in label (raster) order. */
    for (i = 1; i <= nlabels; i++) {
        const bc_blob *b;
        bc_blob_info *o;
        uint64_t area_px, rmin2, rmax2, r_eq;
        int64_t mx, my, cxx, cyy, cxy, det, q;
        if (ws->parent[i] != i) continue;
        b = &ws->blob[i];
        if (((uint32_t)pol & (BC_POL_DIM | BC_POL_HOLE)) && !fragments_give_way(ws, b, nprior, pol, inside))
            continue;
        ws->nblobs++;
        area_px = (uint64_t)b->area * BC_ROW_STEP;
        /* r_eq^2 = area / pi, compared as area * 113 vs r^2 * 355 */
        rmin2 = (uint64_t)p->det.min_radius_px * p->det.min_radius_px;
        rmax2 = (uint64_t)p->det.max_radius_px * p->det.max_radius_px;
        if (area_px * 113u < rmin2 * 355u || b->area < 8) {
            ws->nsmall++;
            continue;
        }
        if (area_px * 113u > rmax2 * 355u) {
            ws->nlarge++;
            continue;
        }
        if (ws->nfound >= BC_MAX_SPHERES) {
            ws->ndropped++;
            continue;
        }
        o = &ws->found[ws->nfound];
        bc_memset(o, 0, sizeof *o);
        o->polarity = (uint8_t)pol;
        /* Centroid, Q16: o + s/area. */
        BC_TRY(bc_div_shift(b->sx, (int64_t)b->area, 16, &mx));
        BC_TRY(bc_div_shift(b->sy, (int64_t)b->area, 16, &my));
        o->cx = (bc_q16_t)(mx + (int64_t)b->ox * BC_Q16_ONE);
        o->cy = (bc_q16_t)(my + (int64_t)b->oy * BC_Q16_ONE);
        o->area = (uint32_t)area_px;
        o->px = b->ox;
        o->py = b->oy;
        o->x0 = b->x0;
        o->y0 = b->y0;
        o->x1 = b->x1;
        o->y1 = (uint16_t)(b->y1 + BC_ROW_STEP - 1u < f->height ? b->y1 + BC_ROW_STEP - 1u : f->height - 1u);
        r_eq = bc_isqrt64(area_px * 113u / 355u);
        o->r_eq = (uint16_t)r_eq;
        if (b->border) o->flags |= BC_FLAG_TRUNCATED;
        /* Shape: central second moments, Q8 px^2. A single filled ellipse
         * has area^2 = 16 pi^2 det(cov); two touching equal discs give 0.8. */
        BC_TRY(bc_div_shift(b->sxx, (int64_t)b->area, 8, &cxx));
        BC_TRY(bc_div_shift(b->syy, (int64_t)b->area, 8, &cyy));
        BC_TRY(bc_div_shift(b->sxy, (int64_t)b->area, 8, &cxy));
        {
            int64_t t2;
            BC_TRY(bc_mulshr(mx, mx, 24, &t2));
            cxx -= t2;
            BC_TRY(bc_mulshr(my, my, 24, &t2));
            cyy -= t2;
            BC_TRY(bc_mulshr(mx, my, 24, &t2));
            cxy -= t2;
        }
        /* Rows are BC_ROW_STEP apart: add the within-band variance h^2/12. */
        cyy += (int64_t)(BC_ROW_STEP * BC_ROW_STEP - 1u) * 256 / 12;
        det = cxx * cyy - cxy * cxy; /* Q16 px^4, < 2^62 for r <= 1000 */
        /* Elongation beyond one sphere's image at this place in the field
         * (elong_limit_q8: an axis ratio of 2 without a camera) is not one
         * sphere: tr^2 / det in Q8 (tr^2 < 2^54; a ratio of 2^54 or more is
         * refused by bc_div_shift, and is merged too). */
        if (det <= 0 || bc_div_shift((cxx + cyy) * (cxx + cyy), det, 8, &q) != BC_OK ||
            q > elong_limit_q8(p, o->cx, o->cy)) {
            o->flags |= BC_FLAG_MERGED;
        } else {
            /* ratio = area^2 / (16 pi^2 det), Q10. det is Q16 px^4 (< 2^52
             * for r <= 1000 px); 16 pi^2 = 157.914 is 161704 in Q10, so den
             * = 16 pi^2 det in Q16 is < 2^60. num = area^2 < 2^44. */
            int64_t num = (int64_t)area_px * (int64_t)area_px;
            int64_t den;
            BC_TRY(bc_mulshr(det, 161704, 10, &den));
            if (den <= 0 || bc_div_shift(num, den, 26, &q) < 0) q = 0;
            if (q < 922) {
                o->flags |= BC_FLAG_MERGED;
                o->merged_by_area = 1;
            }
            if (q < 973) o->container = 1; /* under 0.95: a panel, a card, a hollow outline */
        }
        if ((o->flags & BC_FLAG_MERGED) && !o->merged_by_area) o->container = 1; /* elongated */
        if (r_eq < BC_HOLE_MIN_R || ((uint32_t)pol & (BC_POL_DIM | BC_POL_HOLE))) o->container = 0;
        if (o->container && cxx > 0 && cyy > 0) {
            /* ... and its box is not an ellipse's: a filled ellipse spans 4 sigma along x and along y at any
             * orientation, holes in it (a large sphere's reflections, glints) change that by a few percent;
             * an upright rectangle spans 3.46 sigma, one at 45 degrees 4.9. (w / 4 sigma)^2 in Q8 is
             * 4096 w^2 / cxx (cxx Q8 px^2; w^2 < 2^26, the product < 2^38); 0.85-1.18 is an ellipse's. */
            const int64_t w = (int64_t)o->x1 - o->x0 + 1, h = (int64_t)o->y1 - o->y0 + 1;
            const int64_t rx = w * w * 4096 / cxx, ry = h * h * 4096 / cyy;
            if (rx >= 218 && rx <= 302 && ry >= 218 && ry <= 302) o->container = 0;
        }
        {
            uint32_t nr = (uint32_t)(r_eq * 25u / 4u); /* ~1 ray per px of outline */
            if (nr < 32u) nr = 32u;
            if (nr > BC_MAX_EDGE_POINTS) nr = BC_MAX_EDGE_POINTS;
            o->nrays = (uint16_t)nr;
        }
        ws->nfound++;
    }
    return BC_OK;
}

/* A blob inside a sphere's blob (one of at least BC_HOLE_MIN_R px that is no container: its box an
 * ellipse's) is the sphere's reflection, glint or print, no sphere: of the other polarity, found where the
 * sphere covers whole tiles and the other side's tiles take its level for their background; of the sphere's
 * own, the inside of a ring on it (a ring light's highlight, a printed O) that the ring parts from the rest.
 * It gives way (gone). Inside: its centroid nearer the sphere's than the difference of their radii r_eq (Q16
 * differences < 2^30, squares >> 8 of values >> 4: < 2^52). A concentric hole the hole pass did not keep
 * (gone 2) still takes what lies inside it. */
static void inside_spheres(bc_workspace *ws)
{
    uint32_t j, k;
    for (j = 0; j < ws->nfound; j++) {
        const bc_blob_info *o = &ws->found[j];
        if ((o->container && o->gone != 2u) || o->gone == 1u || o->r_eq < BC_HOLE_MIN_R) continue;
        for (k = 0; k < ws->nfound; k++) {
            bc_blob_info *q = &ws->found[k];
            int64_t dx, dy, dr;
            if (k == j || q->gone || q->r_eq >= o->r_eq) continue;
            dx = ((int64_t)q->cx - o->cx) >> 4;
            dy = ((int64_t)q->cy - o->cy) >> 4;
            dr = ((int64_t)o->r_eq - q->r_eq) << 12;
            if (dx * dx + dy * dy < dr * dr) q->gone = 1;
        }
    }
}

/* Whether the ground about hole h is its container's alone: 16 points on a circle BC_HOLE_GAP px beyond the
 * hole's radius, each the mean of its 3 x 3 pixels (noise sigma / 3), spread by no more than K sigma of the
 * frame's noise. Another edge there (a panel's, a seam between two panels, another object) is in the
 * hole's edge windows and pulls its outline (0.02-0.04 px at 4-6 px). Points off the frame count as such an
 * edge. Directions: cos and sin of k 22.5 degrees, Q8; positions Q16 (< 2^30). */
static int hole_ground_even(const bc_frame *f, const bc_workspace *ws, const bc_blob_info *h)
{
    static const int16_t c8[16] = {256,  237,  181,  98,  0, -98, -181, -237,
                                   -256, -237, -181, -98, 0, 98,  181,  237};
    const int64_t r = ((int64_t)h->r_eq + BC_HOLE_GAP) * BC_Q16_ONE;
    const uint64_t noise = ((uint64_t)ws->noise_q8 << ((uint32_t)f->bits - 8u)) >> 8; /* frame DN */
    int32_t lo = 0x7FFFFFFF, hi = -1;
    uint32_t k;
    for (k = 0; k < 16u; k++) {
        const int32_t v = bc_level3(f, h->cx + r * c8[k] / 256, h->cy + r * c8[(k + 12u) % 16u] / 256);
        if (v < 0) return 0;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
    }
    return (uint64_t)(hi - lo) <= (uint64_t)BC_NOISE_K * (noise ? noise : 1u);
}

/* The hole pass: in each container (bc_blob_info.container) found so far, objects of the other polarity
 * on the container's own threshold (bc_hole_threshold): a dark sphere in front of a bright panel stands out
 * of the panel, not of the frame's background beside it, which the other polarity's thresholds keep to. A
 * hole whose centroid is within an eighth of its container's radius of the container's centroid, and whose
 * radius is over a third of the container's, is not kept: the lit centre of a dark sphere whose outline is
 * hollow (bc_hollow_is_one judges that one), a washer's hole; a sphere in front of the middle of a light box
 * is kept. (A hollow outline whose hole is a third of its radius or less spans 4 sigma like a filled
 * ellipse and is no container.) With the polarity set, only holes of that polarity are searched. */
static int hole_pass(const bc_frame *f, const bc_params *p, bc_workspace *ws)
{
    const uint32_t n0 = ws->nfound, full = f->bits == 8 ? 255u : 65535u;
    uint32_t j;
    for (j = 0; j < n0; j++) {
        const bc_blob_info *o = &ws->found[j];
        uint32_t box[4], thr, k, n1 = ws->nfound, pol;
        pol = (uint32_t)BC_POL_OTHER(BC_POL_OF(o->polarity));
        if (!o->container || o->gone || (p->det.polarity != BC_POL_AUTO && pol != p->det.polarity)) continue;
        if (!bc_hole_threshold(f, ws, o, &thr)) continue;
        box[0] = o->x0;
        box[1] = o->y0;
        box[2] = (uint32_t)o->x1 + 1u;
        box[3] = (uint32_t)o->y1 + 1u;
        BC_TRY(label_pass(f, p, ws, box, (int)(pol | BC_POL_HOLE), NULL, pol == BC_POL_BRIGHT ? 0u : full,
                          pol == BC_POL_BRIGHT ? thr : full - thr - 1u, j + 1u));
        for (k = n1; k < ws->nfound; k++) {
            bc_blob_info *h = &ws->found[k];
            const int64_t dx = (int64_t)h->cx - o->cx, dy = (int64_t)h->cy - o->cy;
            const uint64_t r8 = (uint64_t)o->r_eq * BC_Q16_ONE / 8u;
            if (bc_abs64(dx) < r8 && bc_abs64(dy) < r8 && 3u * h->r_eq > o->r_eq)
                h->gone = 2; /* concentric: not kept, but what lies inside it goes too (inside_spheres) */
            h->thr = thr;
            /* within BC_HOLE_GAP px of its container's box (a panel's edge), or another edge about it
             * (hole_ground_even): that edge is in the hole's edge windows and pulls its outline
             * (0.02-0.024 px at 5-6 px): merged, not trusted (bc_measure_sphere) */
            if (h->x0 < (uint32_t)o->x0 + BC_HOLE_GAP || (uint32_t)h->x1 + BC_HOLE_GAP > o->x1 ||
                h->y0 < (uint32_t)o->y0 + BC_HOLE_GAP || (uint32_t)h->y1 + BC_HOLE_GAP > o->y1 ||
                !hole_ground_even(f, ws, h))
                h->near_edge = 1;
        }
    }
    return BC_OK;
}

/* The dim pass: the frame's polarity again on the dim thresholds (tile_thr3);
 * label_pass keeps only the blobs that meet no box of an object found before
 * (the dim objects), with BC_POL_DIM in their polarity. */
static int dim_pass(const bc_frame *f, const bc_params *p, bc_workspace *ws, const uint32_t roi[4])
{
    return label_pass(f, p, ws, roi, (int)(ws->polarity | BC_POL_DIM), ws->tile_thr3,
                      ws->polarity == BC_POL_BRIGHT ? 0u : (f->bits == 8 ? 255u : 65535u), 0u, 0u);
}

int bc_find_blobs(const bc_frame *f, const bc_params *p, bc_workspace *ws)
{
    uint32_t roi[4], xm = 0, tt = 0;
    int go;

    BC_TRY(bc_frame_check(f));
    BC_TRY(bc_params_check(p));
    bc_roi_of(f, p, roi);
    ws->nfound = ws->nblobs = ws->ndropped = ws->nsmall = ws->nlarge = ws->disc_tries = 0;
    ws->label_overflow = ws->flat = ws->other = ws->dim = 0;
    go = bc_set_thresholds(f, p, ws, roi, &xm, &tt);
    if (go <= 0) return go; /* an error, or nothing can be foreground */
    BC_TRY(label_pass(f, p, ws, roi, ws->polarity, ws->local ? ws->tile_thr : NULL, xm, tt, 0u));
    if (ws->other)
        BC_TRY(label_pass(f, p, ws, roi, BC_POL_OTHER(ws->polarity), ws->tile_thr2,
                          ws->polarity == BC_POL_BRIGHT ? (f->bits == 8 ? 255u : 65535u) : 0u, 0u, 0u));
    inside_spheres(ws);
    if (!p->det.threshold) BC_TRY(hole_pass(f, p, ws));
    if (bc_dim_thresholds(f, ws, roi)) BC_TRY(dim_pass(f, p, ws, roi));
    inside_spheres(ws); /* again: the holes' and the dim spheres' insides */
    {
        uint32_t j, k = 0;
        for (j = 0; j < ws->nfound; j++) /* the fragments that gave way (fragments_give_way) */
            if (!ws->found[j].gone) ws->found[k++] = ws->found[j];
        ws->nfound = k;
    }
    return BC_OK;
}
