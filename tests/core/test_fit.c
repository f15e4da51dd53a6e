/* Ellipse fit, cone fit, lens model and seed polynomial on exact synthetic
 * geometry (no image): the fixed-point numerics against double truth. */
#include "bc_test.h"

#include <string.h>

#include "ballcal/bc_core.h"
#include "bc_render.h"

static bc_edge_pt pts[BC_MAX_EDGE_POINTS];

static size_t ellipse_pts(double cx, double cy, double a, double b, double ang_deg, double arc_deg, size_t n)
{
    size_t i;
    double th = ang_deg * M_PI / 180;
    for (i = 0; i < n; i++) {
        double t = (arc_deg * M_PI / 180) * (double)i / (double)n;
        double x = a * cos(t), y = b * sin(t);
        pts[i].x = (bc_q16_t)llround((cx + x * cos(th) - y * sin(th)) * 65536);
        pts[i].y = (bc_q16_t)llround((cy + x * sin(th) + y * cos(th)) * 65536);
        pts[i].inlier = 1;
        pts[i].ray = (uint16_t)i;
    }
    return n;
}

static void test_ellipse_exact(void **st)
{
    /* From a 5 px sphere image to the largest (1000 px) in the far corner
     * of the largest frame: the Q bounds of bc_fit_ellipse at both ends. */
    static const double cases[][5] = {
        {100.25, 80.75, 5.0, 4.6, 10},    {640.3, 480.7, 30.2, 28.9, -35}, {7190.5, 7190.5, 1000, 960, 44.5},
        {1000.1, 7000.9, 800, 799.5, 89}, {20.0, 8170.0, 12.0, 6.0, 0},
    };
    bc_ellipse e;
    bc_q16_t rms;
    int32_t r2[BC_MAX_EDGE_POINTS];
    size_t c;
    (void)st;
    for (c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        const double *k = cases[c];
        size_t n = ellipse_pts(k[0], k[1], k[2], k[3], k[4], 360, BC_MAX_EDGE_POINTS);
        assert_ok(bc_fit_ellipse(pts, n, &e, &rms, r2));
        assert_q16_near(e.cx, k[0], 1e-3);
        assert_q16_near(e.cy, k[1], 1e-3);
        assert_q16_near(e.a, k[2], 2e-3 * (1 + k[2] / 100));
        assert_q16_near(e.b, k[3], 2e-3 * (1 + k[2] / 100));
        if (k[2] - k[3] > 0.4) assert_q16_near(e.angle_deg, k[4], 0.05);
        assert_true(rms < BC_Q16_ONE / 200);
    }
}

/* The fit's RMS is over the inliers alone (bc_core.h: fit_rms_px; the self-check's model_mismatch and
 * poor_fit rest on it): 120 points of a 30 px circle, 0.1 px in and out of it by turns, a third of them left
 * out of the fit and moved 5 px out. The RMS is 0.1 px (by its definition; 0.082 px divided by all 120, 3.3
 * px with the outliers in). */
static void test_ellipse_rms_over_inliers(void **st)
{
    const double cx = 200.5, cy = 150.25;
    bc_ellipse e;
    bc_q16_t rms;
    size_t i, n = ellipse_pts(cx, cy, 30, 30, 0, 360, 120);
    (void)st;
    assert_int_equal(n, 120);
    for (i = 0; i < n; i++) {
        const double dx = pts[i].x / 65536.0 - cx, dy = pts[i].y / 65536.0 - cy, r = sqrt(dx * dx + dy * dy);
        const double k = (i % 3 == 2) ? (r + 5) / r : (r + (i % 2 ? 0.1 : -0.1)) / r;
        pts[i].x = (bc_q16_t)llround((cx + dx * k) * 65536);
        pts[i].y = (bc_q16_t)llround((cy + dy * k) * 65536);
        pts[i].inlier = i % 3 != 2;
    }
    assert_ok(bc_fit_ellipse(pts, n, &e, &rms, NULL));
    assert_q16_near(e.cx, cx, 0.01);
    assert_q16_near(e.cy, cy, 0.01);
    assert_q16_near(rms, 0.1, 0.004);
}

