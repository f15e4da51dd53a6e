/*
 * The per-frame job: blobs -> rays -> outline -> ellipse -> correction.
 */
#include <string.h>

#include "ballcal/bc_core.h"

#define POOR_FIT_Q16 (BC_Q16_ONE / 4) /* 0.25 px */
#define FEW_POINTS 16u
#define FULL_ARC_DEG 300u
#define SHADE_FLOOR_Q16 459 /* 0.007 */
#define LEVEL_FLOOR_Q16 786 /* 0.012 px */
/* The edge locator's own error per point, 0.01 px (Q16): the subpixel phase
 * bias of bc_ray_edge, correlated along the outline where the edge runs near
 * a pixel axis, so the residual alone understates the centre's scatter on
 * clean frames (docs/accuracy.md, the centre's 1 sigma). */
#define LOCATOR_Q16 655
#define LIT_MEAN_Q16 3277 /* 0.05 */
#define LIT_SIGMA_Q16 655 /* 0.01 px */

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

/* Near-coaxial light (a ring light, a lamp beside the lens): the limb
 * darkening all round (the interior rises inward like sqrt(depth) from the
 * outline) pulls every outline point inwards by delta, symmetric, so the
 * shade harmonic does not see it, but the cone's half-angle comes out small
 * and, through the perspective, the exact centre moves outwards (up to
 * 0.03 px per px of delta at the frame's corners). delta = COAX_K m^2 px from
 * the mean interior rise m = shade_mean (POV-Ray, four lamps 60 mm around the
 * lens and one 40 mm above it, 20-40 % ambient: delta / m^2 = 29-39, flat
 * discs m < 0.004). The inliers move outward by delta in the normalised plane
 * (delta / fx, delta / fy along the direction from their mean) and the cone is
 * fitted again; a move of the centre beyond COAX_FLAG (0.05 px: 15 % of it is
 * the model's spread) flags SHADED. Only for delta >= 1/256 px (m >= 0.011).
 * Scaling: m <= 4 (Q16, 2^18), m^2 Q32 < 2^37, x COAX_K < 2^43; delta is capped
 * at 4 px (Q16 2^18); delta x 1/f (Q46, < 2^42) >> 32 is Q30 via bc_mulshr;
 * offsets from the mean are Q30 (< 2^31: |x| <= 1.5), squares < 2^62. */
#define COAX_K 32
#define COAX_FLAG_Q16 3277 /* 0.05 px */
static int coaxial(const bc_camera *cam, bc_sphere *s, int64_t ifx, int64_t ify, bc_workspace *ws, size_t m,
                   int64_t *xc, int64_t *yc, int64_t *sa, int64_t wd[3])
{
    int64_t *xs = ws->cone_x, *ys = ws->cone_y, mx = 0, my = 0, d, dxn, dyn;
    bc_q16_t u0 = s->u, v0 = s->v;
    size_t i;
    if (m == 0 || s->shade_mean <= 0) return BC_OK;
    d = ((int64_t)COAX_K * s->shade_mean * s->shade_mean) >> 16; /* Q16 px */
    if (d < BC_Q16_ONE / 256) return BC_OK;
    if (d > (int64_t)4 * BC_Q16_ONE) d = (int64_t)4 * BC_Q16_ONE;
    BC_TRY(bc_mulshr(d, ifx, 32, &dxn));
    BC_TRY(bc_mulshr(d, ify, 32, &dyn));
    for (i = 0; i < m; i++) {
        mx += xs[i];
        my += ys[i];
    }
    mx /= (int64_t)m;
    my /= (int64_t)m;
    for (i = 0; i < m; i++) {
        int64_t ex = xs[i] - mx, ey = ys[i] - my;
        int64_t r = (int64_t)bc_isqrt64((uint64_t)(ex * ex) + (uint64_t)(ey * ey)); /* Q30 */
        if (r <= 0) continue;
        xs[i] += dxn * ex / r; /* |dxn| <= 2^28 (4 px / 16 px), |ex| < 2^31: < 2^59 */
        ys[i] += dyn * ey / r;
    }
    BC_TRY(bc_cone_fit(xs, ys, ws->cone_n, m, xc, yc, sa, wd));
    BC_TRY(bc_distort_q30(cam, *xc, *yc, &s->u, &s->v));
    {
        int64_t du = (int64_t)s->u - u0, dv = (int64_t)s->v - v0;
        if ((du >> 4) * (du >> 4) + (dv >> 4) * (dv >> 4) >
            ((int64_t)COAX_FLAG_Q16 >> 4) * (COAX_FLAG_Q16 >> 4))
            s->flags |= BC_FLAG_SHADED;
    }
    return BC_OK;
}

/* Centre of the sphere image by the selected correction. */
/* Whether the fitted ellipse's axis ratio can be a sphere's image: a sphere of half-angle alpha whose
 * centre lies at (x, y) on the normalised plane images (undistorted) as an ellipse with
 * (a/b)^2 = (1 - sin^2 alpha) / (cos^2 theta - sin^2 alpha), cos^2 theta = 1 / (1 + x^2 + y^2): the
 * outline's ratio may exceed that by 25 % (lens distortion changes it by up to ~15 % at a wide lens's
 * corner, the fit's noise by a few %), no more: an elongated blob or a streak is not a sphere, however
 * well an ellipse fits it. Q30 inputs (|x|, |y| < 2^3 from the cone fit's bound); a, b Q16 < 2^26, so
 * a^2, b^2 < 2^52 and the products below stay under 2^58. Returns 1 when it can (or cannot be judged). */
