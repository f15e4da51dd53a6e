/*
 * The per-frame job: blobs -> rays -> outline -> ellipse -> correction.
 */
#include <string.h>

#include "ballcal/bc_core.h"

#define POOR_FIT_Q16 (BC_Q16_ONE / 4) /* 0.25 px */
#define FEW_POINTS 16u
#define FULL_ARC_DEG 300u

/* 5-degree bin (0..71) of the direction (dx, dy), by octant symmetry and
 * tan(5 k deg) in Q16: no division, no arctangent. */
static uint32_t arc_bin(int64_t dx, int64_t dy)
{
    static const uint32_t tan5_q16[9] = {5734, 11556, 17560, 23853, 30560, 37837, 45889, 54991, 65536};
    uint64_t ax = bc_abs64(dx), ay = bc_abs64(dy), a = ax < ay ? ax : ay, b = ax < ay ? ay : ax;
    uint32_t j = 0;
    int q = dy >= 0 ? (dx >= 0 ? 0 : 1) : (dx < 0 ? 2 : 3);
    if (b == 0) return 0;
    while (j < 8 && (a << 16) >= (uint64_t)tan5_q16[j] * b) j++;
    if (ax >= ay) {
        static const uint32_t base[4] = {0, 35, 36, 71};
        return q == 0 || q == 2 ? base[q] + j : base[q] - j;
    } else {
        static const uint32_t base[4] = {17, 18, 53, 54};
        return q == 0 || q == 2 ? base[q] - j : base[q] + j;
    }
}

/* Angular coverage of the inliers around the fitted centre, degrees: 360
 * minus the largest empty gap, at 5 degree resolution. Point
 * offsets are Q16 px (< 2^30), shifted by 16 before the comparison so that
 * a << 16 < 2^46. */
static uint32_t arc_coverage(const bc_edge_pt *pts, size_t n, bc_q16_t cx, bc_q16_t cy)
{
    uint8_t bins[72];
    size_t i;
    uint32_t c = 0;
    bc_memset(bins, 0, sizeof bins);
    for (i = 0; i < n; i++)
        if (pts[i].inlier) bins[arc_bin((int64_t)pts[i].x - cx, (int64_t)pts[i].y - cy)] = 1;
    /* coverage = 360 degrees minus the largest circular gap of empty bins,
     * so that sparse outlines of small spheres still count as full */
    {
        uint32_t run = 0, best = 0, k;
        for (k = 0; k < 144; k++) {
            if (bins[k % 72])
                run = 0;
            else if (++run > best)
                best = run;
        }
        c = best >= 72 ? 0 : 72 - best;
    }
    return c * 5u;
}

/* Centre of the sphere image by the selected correction. */
static int correct(const bc_params *p, bc_workspace *ws, size_t n, bc_sphere *s)
{
    const bc_camera *cam = &p->cam;
    s->correction = p->correction;
    if (p->correction == BC_CORR_EXACT) {
        /* Undistort the inliers into the normalised plane. */
        int64_t *xs = ws->cone_x, *ys = ws->cone_y;
        size_t i, m = 0;
        int64_t xc, yc, sa, wd[3];
        int64_t ifx, ify;
        /* 1/fx and 1/fy in Q46 (fx >= 16 px: < 2^42), so that a lens
         * without distortion needs no division per point: (u - cx) Q16 *
         * 1/fx Q46 >> 32 is Q30, the product < 2^72 via bc_mulshr. */
        BC_TRY(bc_div_shift(1, cam->fx, 62, &ifx));
        BC_TRY(bc_div_shift(1, cam->fy, 62, &ify));
        for (i = 0; i < n; i++) {
            if (!ws->pts[i].inlier) continue;
            if (bc_camera_has_distortion(cam)) {
                BC_TRY(bc_undistort_q30(cam, ws->pts[i].x, ws->pts[i].y, &xs[m], &ys[m]));
            } else {
                BC_TRY(bc_mulshr((int64_t)ws->pts[i].x - cam->cx, ifx, 32, &xs[m]));
                BC_TRY(bc_mulshr((int64_t)ws->pts[i].y - cam->cy, ify, 32, &ys[m]));
            }
            m++;
        }
        BC_TRY(bc_cone_fit(xs, ys, ws->cone_n, m, &xc, &yc, &sa, wd));
        BC_TRY(bc_distort_q30(cam, xc, yc, &s->u, &s->v));
        {
            int64_t t;
            BC_TRY(bc_mulshr(xc, cam->fx, 30, &t));
            s->u_und = (bc_q16_t)(t + cam->cx);
            BC_TRY(bc_mulshr(yc, cam->fy, 30, &t));
            s->v_und = (bc_q16_t)(t + cam->cy);
        }
        if (p->radius_mm > 0 && sa > 0) {
            int64_t dist, c3;
            int k;
            BC_TRY(bc_div_shift(p->radius_mm, sa, 30, &dist)); /* mm Q16 */
            for (k = 0; k < 3; k++) {
                BC_TRY(bc_mulshr(dist, wd[k], 30, &c3));
                if (c3 > INT32_MAX || c3 < -INT32_MAX) return BC_ERR_OVERFLOW;
                s->center_mm[k] = (bc_q16_t)c3;
            }
            s->has_3d = 1;
        }
        return BC_OK;
    }
    /* none / poly start from the ellipse centre */
    {
        bc_q16_t uu = s->ellipse.cx, vu = s->ellipse.cy;
        int64_t x, y, t;
        if (p->has_camera) {
            BC_TRY(bc_undistort_q30(cam, s->ellipse.cx, s->ellipse.cy, &x, &y));
            BC_TRY(bc_mulshr(x, cam->fx, 30, &t));
            uu = (bc_q16_t)(t + cam->cx);
            BC_TRY(bc_mulshr(y, cam->fy, 30, &t));
            vu = (bc_q16_t)(t + cam->cy);
        }
        if (p->correction == BC_CORR_POLY) BC_TRY(bc_poly_correct(&p->poly, uu, vu, &uu, &vu));
        s->u_und = uu;
        s->v_und = vu;
        if (p->has_camera) {
            BC_TRY(bc_div_shift((int64_t)uu - cam->cx, cam->fx, 30, &x));
            BC_TRY(bc_div_shift((int64_t)vu - cam->cy, cam->fy, 30, &y));
            BC_TRY(bc_distort_q30(cam, x, y, &s->u, &s->v));
        } else {
            s->u = uu;
            s->v = vu;
        }
    }
    return BC_OK;
}