static void test_ellipse_refuses_degenerate(void **st)
{
    bc_ellipse e;
    bc_q16_t rms;
    size_t i;
    (void)st;
    /* fewer than 5 points */
    ellipse_pts(100, 100, 20, 20, 0, 360, 4);
    assert_err(bc_fit_ellipse(pts, 4, &e, &rms, NULL), BC_ERR_TOO_FEW);
    /* collinear points */
    for (i = 0; i < 50; i++) {
        pts[i].x = (bc_q16_t)((100 + (int)i) * 65536);
        pts[i].y = (bc_q16_t)((200 + 2 * (int)i) * 65536);
        pts[i].inlier = 1;
    }
    assert_true(bc_fit_ellipse(pts, 50, &e, &rms, NULL) < 0);
    /* all in one spot */
    for (i = 0; i < 50; i++) {
        pts[i].x = 100 * 65536;
        pts[i].y = 100 * 65536 + (int)i;
    }
    assert_err(bc_fit_ellipse(pts, 50, &e, &rms, NULL), BC_ERR_DEGENERATE);
    /* a hyperbola branch pair: x^2 - y^2 = 100 */
    for (i = 0; i < 60; i++) {
        double t = -1.5 + 3.0 * (double)(i % 30) / 29.0, s = i < 30 ? 1 : -1;
        pts[i].x = (bc_q16_t)llround((500 + s * 10 * cosh(t)) * 65536);
        pts[i].y = (bc_q16_t)llround((500 + 10 * sinh(t)) * 65536);
        pts[i].inlier = 1;
    }
    assert_true(bc_fit_ellipse(pts, 60, &e, &rms, NULL) < 0);
    /* inlier mask: 4 inliers among many */
    ellipse_pts(100, 100, 20, 20, 0, 360, 100);
    for (i = 4; i < 100; i++) pts[i].inlier = 0;
    assert_err(bc_fit_ellipse(pts, 100, &e, &rms, NULL), BC_ERR_TOO_FEW);
}

/* Outline of a sphere through the exact cone, in pixels of `cam`. */
static size_t sphere_outline(const bcr_camera *cam, const double c[3], double r, double arc_deg, size_t n)
{
    double L = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), d[3], e1[3], e2[3], sa = r / L,
           ca = sqrt(1 - sa * sa), nn;
    size_t i;
    int k;
    for (k = 0; k < 3; k++) d[k] = c[k] / L;
    e1[0] = -d[1];
    e1[1] = d[0];
    e1[2] = 0;
    nn = hypot(e1[0], e1[1]);
    if (nn < 1e-12) {
        e1[0] = 1;
        e1[1] = 0;
        nn = 1;
    }
    e1[0] /= nn;
    e1[1] /= nn;
    e2[0] = d[1] * e1[2] - d[2] * e1[1];
    e2[1] = d[2] * e1[0] - d[0] * e1[2];
    e2[2] = d[0] * e1[1] - d[1] * e1[0];
    for (i = 0; i < n; i++) {
        double t = arc_deg * M_PI / 180 * (double)i / (double)n, ray[3], xd, yd;
        for (k = 0; k < 3; k++) ray[k] = d[k] * ca + (cos(t) * e1[k] + sin(t) * e2[k]) * sa;
        bcr_distort(cam, ray[0] / ray[2], ray[1] / ray[2], &xd, &yd);
        pts[i].x = (bc_q16_t)llround((cam->fx * xd + cam->cx) * 65536);
        pts[i].y = (bc_q16_t)llround((cam->fy * yd + cam->cy) * 65536);
        pts[i].inlier = 1;
    }
    return n;
}

static void fixed_cam(const bcr_camera *c, bc_camera *q)
{
    int k;
    q->fx = (bc_q16_t)llround(c->fx * 65536);
    q->fy = (bc_q16_t)llround(c->fy * 65536);
    q->cx = (bc_q16_t)llround(c->cx * 65536);
    q->cy = (bc_q16_t)llround(c->cy * 65536);
    for (k = 0; k < 5; k++) q->dist[k] = (bc_q28_t)llround(c->dist[k] * 268435456.0);
}

