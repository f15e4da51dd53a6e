/*
 * The per-frame job: blobs -> rays -> outline -> ellipse -> correction.
 */
#include <string.h>

#include "ballcal/bc_core.h"
#include "bc_checks.h"

#define POOR_FIT_Q16 (BC_Q16_ONE / 4) /* 0.25 px */
#define FEW_POINTS 16u
#define FULL_ARC_DEG 300u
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
        if (pts[i].inlier || pts[i].weak) bins[arc_bin((int64_t)pts[i].x - cx, (int64_t)pts[i].y - cy)] = 1;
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

/* Weak edges that are seen, not hidden (fit_outline): a point left out of the
 * fit as weak (pts[].weak = 1 on entry) stays marked when its outer plateau
 * is within max(4 sigma, cmed / 8) of the fitted points' median outer plateau
 * (the sphere's own background there: no object beside it) and its own
 * contrast is at least 3 sigma (an edge, not noise): a lamp's dark side, a
 * ring light's limb. Such points count for the arc (partial_arc: the outline
 * hidden over more than 60 degrees) and not for the fit. sigma Q8 = the
 * median of the points' dn (DN) x 1.048 (268 / 256, < 2^25); lout, contrast
 * and cmed DN Q8 (< 2^25). Uses ws->scratch. */
static void weak_seen(bc_workspace *ws, size_t n, int32_t cmed)
{
    size_t i, m = 0, nw = 0;
    int32_t lmed, sig, tol;
    for (i = 0; i < n; i++) {
        nw += ws->pts[i].weak;
        if (ws->pts[i].inlier) ws->scratch[m++] = ws->pts[i].lout;
    }
    if (nw == 0) return;
    if (m == 0) {
        for (i = 0; i < n; i++) ws->pts[i].weak = 0;
        return;
    }
    lmed = bc_select_i32(ws->scratch, m, m / 2);
    m = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier || ws->pts[i].weak) ws->scratch[m++] = ws->pts[i].dn;
    sig = (int32_t)(((int64_t)bc_select_i32(ws->scratch, m, m / 2) * 268 + 128) >> 8);
    tol = 4 * sig > cmed / 8 ? 4 * sig : cmed / 8;
    for (i = 0; i < n; i++) {
        int32_t d;
        if (!ws->pts[i].weak) continue;
        d = ws->pts[i].lout - lmed;
        if (d < 0) d = -d;
        if (d > tol || ws->pts[i].contrast < 3 * sig) ws->pts[i].weak = 0;
    }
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
        ws->pts[i].weak = 0;
        if (!ws->pts[i].inlier) continue;
        ws->scratch[ncand++] = ws->pts[i].contrast;
        if ((int64_t)ws->pts[i].grad * 5 < (int64_t)gmed * 2) {
            ws->pts[i].inlier = 0;
            ws->pts[i].weak = 1;
        }
        sat += ws->pts[i].sat;
    }
    cmed = bc_select_i32(ws->scratch, ncand, ncand / 2);
    if (cmed < 0) cmed = 0;
    weak_seen(ws, n, cmed);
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
    bc_shading(ws, n, s);
    bc_levels(ws, n, s);
    bc_self_check(ws, n, s);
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
    /* rays that left the frame within the disc's reach ran along a stem when
     * the fitted outline is whole in the frame (a stem 10 px long between
     * the outline and the border): not a cut. Q16 positions and axes < 2^30. */
    if ((t.flags & BC_FLAG_TRUNCATED) && (int64_t)t.ellipse.cx - a >= 0 && (int64_t)t.ellipse.cy - a >= 0 &&
        (int64_t)t.ellipse.cx + a <= ((int64_t)f->width - 1) * BC_Q16_ONE &&
        (int64_t)t.ellipse.cy + a <= ((int64_t)f->height - 1) * BC_Q16_ONE)
        t.flags &= ~(uint32_t)BC_FLAG_TRUNCATED;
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
    else if (((b->flags & BC_FLAG_MERGED) || (s->flags & BC_FLAGS_TRY_DISC)) &&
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