static int sphere_aspect(const bc_sphere *s, int64_t xc, int64_t yc, int64_t sa)
{
    int64_t r2, c2, s2, num, den, a2, b2, l, r;
    if (bc_mulshr(xc, xc, 30, &r2) || bc_mulshr(yc, yc, 30, &l) || bc_mulshr(sa, sa, 30, &s2)) return 1;
    r2 += l;
    if (bc_div_shift((int64_t)1 << 30, ((int64_t)1 << 30) + r2, 30, &c2)) return 1; /* cos^2 theta, Q30 */
    num = ((int64_t)1 << 30) - s2;
    den = c2 - s2;
    if (den <= 0 || num <= 0) return 1;
    a2 = (int64_t)s->ellipse.a * s->ellipse.a;
    b2 = (int64_t)s->ellipse.b * s->ellipse.b;
    if (bc_mulshr(a2, den, 30, &l) || bc_mulshr(b2, num, 30, &r)) return 1;
    return l * 16 <= r * 25; /* (a/b)^2 <= 1.25^2 (1 - s^2) / (c^2 - s^2) */
}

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
        if (!sphere_aspect(s, xc, yc, sa)) s->flags |= BC_FLAG_MODEL_MISMATCH;
        BC_TRY(bc_distort_q30(cam, xc, yc, &s->u, &s->v));
        BC_TRY(coaxial(cam, s, ifx, ify, ws, m, &xc, &yc, &sa, wd));
        {
            int64_t t;
            BC_TRY(bc_mulshr(xc, cam->fx, 30, &t));
            s->u_und = (bc_q16_t)(t + cam->cx);
            BC_TRY(bc_mulshr(yc, cam->fy, 30, &t));
            s->v_und = (bc_q16_t)(t + cam->cy);
        }
        if (p->radius_mm > 0 && sa > 0) {
            /* The 3D centre in Q16 mm reaches 32.7 m: a sphere farther away has no 3D centre (has_3d 0),
             * and its image centre, computed above, stands (it used to be lost: flagged no_center). */
            int64_t dist = 0, c3[3] = {0, 0, 0};
            int k, ok = bc_div_shift(p->radius_mm, sa, 30, &dist) == BC_OK; /* mm Q16 */
            for (k = 0; ok && k < 3; k++)
                ok = bc_mulshr(dist, wd[k], 30, &c3[k]) == BC_OK && c3[k] <= INT32_MAX && c3[k] >= -INT32_MAX;
            if (ok) {
                for (k = 0; k < 3; k++) s->center_mm[k] = (bc_q16_t)c3[k];
                s->has_3d = 1;
            }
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
        if (p->correction == BC_CORR_NONE) {
            s->u = s->ellipse.cx; /* exactly: the round trip through the lens is 1-2 LSB off */
            s->v = s->ellipse.cy;
        } else if (p->has_camera) {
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

/* Outline points of nrays rays: inward from the blob's box (bc_ray_setup),
 * or outward from a disc's seed when d is given (bc_ray_setup_out). Rays
 * that leave the frame are counted in *off. */
static size_t collect(const bc_frame *f, bc_workspace *ws, const bc_blob_info *b, const bc_disc *d,
                      uint32_t nrays, uint32_t *off)
{
    size_t n = 0;
    uint32_t k;
    bc_ray_dirs(ws, nrays);
    for (k = 0; k < nrays && n < BC_MAX_EDGE_POINTS; k++) {
        bc_ray r;
        int e = d ? bc_ray_setup_out(f, ws, d, k, nrays, &r) : bc_ray_setup(f, ws, b, k, &r);
        if (e == BC_ERR_BOUNDS) {
            (*off)++;
            continue;
        }
        if (e) continue;
        if (bc_ray_edge(f, &r, BC_POL_OF(b->polarity) ? BC_POL_OF(b->polarity) : ws->polarity, ws->profile,
                        &ws->pts[n]) == BC_OK)
            n++;
    }
    return n;
}

/* Gates the outline points of a disc: all are taken again, then those outside
 * [0.7, 1.4] times the median distance from (cx, cy) (a ray that grazes a
 * stem crosses farther out) or below 3/4 of the median contrast (beside a
 * stem the outside plateau holds the stem's grey) are left out. */
static void gate_disc(bc_workspace *ws, size_t n, bc_q16_t cx, bc_q16_t cy)
{
    size_t i;
    int64_t med;
    if (n == 0) return;
    for (i = 0; i < n; i++) {
        /* offsets in Q4 px: a crossing is at most 2 r + 2 cells + 8 <= 2136 px
         * from the seed, so the Q8 square is < 2^31 */
        int64_t dx = ((int64_t)ws->pts[i].x - cx) / 4096, dy = ((int64_t)ws->pts[i].y - cy) / 4096;
        int64_t q = dx * dx + dy * dy;
        ws->scratch[i] = (int32_t)(q > INT32_MAX ? INT32_MAX : q);
        ws->resid[i] = ws->scratch[i];
        ws->pts[i].inlier = 1;
    }
    med = bc_select_i32(ws->scratch, n, n / 2);
    for (i = 0; i < n; i++) /* 0.7^2 = 0.49, 1.4^2 = 1.96 */
        if ((int64_t)ws->resid[i] * 100 < med * 49 || (int64_t)ws->resid[i] * 100 > med * 196)
            ws->pts[i].inlier = 0;
    for (i = 0; i < n; i++) ws->scratch[i] = ws->pts[i].contrast;
    med = bc_select_i32(ws->scratch, n, n / 2);
    for (i = 0; i < n; i++)
        if ((int64_t)ws->pts[i].contrast * 4 < med * 3) ws->pts[i].inlier = 0;
}

/* Shading: the first harmonic of slope / contrast around the outline.
 * r_i = slope_i / contrast_i in Q16, clamped to +-4 (|r| <= 2^18); the ray
 * directions are Q30, so r c is Q46 (< 2^48) and sums over <= 1024 points
 * stay < 2^58; c^2 sums are Q60 >> 30 (Q30, < 2^41). The harmonic terms
 * a = sum (r - mean) c / sum c^2 come out in Q16. Their 1 sigma is the
 * scatter of r over sqrt(sum c^2). SHADED when the harmonic exceeds both
 * 3 sigma and 0.007: flat discs on the POV-Ray scenes stay below 0.0045 (a
 * silhouette in a steep background gradient reached 0.0062), a
 * lamp 10-30 degrees off the view rays gives 0.008-0.04 and shifts the
 * centre by 4-9 px per unit of it (docs/accuracy.md, "Shading"). */
static void shading(bc_workspace *ws, size_t n, bc_sphere *s)
{
    int64_t sr = 0, sf = 0, src = 0, srs = 0, scc = 0, sss = 0, sc = 0, ss = 0, m;
    uint64_t var = 0;
    size_t i, k = 0;
    for (i = 0; i < n; i++) {
        int64_t r, fr, c, sn;
        if (!ws->pts[i].inlier || ws->pts[i].contrast <= 0) continue;
        r = ((int64_t)ws->pts[i].slope * BC_Q16_ONE) / ws->pts[i].contrast;
        if (r > (int64_t)4 * BC_Q16_ONE) r = (int64_t)4 * BC_Q16_ONE;
        if (r < (int64_t)-4 * BC_Q16_ONE) r = (int64_t)-4 * BC_Q16_ONE;
        fr = ((int64_t)ws->pts[i].fall * BC_Q16_ONE) / ws->pts[i].contrast;
        if (fr > (int64_t)4 * BC_Q16_ONE) fr = (int64_t)4 * BC_Q16_ONE;
        if (fr < (int64_t)-4 * BC_Q16_ONE) fr = (int64_t)-4 * BC_Q16_ONE;
        sf += fr;
        ws->scratch[k++] = (int32_t)r;
        c = ws->dir_c[ws->pts[i].ray];
        sn = ws->dir_s[ws->pts[i].ray];
        sr += r;
        src += r * c;
        srs += r * sn;
        scc += (c * c) >> 30;
        sss += (sn * sn) >> 30;
        sc += c;
        ss += sn;
    }
    if (k < 8 || scc <= 0 || sss <= 0) return;
    m = sr / (int64_t)k;
    /* The mean rise beyond the mean fall: a blurred flat edge rises inside as
     * it falls outside (a 1.8 px blur: 0.09 of the contrast each), which is
     * not limb darkening (coaxial() read it as 0.24 px of it and moved a wide
     * lens's centre 0.05 px). |m - mean fall| <= 8 in Q16. */
    s->shade_mean = (bc_q16_t)(m - sf / (int64_t)k);
    /* sum (r - m) c = src - m sc (Q46); divide by scc (Q30) -> Q16 */
    s->shade[0] = (bc_q16_t)((src - m * sc) / scc);
    s->shade[1] = (bc_q16_t)((srs - m * ss) / sss);
    for (i = 0; i < k; i++) {
        int64_t d = (int64_t)ws->scratch[i] - m; /* |d| < 2^19 */
        var += (uint64_t)(d * d);                /* < 2^38 each, 2^48 in all */
    }
    var /= k;
    {
        /* sigma of a term: sqrt(var / scc_units), scc in Q30 -> points */
        uint64_t pts_eq = (uint64_t)(scc >> 30) + 1u;
        int64_t sig = (int64_t)bc_isqrt64(var / pts_eq), h2, lim;
        s->shade_noise = (bc_q16_t)sig;
        h2 = (int64_t)s->shade[0] * s->shade[0] + (int64_t)s->shade[1] * s->shade[1];
        lim = 3 * sig > SHADE_FLOOR_Q16 ? 3 * sig : SHADE_FLOOR_Q16;
        if (h2 > lim * lim) s->flags |= BC_FLAG_SHADED;
    }
}

/* Levels: the first harmonic of the edge's 80 %-20 % width around the
 * outline. A blurred step between flat plateaus has one width all round
 * whatever the blur; a lamp steepens the inside of the edge on its side,
 * where the 50 % crossing moves inwards, so the outlines at 80 % and 20 %
 * of the contrast are no longer concentric. This sees what the slope
 * harmonic loses under blur (its 2-6 px window is then the blur's own
 * rise): Lambert spheres lit 34 degrees off, blur 0.7-2.5 px, centres
 * 0.012-0.066 px off, give 0.013-0.044 px of it.
 * - The width is made radial with the point's own direction from the
 *   ellipse centre (times the larger of |dx|, |dy| over |d|), not its
 *   ray's: the sampled row passes up to half a pixel from where the ray
 *   meets the outline, which turns the edge by 0.5 / r rad and left
 *   0.005-0.015 px of harmonic on flat discs of r 16-80 px.
 * - A background's gradient raises the outer plateau (read 4-6 px out)
 *   above the edge's own level on its uphill side, which narrows or widens
 *   the edge there (a vignetted backlight, 0.09 DN/px on 210 DN of
 *   contrast: 0.012 px of harmonic, 0.3 DN/px: 0.024). The gradient comes
 *   from a plane through the outer plateaus and each width loses its share
 *   (bc_edge_pt.ramp): 0.007 and 0.004 px left.
 * - The harmonic comes from the differences of opposite rays (k and
 *   k + rays / 2), which cancel every even pattern exactly (the width
 *   changes four-fold with the ray's angle to the sampled axis, 0.17 px for
 *   a sharp edge, as the smoothing is along the axis); an odd ray count
 *   leaves one ray unpaired.
 * - What the pixel grid leaves on flat discs is partly coherent, so the
 *   scatter understates it: noise-free flat discs give 0.002-0.010 px at
 *   r >= 16 px (0.027 at 8 px, where the 1 sigma is 0.013), POV-Ray's flat
 *   and backlit spheres up to 0.011 px at 4.7 sigma. SHADED beyond 4 sigma
 *   and LEVEL_FLOOR (docs/accuracy.md, "Shading under blur").
 * wr (ws->resid, free once the outline is fitted) is indexed by ray.
 * Scaling: widths <= 14 px (Q16 < 2^20), differences < 2^21, times Q30
 * directions < 2^51, sums over <= 512 pairs < 2^60; squared residuals
 * < 2^44, sums < 2^53; the point's offset from the centre < 2^27 (Q16),
 * its square < 2^54. */
/* The background's gradient near the outline, DN/px Q8 (g[0] along x,
 * g[1] along y): a plane through the outer plateaus (bc_edge_pt.lout) of
 * the points with levels; its lever is the sphere's diameter, so a blur's
 * tail in the plateaus, larger where a lamp raises the contrast, hardly
 * moves it. Offsets from the mean point Q4 (< 2^15), levels Q8 (< 2^24):
 * products < 2^39, sums < 2^49; squares < 2^30, sums < 2^40. 0: fewer than
 * 8 points. */
static int bg_gradient(const bc_workspace *ws, size_t n, int64_t g[2])
{
    int64_t mx = 0, my = 0, sxl = 0, syl = 0, sxx = 0, syy = 0, cnt = 0;
    size_t i;
    g[0] = g[1] = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier && ws->pts[i].lv_in > 0) {
            mx += ws->pts[i].x;
            my += ws->pts[i].y;
            cnt++;
        }
    if (cnt < 8) return 0;
    mx /= cnt;
    my /= cnt;
    for (i = 0; i < n; i++) {
        const bc_edge_pt *e = &ws->pts[i];
        int64_t xo, yo;
        if (!e->inlier || e->lv_in <= 0) continue;
        xo = ((int64_t)e->x - mx) / 4096;
        yo = ((int64_t)e->y - my) / 4096;
        sxl += xo * e->lout;
        syl += yo * e->lout;
        sxx += xo * xo;
        syy += yo * yo;
    }
    if (sxx > 0) g[0] = sxl * 16 / sxx;
    if (syy > 0) g[1] = syl * 16 / syy;
    return 1;
}

/* Each ray's radial 80 %-20 % width into wr[0 .. nr), Q16 px, -1 where it
 * has none: lv_in + lv_out less what the gradient g along the sampled axis
 * makes of it (|ramp| < 2^28 Q16 px per DN/px, |g| < 2^24 Q8: < 2^52),
 * times the larger of |dx|, |dy| over |d| of the point from the ellipse
 * centre (the offset < 2^27 Q16, its square < 2^54). */
static void level_widths(const bc_workspace *ws, size_t n, const bc_sphere *s, const int64_t g[2], int32_t *wr,
                         uint32_t nr)
{
    size_t i;
    uint32_t k;
    for (k = 0; k < nr; k++) wr[k] = -1;
    for (i = 0; i < n; i++) {
        const bc_edge_pt *e = &ws->pts[i];
        int64_t dx, dy, d, w, c, sn;
        int horiz;
        if (!e->inlier || e->lv_in <= 0 || e->ray >= nr) continue;
        c = ws->dir_c[e->ray];
        sn = ws->dir_s[e->ray];
        horiz = (c < 0 ? -c : c) >= (sn < 0 ? -sn : sn);
        w = (int64_t)e->lv_in + e->lv_out -
            (((int64_t)e->ramp * (((horiz ? c : sn) >= 0 ? 1 : -1) * g[horiz ? 0 : 1])) >> 8);
        dx = (int64_t)e->x - s->ellipse.cx;
        dy = (int64_t)e->y - s->ellipse.cy;
        dx = dx < 0 ? -dx : dx;
        dy = dy < 0 ? -dy : dy;
        d = (int64_t)bc_isqrt64((uint64_t)(dx * dx) + (uint64_t)(dy * dy));
        if (d <= 0) continue;
        if (w < 0) w = 0;
        wr[e->ray] = (int32_t)(w * (dx > dy ? dx : dy) / d);
    }
}

/* cos 3t and sin 3t from a Q30 direction (4c^3 - 3c, 3s - 4s^3), Q30. */
static void triple(int64_t c, int64_t sn, int64_t *c3, int64_t *s3)
{
    *c3 = 4 * ((((c * c) >> 30) * c) >> 30) - 3 * c;
    *s3 = 3 * sn - 4 * ((((sn * sn) >> 30) * sn) >> 30);
}

/* The variance of one pair's residual d_k = wr[k] - wr[k + half] - 2 (a cos
 * + b sin), Q32 px^2, after the third harmonic (a lamp's width pattern has
 * one; these differences hold only odd harmonics), times the AR(1) factor
 * (1 + rho) / (1 - rho) of their lag-1 correlation from one pair to the
 * next (neighbouring rays share pixels and the smoothing, so the harmonic
 * has fewer independent points than pairs), capped at 16. Residuals
 * < 2^22 (Q16), squares and products < 2^44, sums < 2^53; rho Q16; the
 * result < 2^44 x 2^17. */
static uint64_t level_var(const bc_workspace *ws, const int32_t *wr, uint32_t half, int64_t a, int64_t b, uint32_t np)
{
    int64_t s3c = 0, s3s = 0, q3c = 0, q3s = 0, a3, b3, prev = 0, lag = 0, rho;
    uint64_t var = 0;
    uint32_t k;
    int have = 0;
    for (k = 0; k < half; k++) {
        int64_t d, c3, s3;
        if (wr[k] < 0 || wr[k + half] < 0) continue;
        triple(ws->dir_c[k], ws->dir_s[k], &c3, &s3);
        d = (int64_t)wr[k] - wr[k + half] - ((2 * (a * ws->dir_c[k] + b * ws->dir_s[k])) >> 30);
        s3c += d * c3;
        s3s += d * s3;
        q3c += (c3 * c3) >> 30;
        q3s += (s3 * s3) >> 30;
    }
    a3 = q3c > 0 ? s3c / q3c : 0;
    b3 = q3s > 0 ? s3s / q3s : 0;
    for (k = 0; k < half; k++) {
        int64_t d, c3, s3;
        if (wr[k] < 0 || wr[k + half] < 0) {
            have = 0;
            continue;
        }
        triple(ws->dir_c[k], ws->dir_s[k], &c3, &s3);
        d = (int64_t)wr[k] - wr[k + half] - ((2 * (a * ws->dir_c[k] + b * ws->dir_s[k])) >> 30) -
            ((a3 * c3 + b3 * s3) >> 30);
        var += (uint64_t)(d * d);
        if (have) lag += d * prev;
        prev = d;
        have = 1;
    }
    rho = var ? lag * BC_Q16_ONE / (int64_t)var : 0;
    if (rho < 0) rho = 0;
    if (rho > BC_Q16_ONE * 15 / 17) rho = BC_Q16_ONE * 15 / 17; /* (1 + rho) / (1 - rho) <= 16 */
    var /= np;
    return var * (uint64_t)(BC_Q16_ONE + rho) / (uint64_t)(BC_Q16_ONE - rho);
}

static void levels(bc_workspace *ws, size_t n, bc_sphere *s)
{
    int32_t *wr = ws->resid; /* radial width per ray */
    uint32_t nr = s->rays, half = nr / 2u, k, np = 0;
    int64_t sdc = 0, sds = 0, scc = 0, sss = 0, a, b, g[2], sig, lim;
    if (nr < 16u || nr > BC_MAX_EDGE_POINTS || !bg_gradient(ws, n, g)) return;
    level_widths(ws, n, s, g, wr, nr);
    for (k = 0; k < half; k++) {
        int64_t d, c = ws->dir_c[k], sn = ws->dir_s[k];
        if (wr[k] < 0 || wr[k + half] < 0) continue;
        d = (int64_t)wr[k] - wr[k + half];
        sdc += d * c;
        sds += d * sn;
        scc += (c * c) >> 30;
        sss += (sn * sn) >> 30;
        np++;
    }
    if (np < 8u || scc <= 0 || sss <= 0) return;
    a = sdc / (2 * scc);
    b = sds / (2 * sss);
    s->level_shift[0] = (bc_q16_t)a;
    s->level_shift[1] = (bc_q16_t)b;
    /* a term's 1 sigma: sqrt(var / (4 sum c^2)), sum c^2 in points */
    sig = (int64_t)bc_isqrt64(level_var(ws, wr, half, a, b, np) / (4u * ((uint64_t)(scc >> 30) + 1u)));
    s->level_noise = (bc_q16_t)sig;
    lim = 4 * sig > LEVEL_FLOOR_Q16 ? 4 * sig : LEVEL_FLOOR_Q16;
    if (a * a + b * b > lim * lim) s->flags |= BC_FLAG_SHADED;
}

/* Self-check: the outline RMS that noise explains. A crossing on the smoothed
 * profile moves by 0.72 sigma / slope (smoothing weights and plateau means,
 * docs/core.md), slope = grad / 512 DN/px (grad is DN Q8 per 2 px); sigma =
 * 1.048 x the median adjacent-pixel difference outside. pred = 0.72 * 1.048
 * * 512 * med(dn) / med(grad) = 386 med(dn) / med(grad) px, Q16: dn < 2^16,
 * so 386 dn 2^16 < 2^41. MODEL_MISMATCH beyond 3 pred + 0.03 px: blur, an
 * unmodelled edge (shading, an occluder's shadow, a non-sphere). */
static void self_check(bc_workspace *ws, size_t n, bc_sphere *s)
{
    size_t i, k = 0;
    int32_t mdn, mg;
    int64_t pred;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier) ws->scratch[k++] = ws->pts[i].dn;
    if (k < 5) return;
    mdn = bc_select_i32(ws->scratch, k, k / 2);
    k = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier) ws->scratch[k++] = ws->pts[i].grad;
    mg = bc_select_i32(ws->scratch, k, k / 2);
    if (mg <= 0) return;
    pred = ((int64_t)386 * mdn * BC_Q16_ONE) / mg;
    if (pred > INT32_MAX) pred = INT32_MAX;
    s->fit_pred_px = (bc_q16_t)pred;
    if ((int64_t)s->fit_rms_px > 3 * pred + BC_Q16_ONE * 3 / 100) s->flags |= BC_FLAG_MODEL_MISMATCH;
}