static void cone_case(const bcr_camera *cam, const double c[3], double r, double arc, double tol_px,
                      double tol_mm)
{
    static bc_q30_t xs[BC_MAX_EDGE_POINTS], ys[BC_MAX_EDGE_POINTS], nn[BC_MAX_EDGE_POINTS];
    bc_camera q;
    size_t n = sphere_outline(cam, c, r, arc, 400), i;
    bc_q30_t xc, yc, sa, w[3];
    bc_q16_t u, v;
    double tu = cam->fx * c[0] / c[2] + cam->cx, tv = cam->fy * c[1] / c[2] + cam->cy, xd, yd, dist;
    fixed_cam(cam, &q);
    for (i = 0; i < n; i++) assert_ok(bc_undistort_q30(&q, pts[i].x, pts[i].y, &xs[i], &ys[i]));
    assert_ok(bc_cone_fit(xs, ys, nn, n, &xc, &yc, &sa, w));
    assert_near(ldexp((double)xc, -30) * cam->fx + cam->cx, tu, tol_px);
    assert_near(ldexp((double)yc, -30) * cam->fy + cam->cy, tv, tol_px);
    dist = r / ldexp((double)sa, -30);
    assert_near(dist * ldexp((double)w[2], -30), c[2], tol_mm);
    assert_near(dist * ldexp((double)w[0], -30), c[0], tol_mm);
    /* re-distorted centre */
    assert_ok(bc_distort_q30(&q, xc, yc, &u, &v));
    bcr_distort(cam, c[0] / c[2], c[1] / c[2], &xd, &yd);
    assert_q16_near(u, cam->fx * xd + cam->cx, tol_px + 2e-4);
    assert_q16_near(v, cam->fy * yd + cam->cy, tol_px + 2e-4);
}

static void test_cone_exact_geometry(void **st)
{
    /* Seed camera, wide-angle camera with k1 = -0.2, partial arcs. */
    bcr_camera seed = {1392, 1040, 3600, 3600, 695.5, 519.5, {0, 0, 0, 0, 0}};
    bcr_camera wide = {1392, 1040, 900, 900, 695.5, 519.5, {-0.2, 0.05, 1e-3, -5e-4, 0}};
    double c1[3] = {120, 90, 1800}, c2[3] = {-300, 220, 700}, c3[3] = {400, 300, 600}, c4[3] = {0, 0, 500};
    (void)st;
    cone_case(&seed, c1, 20, 360, 1e-3, 0.05);
    cone_case(&seed, c2, 14, 360, 1e-3, 0.05);
    cone_case(&wide, c2, 14, 360, 1e-3, 0.05);
    cone_case(&wide, c3, 30, 360, 1e-3, 0.05);
    cone_case(&wide, c4, 40, 360, 1e-3, 0.05);
    cone_case(&wide, c3, 30, 180, 1e-3, 0.05);
    cone_case(&wide, c3, 30, 90, 2e-3, 0.2);
}

static void test_cone_refuses_degenerate(void **st)
{
    bc_q30_t xs[10], ys[10], nn[10], xc, yc, sa, w[3];
    int i;
    (void)st;
    for (i = 0; i < 10; i++) {
        xs[i] = i * 1000;
        ys[i] = 2 * i * 1000;
    }
    assert_true(bc_cone_fit(xs, ys, nn, 10, &xc, &yc, &sa, w) < 0);
    assert_err(bc_cone_fit(xs, ys, nn, 4, &xc, &yc, &sa, w), BC_ERR_TOO_FEW);
    /* nearly on a line: 1e-4 of the spread off it, det(S) under 2^-20 of Sxx Syy (bc_fit.c) */
    for (i = 0; i < 10; i++) {
        xs[i] = i * 1000000;
        ys[i] = 2 * i * 1000000 + (i % 2 ? 100 : -100);
    }
    assert_err(bc_cone_fit(xs, ys, nn, 10, &xc, &yc, &sa, w), BC_ERR_DEGENERATE);
    xs[0] = 2 * BC_Q30_ONE; /* beyond the normalised-coordinate bound */
    assert_err(bc_cone_fit(xs, ys, nn, 10, &xc, &yc, &sa, w), BC_ERR_OVERFLOW);
}