int bc_measure_sphere(const bc_frame *f, const bc_params *p, bc_workspace *ws, const bc_blob_info *b,
                      bc_sphere *s)
{
    size_t n = 0, i, kept;
    uint32_t k, off = 0, sat = 0;
    int32_t gmed, cmed;
    int err = BC_OK, iter;
    uint32_t bits8 = (uint32_t)f->bits - 8u;

    bc_memset(s, 0, sizeof *s);
    s->flags = b->flags;
    s->area_px = b->area;
    s->rays = b->nrays;
    s->u = s->u_und = s->ellipse.cx = b->cx;
    s->v = s->v_und = s->ellipse.cy = b->cy;
    bc_ray_dirs(ws, b->nrays);
    for (k = 0; k < b->nrays && n < BC_MAX_EDGE_POINTS; k++) {
        bc_ray r;
        int e = bc_ray_setup(f, ws, b, k, &r);
        if (e == BC_ERR_BOUNDS) {
            off++;
            continue;
        }
        if (e) continue;
        if (bc_ray_edge(f, &r, ws->polarity, ws->profile, &ws->pts[n]) == BC_OK) n++;
    }
    if (off) s->flags |= BC_FLAG_TRUNCATED;
    if (n < 5) {
        s->flags |= BC_FLAG_FEW_POINTS | BC_FLAG_NO_CENTER;
        return BC_OK;
    }
    /* Weak edges (occluders, shadows): gradient below 40% of the median. */
    for (i = 0; i < n; i++) ws->scratch[i] = ws->pts[i].grad;
    gmed = bc_select_i32(ws->scratch, n, n / 2);
    for (i = 0; i < n; i++) {
        ws->scratch[i] = ws->pts[i].contrast;
        if ((int64_t)ws->pts[i].grad * 5 < (int64_t)gmed * 2) ws->pts[i].inlier = 0;
        sat += ws->pts[i].sat;
    }
    cmed = bc_select_i32(ws->scratch, n, n / 2);
    if (cmed < 0) cmed = 0;
    s->contrast = (uint16_t)(((uint32_t)cmed >> 8) >> bits8);
    if (s->contrast < p->det.min_contrast) s->flags |= BC_FLAG_LOW_CONTRAST;
    if ((uint64_t)sat * 4u > n) s->flags |= BC_FLAG_SATURATED;

    /* Fit, reject, refit. */
    for (iter = 0; iter < (int)BC_FIT_PASSES; iter++) {
        err = bc_fit_ellipse(ws->pts, n, &s->ellipse, &s->fit_rms_px, ws->resid);
        if (err) break;
        if (iter == (int)BC_FIT_PASSES - 1) break;
        {
            size_t before = 0;
            for (i = 0; i < n; i++) before += ws->pts[i].inlier;
            kept = bc_reject_outliers(ws->pts, ws->resid, n, ws->scratch);
            if (kept == before) break;
        }
    }
    kept = 0;
    for (i = 0; i < n; i++) kept += ws->pts[i].inlier;
    s->edge_points = (uint16_t)kept;
    s->arc_deg = (uint16_t)arc_coverage(ws->pts, n, err ? b->cx : s->ellipse.cx, err ? b->cy : s->ellipse.cy);
    if (kept < FEW_POINTS) s->flags |= BC_FLAG_FEW_POINTS;
    if (s->arc_deg < FULL_ARC_DEG) s->flags |= BC_FLAG_PARTIAL_ARC;
    if (err) {
        s->flags |= BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT;
        s->ellipse.cx = b->cx;
        s->ellipse.cy = b->cy;
        return BC_OK;
    }
    if (s->fit_rms_px > POOR_FIT_Q16) s->flags |= BC_FLAG_POOR_FIT;
    err = correct(p, ws, n, s);
    if (err) {
        s->flags |= BC_FLAG_NO_CENTER;
        s->u = s->u_und = s->ellipse.cx;
        s->v = s->v_und = s->ellipse.cy;
    }
    return BC_OK;
}

int bc_detect_spheres(const bc_frame *f, const bc_params *p, bc_workspace *ws, bc_result *out)
{
    uint32_t i;
    if (!f || !p || !ws || !out) return BC_ERR_ARG;
    out->count = 0;
    BC_TRY(bc_find_blobs(f, p, ws));
    out->blobs = ws->nblobs;
    out->dropped = ws->ndropped;
    out->threshold = (uint16_t)ws->threshold;
    out->polarity = ws->polarity;
    out->label_overflow = ws->label_overflow;
    for (i = 0; i < ws->nfound; i++) {
        BC_TRY(bc_measure_sphere(f, p, ws, &ws->found[i], &out->s[out->count]));
        out->count++;
    }
    return BC_OK;
}