/* The centre's 1 sigma (bc_center_cov): one point's normal scatter is the
 * larger of the fit's residual (RMS over the m inliers, taken to m - 5 degrees
 * of freedom: the ellipse's 5 parameters) and the scatter the pixel noise
 * predicts (fit_pred_px); the ellipse's model (5 parameters) for the none and
 * poly corrections, the cone's (3) for exact. The correction moves the centre
 * by a smooth function of the outline whose derivative is 1 to within the
 * perspective's 1e-3: not propagated. rms is clamped to 256 px (Q16 2^24), so
 * rms^2 m < 2^58. */
static void center_sigma(const bc_params *p, bc_workspace *ws, size_t n, bc_sphere *s)
{
    int64_t m = s->edge_points, rms = s->fit_rms_px > ((int32_t)1 << 24) ? ((int64_t)1 << 24) : s->fit_rms_px;
    int64_t sig = m > 5 ? (int64_t)bc_isqrt64((uint64_t)(rms * rms * m / (m - 5))) : ((int64_t)1 << 24);
    if (sig < s->fit_pred_px) sig = s->fit_pred_px;
    sig = (int64_t)bc_isqrt64((uint64_t)(sig * sig + (int64_t)LOCATOR_Q16 * LOCATOR_Q16)); /* < 2^49 */
    (void)bc_center_cov(ws->pts, n, s->ellipse.cx, s->ellipse.cy, p->correction != BC_CORR_EXACT,
                        (bc_q16_t)sig, s->center_sigma, &s->center_rho);
}