static void test_lens_roundtrip(void **st)
{
    bcr_camera cam = {1392, 1040, 900, 910, 690.25, 521.75, {-0.2, 0.08, 1.5e-3, -8e-4, -0.01}};
    bc_camera q;
    int i, j;
    (void)st;
    fixed_cam(&cam, &q);
    for (i = 0; i <= 20; i++)
        for (j = 0; j <= 20; j++) {
            double u = 1391.0 * i / 20, v = 1039.0 * j / 20, x, y;
            bc_q30_t xq, yq;
            bc_q16_t uq, vq;
            assert_ok(
                bc_undistort_q30(&q, (bc_q16_t)llround(u * 65536), (bc_q16_t)llround(v * 65536), &xq, &yq));
            bcr_undistort(&cam, (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, &x, &y);
            assert_q30_near(xq, x, 2e-8);
            assert_q30_near(yq, y, 2e-8);
            assert_ok(bc_distort_q30(&q, xq, yq, &uq, &vq));
            assert_q16_near(uq, u, 1e-4);
            assert_q16_near(vq, v, 1e-4);
        }
}

/* The centre's 1 sigma (bc_center_cov) against the double computation of the
 * same linearised model: sigma^2 / m_eff x the (u, v) block of the inverse of
 * the mean of J J^T, J = (c, s, 1[, cos 2phi, sin 2phi]). */
static void cov_ref(size_t n, double cx, double cy, int np, double sigma, double meff, double out[3])
{
    double M[5][10];
    size_t i;
    int a, c, k, m = 0;
    memset(M, 0, sizeof M);
    for (i = 0; i < n; i++) {
        double dx = pts[i].x / 65536.0 - cx, dy = pts[i].y / 65536.0 - cy, r = hypot(dx, dy), j[5];
        j[0] = dx / r;
        j[1] = dy / r;
        j[2] = 1;
        j[3] = j[0] * j[0] - j[1] * j[1];
        j[4] = 2 * j[0] * j[1];
        for (a = 0; a < np; a++)
            for (c = 0; c < np; c++) M[a][c] += j[a] * j[c];
        m++;
    }
    for (a = 0; a < np; a++) {
        for (c = 0; c < np; c++) M[a][c] /= m;
        M[a][np + a] = 1;
    }
    for (k = 0; k < np; k++) { /* Gauss-Jordan, SPD: no pivoting */
        double d = M[k][k];
        for (c = 0; c < 2 * np; c++) M[k][c] /= d;
        for (a = 0; a < np; a++) {
            double f = M[a][k];
            if (a == k) continue;
            for (c = 0; c < 2 * np; c++) M[a][c] -= f * M[k][c];
        }
    }
    out[0] = sigma * sigma / meff * M[0][np];
    out[1] = sigma * sigma / meff * M[0][np + 1];
    out[2] = sigma * sigma / meff * M[1][np + 1];
}

static void cov_case(size_t n, double cx, double cy, int free_shape, double sigma, double meff)
{
    bc_q16_t sig[2];
    int32_t rho;
    double ref[3], su, sv;
    assert_ok(bc_center_cov(pts, n, (bc_q16_t)llround(cx * 65536), (bc_q16_t)llround(cy * 65536), free_shape,
                            (bc_q16_t)llround(sigma * 65536), sig, &rho));
    cov_ref(n, cx, cy, free_shape ? 5 : 3, sigma, meff, ref);
    su = sqrt(ref[0]);
    sv = sqrt(ref[2]);
    assert_true(fabs(sig[0] / 65536.0 - su) <= 0.01 * su + 2e-5);
    assert_true(fabs(sig[1] / 65536.0 - sv) <= 0.01 * sv + 2e-5);
    assert_true(fabs(rho / 1073741824.0 - ref[1] / (su * sv)) <= 0.01);
}

static void test_center_cov(void **st)
{
    bc_q16_t sig[2];
    int32_t rho;
    size_t i, n;
    (void)st;
    /* a full circle: sigma sqrt(2 / n) on each axis for both models, no correlation */
    n = ellipse_pts(300.3, 200.7, 30, 30, 0, 360, 200);
    assert_ok(bc_center_cov(pts, n, 300.3 * 65536, 200.7 * 65536, 0, 0.05 * 65536, sig, &rho));
    assert_true(fabs(sig[0] / 65536.0 - 0.005) < 5e-5 && fabs(sig[1] / 65536.0 - 0.005) < 5e-5);
    assert_true(rho < (1 << 30) / 100 && rho > -(1 << 30) / 100);
    cov_case(n, 300.3, 200.7, 0, 0.05, 200);
    cov_case(n, 300.3, 200.7, 1, 0.05, 200);
    /* an ellipse, a half and a quarter arc: the open side's sigma grows, more so with a free shape */
    n = ellipse_pts(500, 400, 40, 36, 30, 360, 240);
    cov_case(n, 500, 400, 1, 0.03, 240);
    n = ellipse_pts(500, 400, 40, 40, 0, 180, 120);
    cov_case(n, 500, 400, 0, 0.03, 120);
    cov_case(n, 500, 400, 1, 0.03, 120);
    n = ellipse_pts(500, 400, 40, 40, 0, 90, 60);
    cov_case(n, 500, 400, 0, 0.03, 60);
    assert_ok(bc_center_cov(pts, n, 500 << 16, 400 << 16, 0, 0.03 * 65536, sig, &rho));
    assert_true(sig[0] > 5 * 0.03 * 65536 * sqrt(2.0 / 60)); /* a quarter arc: far beyond a circle's */
    assert_true(rho > 0);                                    /* both along the arc's open bisector */
    /* every point twice on the same pixel row (rays denser than the outline's rows): half the points count */
    n = ellipse_pts(300, 200, 30, 30, 0, 360, 100);
    for (i = n; i-- > 0;) {
        pts[2 * i] = pts[i];
        pts[2 * i].y = (pts[i].y + 32768) & ~0xFFFF;
        pts[2 * i + 1] = pts[2 * i];
    }
    {
        size_t distinct = 1;
        for (i = 1; i < 2 * n; i++) distinct += pts[i].y != pts[i - 1].y;
        assert_true(distinct <= n && distinct > n / 2);
        cov_case(2 * n, 300, 200, 0, 0.05, (double)distinct);
    }
    /* too few points, or all on one point: no sigma */
    n = ellipse_pts(300, 200, 30, 30, 0, 360, 4);
    assert_ok(bc_center_cov(pts, n, 300 << 16, 200 << 16, 0, 0.05 * 65536, sig, &rho));
    assert_int_equal(sig[0], INT32_MAX);
    assert_int_equal(sig[1], INT32_MAX);
    n = ellipse_pts(300, 200, 30, 30, 0, 2, 40); /* a 2 degree arc: next to no centre */
    assert_ok(bc_center_cov(pts, n, 300 << 16, 200 << 16, 1, 0.05 * 65536, sig, &rho));
    assert_true(sig[0] > 100 * 65536 || sig[1] > 100 * 65536);
    assert_err(bc_center_cov(pts, BC_MAX_EDGE_POINTS + 1, 0, 0, 0, 1, sig, &rho), BC_ERR_ARG);
}

static void test_poly_table1_signs(void **st)
{
    /* Gu 2012's Table 2 coefficients in bc_poly units (1024 px offsets). */
    static const double a[6] = {-0.0000180, -0.000069, -0.0000226, 0.0203, 0.0083, 1.1022};
    static const double k[6] = {1048576, 1048576, 1048576, 1024, 1024, 1};
    bc_poly p;
    int i, qd;
    (void)st;
    memset(&p, 0, sizeof p);
    p.u0 = (bc_q16_t)(695.5 * 65536);
    p.v0 = (bc_q16_t)(519.5 * 65536);
    for (i = 0; i < 6; i++) {
        p.a[i] = (bc_q16_t)llround(a[i] * k[i] * 65536);
        p.b[i] = (bc_q16_t)llround(a[i] * k[i] * 65536 * 0.5);
    }
    for (qd = 0; qd < 4; qd++) {
        double du = (qd & 1) ? -300.5 : 250.25, dv = (qd & 2) ? -200.75 : 150.5;
        double ud = 695.5 + du, vd = 519.5 + dv, au = fabs(du), av = fabs(dv), su = 0, sv = 0;
        double m[6] = {au * au, au * av, av * av, au, av, 1};
        bc_q16_t u, v;
        for (i = 0; i < 6; i++) {
            su += a[i] * m[i];
            sv += 0.5 * a[i] * m[i];
        }
        assert_ok(bc_poly_correct(&p, (bc_q16_t)llround(ud * 65536), (bc_q16_t)llround(vd * 65536), &u, &v));
        /* Table 1: u = u_d + sgn(du) * delta_u, v = v_d + sgn(dv) * delta_v */
        assert_q16_near(u, ud + (du >= 0 ? su : -su), 2e-3);
        assert_q16_near(v, vd + (dv >= 0 ? sv : -sv), 2e-3);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ellipse_exact),
        cmocka_unit_test(test_ellipse_rms_over_inliers),
        cmocka_unit_test(test_ellipse_refuses_degenerate),
        cmocka_unit_test(test_cone_exact_geometry),
        cmocka_unit_test(test_cone_refuses_degenerate),
        cmocka_unit_test(test_lens_roundtrip),
        cmocka_unit_test(test_poly_table1_signs),
        cmocka_unit_test(test_center_cov),
    };
    return cmocka_run_group_tests_name("fit", tests, NULL, NULL);
}