/* The ellipse's extent along (dx, dy) times |(dx, dy)|: its support function
 * h(u) d = sqrt(a^2 (d.e1)^2 + b^2 (d.e2)^2), e1 the major axis. dx, dy Q16 px
 * (< 2^30), so d.e1 and d.e2 are Q16 (< 2^31: products with the Q30 cosines
 * < 2^61); a, b Q16 (< 2^26 for r <= 1000 px) times them are Q32 < 2^57, scaled
 * by 2^-sh to < 2^30 before the squares. Returns Q32 px^2. */
static int64_t support_d(const bc_ellipse *e, int64_t dx, int64_t dy)
{
    int64_t c, s, p1, p2;
    uint64_t A, B, m;
    int sh;
    /* Q16 degrees to a binary angle: x 2^32 / (360 x 2^16); |angle| < 2^23 */
    bc_sincos_q30((uint32_t)(((int64_t)e->angle_deg * 65536) / 360), &c, &s);
    p1 = bc_rshr(dx * c + dy * s, 30);
    p2 = bc_rshr(dy * c - dx * s, 30);
    A = bc_abs64((int64_t)e->a * p1);
    B = bc_abs64((int64_t)e->b * p2);
    m = A > B ? A : B;
    sh = bc_shift_to_fit(m, 30);
    A >>= sh;
    B >>= sh;
    return (int64_t)bc_isqrt64(A * A + B * B) << sh;
}

/* Whether two outlines come within BC_NEAR_PX of each other, judged on the
 * line through their centres: apart when that line crosses a gap of
 * BC_NEAR_PX between their extents along it (a separating slab, so two
 * outlines apart by this test are apart). Elongated spheres of a wide lens
 * side by side are not merged for their major axes' sum. d Q16 px (< 2^31);
 * the extents are support_d / d, Q16. */
static int outlines_near(const bc_ellipse *a, const bc_ellipse *b)
{
    int64_t dx = (int64_t)b->cx - a->cx, dy = (int64_t)b->cy - a->cy, d, ha, hb;
    d = (int64_t)bc_isqrt64((uint64_t)(dx * dx) + (uint64_t)(dy * dy));
    if (d <= 0) return 1;
    ha = support_d(a, dx, dy) / d;
    hb = support_d(b, dx, dy) / d;
    return d < ha + hb + (int64_t)BC_NEAR_PX * BC_Q16_ONE;
}

/* Stages 4-5 on the n outline points in ws->pts: weak-edge rejection, fit,
 * reject, refit (`passes` fits in all), flags, correction. s->flags holds the
 * blob's flags. */
static void fit_outline(const bc_frame *f, const bc_params *p, bc_workspace *ws, const bc_blob_info *b,
                        size_t n, uint32_t off, int passes, bc_sphere *s)
{
    size_t i, kept, ncand = 0;
    uint32_t sat = 0;
    int32_t gmed, cmed;
    int err = BC_OK, iter;
    uint32_t bits8 = (uint32_t)f->bits - 8u;

    if (off) s->flags |= BC_FLAG_TRUNCATED;
    for (i = 0; i < n; i++) ncand += ws->pts[i].inlier;
    if (ncand < 5) {
        s->flags |= BC_FLAG_FEW_POINTS | BC_FLAG_NO_CENTER;
        return;
    }
    /* Weak edges (occluders, shadows): gradient below 40% of the median. */
    ncand = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier) ws->scratch[ncand++] = ws->pts[i].grad;
    gmed = bc_select_i32(ws->scratch, ncand, ncand / 2);
    ncand = 0;
    for (i = 0; i < n; i++) {
        if (!ws->pts[i].inlier) continue;
        ws->scratch[ncand++] = ws->pts[i].contrast;
        if ((int64_t)ws->pts[i].grad * 5 < (int64_t)gmed * 2) ws->pts[i].inlier = 0;
        sat += ws->pts[i].sat;
    }
    cmed = bc_select_i32(ws->scratch, ncand, ncand / 2);
    if (cmed < 0) cmed = 0;
    s->contrast = (uint16_t)(((uint32_t)cmed >> 8) >> bits8);
    if (s->contrast < bc_min_contrast(p, ws)) s->flags |= BC_FLAG_LOW_CONTRAST;
    if ((uint64_t)sat * 4u > ncand) s->flags |= BC_FLAG_SATURATED;

    /* Fit, reject, refit. */
    for (iter = 0; iter < passes; iter++) {
        err = bc_fit_ellipse(ws->pts, n, &s->ellipse, &s->fit_rms_px, ws->resid);
        if (err) break;
        if (iter == passes - 1) break;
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
        return;
    }
    if (s->fit_rms_px > POOR_FIT_Q16) s->flags |= BC_FLAG_POOR_FIT;
    shading(ws, n, s);
    levels(ws, n, s);
    self_check(ws, n, s);
    err = correct(p, ws, n, s);
    if (err) {
        s->flags |= BC_FLAG_NO_CENTER;
        s->u = s->u_und = s->ellipse.cx;
        s->v = s->v_und = s->ellipse.cy;
        return;
    }
    center_sigma(p, ws, n, s);
    /* A lit outline (the interior rises all round: m >= 0.05; flat and backlit
     * discs stay below 0.004) is trusted to 0.02 px only with a 1 sigma within
     * 0.01 px: under a ring light the lamps' pattern around the outline leaves
     * 0.01-0.03 px that neither the harmonic nor the coaxial model sees, and the
     * residual it leaves is what raises the 1 sigma (docs/accuracy.md). */
    if (s->shade_mean >= LIT_MEAN_Q16 &&
        (s->center_sigma[0] > LIT_SIGMA_Q16 || s->center_sigma[1] > LIT_SIGMA_Q16))
        s->flags |= BC_FLAG_SHADED;
    if (s->center_sigma[0] > BC_TRUST_SIGMA_Q16 || s->center_sigma[1] > BC_TRUST_SIGMA_Q16)
        s->flags |= BC_FLAG_IMPRECISE;
}

static uint32_t popcount32(uint32_t v)
{
    uint32_t c = 0;
    for (; v; v &= v - 1u) c++;
    return c;
}

static void sphere_init(const bc_blob_info *b, uint32_t flags, uint16_t rays, bc_sphere *s)
{
    bc_memset(s, 0, sizeof *s);
    s->flags = flags;
    s->polarity = BC_POL_OF(b->polarity); /* 0 (auto) only for a blob not from bc_find_blobs */
    s->area_px = b->area;
    s->rays = rays;
    s->u = s->u_und = s->ellipse.cx = b->cx;
    s->v = s->v_und = s->ellipse.cy = b->cy;
    s->center_sigma[0] = s->center_sigma[1] = INT32_MAX;
}

/* A blob that is not one clean disc (a sphere on a stem or rod, a sphere
 * touching something): find its largest inscribed disc and fit the outline
 * seen from there. Taken only when that disc is the only one (no second disc
 * of 0.6 of its radius: two touching spheres stay merged) and its fit is
 * clean, with a semi-major axis within [0.7, 1.4] x the inscribed radius
 * (+ 2 cells); the centre is then flagged occluded, not merged. At most
 * BC_MAX_DISC_TRIES blobs a frame (bc_find_blobs resets the count). */
static int measure_disc(const bc_frame *f, const bc_params *p, bc_workspace *ws, const bc_blob_info *b,
                        bc_sphere *s)
{
    bc_disc d;
    bc_sphere t;
    uint32_t nr, off = 0;
    size_t n;
    int64_t a, lo, hi;
    /* bounded work per frame: a frame of clutter keeps its merged flags */
    if (ws->disc_tries >= BC_MAX_DISC_TRIES) return 0;
    ws->disc_tries++;
    if (bc_disc_seed(f, ws, b, &d) || d.r_px < BC_MIN_RADIUS_PX || d.second_q8 >= 154u) return 0;
    nr = (uint32_t)d.r_px * 25u / 4u;
    if (nr < 32u) nr = 32u;
    if (nr > BC_MAX_EDGE_POINTS) nr = BC_MAX_EDGE_POINTS;
    sphere_init(b, b->flags & ~(uint32_t)(BC_FLAG_MERGED | BC_FLAG_TRUNCATED), (uint16_t)nr, &t);
    n = collect(f, ws, b, &d, nr, &off);
    gate_disc(ws, n, d.cx, d.cy);
    fit_outline(f, p, ws, b, n, off, (int)BC_FIT_PASSES_DISC, &t);
    if (t.flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS)) return 0;
    /* the seed is a grid cell, up to a cell off the centre: gate again about
     * the fitted centre and refit */
    {
        bc_q16_t cx = t.ellipse.cx, cy = t.ellipse.cy;
        sphere_init(b, b->flags & ~(uint32_t)(BC_FLAG_MERGED | BC_FLAG_TRUNCATED), (uint16_t)nr, &t);
        gate_disc(ws, n, cx, cy);
        fit_outline(f, p, ws, b, n, off, (int)BC_FIT_PASSES_DISC, &t);
        if (t.flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS)) return 0;
    }
    a = t.ellipse.a;
    lo = ((int64_t)d.r_px * 7 / 10 - 2 * (int64_t)d.cell) * BC_Q16_ONE;
    hi = ((int64_t)d.r_px * 14 / 10 + 2 * (int64_t)d.cell) * BC_Q16_ONE;
    if (a < lo || a > hi) return 0;
    if (!(b->flags & BC_FLAG_MERGED) && popcount32(t.flags) >= popcount32(s->flags & ~BC_FLAGS_INFO))
        return 0;
    t.flags |= BC_FLAG_OCCLUDED;
    *s = t;
    ws->trace_n = (uint32_t)n;
    return 1;
}

/* Whether a blob merged for its area alone is one sphere after all: its
 * outline (found inwards from the box, so a hole does not reach it) fits one
 * ellipse cleanly, whole, and that ellipse holds at least the blob's area (a
 * hole leaves the blob smaller than its outline; an object joined to the
 * sphere adds area outside the ellipse the rays stop short of); and the hole
 * is not the background showing through (a washer, a ring of spheres): the
 * level at the centre differs from the background's, the median of four 3 x 3
 * means 5 px beyond the semi-major axis, by an eighth of the edge's contrast
 * or more. A lit centre of a dark sphere lies between its limb and the
 * ground. pi a b in px^2 Q16: a, b >> 8 are Q8 < 2^18, their product Q16
 * < 2^36, x 355 < 2^45; positions Q16 < 2^30. */
int bc_hollow_is_one(const bc_frame *f, const bc_blob_info *b, const bc_sphere *s)
{
    int64_t ell, r = (int64_t)s->ellipse.a + 5 * BC_Q16_ONE;
    int32_t vc, out[4], t;
    uint32_t n = 0, k, d8;
    if (!(b->flags & BC_FLAG_MERGED) || !b->merged_by_area) return 0;
    if (s->flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT | BC_FLAG_PARTIAL_ARC | BC_FLAG_FEW_POINTS |
                    BC_FLAG_MODEL_MISMATCH | BC_FLAG_TRUNCATED))
        return 0;
    ell = ((int64_t)(s->ellipse.a >> 8) * (s->ellipse.b >> 8)) * 355 / 113;
    if (ell < (int64_t)b->area * BC_Q16_ONE) return 0;
    vc = bc_level3(f, s->ellipse.cx, s->ellipse.cy);
    if (vc < 0) return 0;
    for (k = 0; k < 4; k++) {
        int32_t v = bc_level3(f, s->ellipse.cx + (k == 0 ? r : k == 1 ? -r : 0),
                              s->ellipse.cy + (k == 2 ? r : k == 3 ? -r : 0));
        if (v >= 0) out[n++] = v;
    }
    if (n < 2) return 0;
    for (k = 1; k < n; k++) { /* insertion sort of at most 4 */
        uint32_t m = k;
        t = out[k];
        while (m > 0 && out[m - 1] > t) {
            out[m] = out[m - 1];
            m--;
        }
        out[m] = t;
    }
    t = (out[(n - 1) / 2] + out[n / 2]) / 2; /* the median */
    d8 = (uint32_t)(vc > t ? vc - t : t - vc) >> (f->bits - 8u);
    return d8 * 8u >= s->contrast;
}

int bc_measure_sphere(const bc_frame *f, const bc_params *p, bc_workspace *ws, const bc_blob_info *b,
                      bc_sphere *s)
{
    uint32_t off = 0;
    size_t n;
    sphere_init(b, b->flags, b->nrays, s);
    n = collect(f, ws, b, NULL, b->nrays, &off);
    fit_outline(f, p, ws, b, n, off, (int)BC_FIT_PASSES, s);
    ws->trace_n = (uint32_t)n;
    if (bc_hollow_is_one(f, b, s))
        s->flags &= ~(uint32_t)BC_FLAG_MERGED;
    else if (((b->flags & BC_FLAG_MERGED) || (s->flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT |
                                                          BC_FLAG_PARTIAL_ARC | BC_FLAG_FEW_POINTS))) &&
             !measure_disc(f, p, ws, b, s) && ws->trace) {
        /* the disc attempt was not taken but used ws->pts: redo the blob's
         * outline so that the trace shows what was fitted (same inputs, same
         * points; *s is already that result) */
        bc_sphere t;
        sphere_init(b, b->flags, b->nrays, &t);
        n = collect(f, ws, b, NULL, b->nrays, &off);
        fit_outline(f, p, ws, b, n, off, (int)BC_FIT_PASSES, &t);
        ws->trace_n = (uint32_t)n;
    }
    if (b->near_edge) s->flags |= BC_FLAG_MERGED;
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
    out->too_small = ws->nsmall;
    out->too_large = ws->nlarge;
    out->flat = ws->flat;
    out->threshold = (uint16_t)ws->threshold;
    out->local_threshold = ws->local;
    out->polarity = ws->polarity;
    out->other_polarity = ws->other;
    out->noise = (uint16_t)(ws->noise_q8 > 0xFFFFu ? 0xFFFFu : ws->noise_q8);
    out->label_overflow = ws->label_overflow;
    for (i = 0; i < ws->nfound; i++) {
        BC_TRY(bc_measure_sphere(f, p, ws, &ws->found[i], &out->s[out->count]));
        out->count++;
    }
    /* A disc found inside another blob's box (a sphere beside a stem) is
     * measured twice: the occluded copy is marked merged. Centres within 2 px;
     * Q16 differences < 2^30, squares shifted to stay < 2^60. */
    for (i = 0; i < out->count; i++) {
        uint32_t j;
        if (!(out->s[i].flags & BC_FLAG_OCCLUDED)) continue;
        for (j = 0; j < out->count; j++) {
            int64_t dx = (int64_t)out->s[i].ellipse.cx - out->s[j].ellipse.cx,
                    dy = (int64_t)out->s[i].ellipse.cy - out->s[j].ellipse.cy;
            if (j == i || (out->s[j].flags & BC_FLAG_NO_CENTER)) continue;
            if (((dx >> 8) * (dx >> 8) + (dy >> 8) * (dy >> 8)) < (int64_t)4 << 16 &&
                (!(out->s[j].flags & BC_FLAG_OCCLUDED) || j < i))
                out->s[i].flags |= BC_FLAG_MERGED;
        }
    }
    /* Two spheres side by side whose outlines come within BC_NEAR_PX of each
     * other (a bright one beside a dark one, or two of one polarity that the
     * threshold just parts) pull each other's edges across the gap by up to
     * 0.15 px: both merged. Centres at least the larger semi-axis apart (one
     * not inside the other; a duplicate within 2 px is the rule above's),
     * closer than the semi-major axes' sum, and no gap between the extents
     * along the line joining them (outlines_near).
     * Q16 values >> 8: squares < 2^46. */
    for (i = 0; i < out->count; i++) {
        uint32_t j;
        for (j = i + 1; j < out->count; j++) {
            const bc_sphere *a = &out->s[i], *b = &out->s[j];
            int64_t dx = ((int64_t)a->ellipse.cx - b->ellipse.cx) >> 8,
                    dy = ((int64_t)a->ellipse.cy - b->ellipse.cy) >> 8, d2 = dx * dx + dy * dy;
            int64_t reach = ((int64_t)a->ellipse.a + b->ellipse.a + (int64_t)BC_NEAR_PX * BC_Q16_ONE) >> 8,
                    inner = (int64_t)(a->ellipse.a > b->ellipse.a ? a->ellipse.a : b->ellipse.a) >> 8;
            if ((a->flags | b->flags) & BC_FLAG_NO_CENTER) continue;
            if (d2 < (int64_t)4 << 16 || d2 < inner * inner || d2 >= reach * reach) continue;
            if (!outlines_near(&a->ellipse, &b->ellipse)) continue;
            out->s[i].flags |= BC_FLAG_MERGED;
            out->s[j].flags |= BC_FLAG_MERGED;
        }
    }
    return BC_OK;
}
