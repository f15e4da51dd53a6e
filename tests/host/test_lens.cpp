// The host's lens model (host/common/lens.h) against the renderer's C copy (sim/bc_render.c), and the
// inverse against the forward model, on lenses from none to strong barrel and pincushion.
#include <cmath>

#include <ceres/jet.h>

#include "host_test_util.h"

#include "bc_render.h"
#include "common/lens.h"
#include "common/stats.h"

using namespace ballcal;

namespace
{

struct Lens {
    double d[5]; // k1 k2 p1 p2 k3
};
const Lens kLenses[] = {{{0, 0, 0, 0, 0}},
                        {{-0.25, 0.08, 0, 0, 0}},
                        {{0.2, -0.05, 0.001, -0.0015, 0.01}},
                        {{-0.12, 0.0, -0.002, 0.001, -0.02}}};

void test_same_as_the_renderer(void **)
{
    // Across the field of a 1392 x 1040 camera at f 1000 (normalised |x| up to 0.7, |y| up to 0.52).
    double worst_fwd = 0, worst_inv = 0;
    for (const Lens &L : kLenses) {
        bcr_camera bc{};
        Camera c;
        c.fx = c.fy = 1000;
        c.cx = 695.5;
        c.cy = 519.5;
        for (int k = 0; k < 5; k++) bc.dist[k] = c.dist[size_t(k)] = L.d[k];
        for (double x = -0.7; x <= 0.7; x += 0.05)
            for (double y = -0.52; y <= 0.52; y += 0.04) {
                double xa, ya, xb, yb;
                lens::distort(c, x, y, xa, ya);
                bcr_distort(&bc, x, y, &xb, &yb);
                worst_fwd = std::max(worst_fwd, std::hypot(xa - xb, ya - yb));
                lens::undistort(c.dist.data(), c.dist[4], xa, ya, xb, yb);
                double xr, yr;
                bcr_undistort(&bc, xa, ya, &xr, &yr);
                worst_inv = std::max(worst_inv, std::hypot(xb - xr, yb - yr));
            }
    }
    print_message("renderer vs host lens: forward %.2e, inverse %.2e (normalised)\n", worst_fwd, worst_inv);
    assert_true(worst_fwd == 0); // the same formula, the same operations
    assert_true(worst_inv < 1e-13);
}

void test_inverse_and_pixels(void **)
{
    ErrorStats round_trip;
    for (const Lens &L : kLenses) {
        Camera c;
        c.fx = 1000;
        c.fy = 1001;
        c.cx = 690;
        c.cy = 515;
        for (int k = 0; k < 5; k++) c.dist[size_t(k)] = L.d[k];
        for (double u = 0; u <= 1391; u += 37)
            for (double v = 0; v <= 1039; v += 29) {
                double x, y;
                lens::unproject(c, u, v, x, y);
                const auto p = lens::project(c, x, y);
                round_trip.add(std::hypot(p[0] - u, p[1] - v));
            }
    }
    print_message("pixel -> ray -> pixel: worst %.2e px over %d pixels\n", round_trip.worst, round_trip.n);
    assert_true(round_trip.worst < 1e-9);
}

void test_jacobian_through_jets(void **)
{
    // The calibrations differentiate the inverse through Ceres Jets; its derivative must be that of
    // the true inverse: d(undistort)/d(xd) = J(distort)^-1 at the solution.
    using J = ceres::Jet<double, 2>;
    const double d4[4] = {-0.25, 0.08, 0.001, -0.0015}, k3 = 0.01;
    const J dj[4] = {J(d4[0]), J(d4[1]), J(d4[2]), J(d4[3])};
    const double xd0 = 0.55, yd0 = -0.4;
    J x, y;
    lens::undistort(dj, J(k3), J(xd0, 0), J(yd0, 1), x, y);
    // numeric forward Jacobian at the solution
    const double h = 1e-7;
    double a[2][2];
    for (int k = 0; k < 2; k++) {
        double xp, yp, xm, ym;
        const double dx = k == 0 ? h : 0, dy = k == 1 ? h : 0;
        lens::distort(d4, k3, x.a + dx, y.a + dy, xp, yp);
        lens::distort(d4, k3, x.a - dx, y.a - dy, xm, ym);
        a[0][k] = (xp - xm) / (2 * h);
        a[1][k] = (yp - ym) / (2 * h);
    }
    const double det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    const double inv[2][2] = {{a[1][1] / det, -a[0][1] / det}, {-a[1][0] / det, a[0][0] / det}};
    const double e = std::fabs(x.v[0] - inv[0][0]) + std::fabs(x.v[1] - inv[0][1]) +
                     std::fabs(y.v[0] - inv[1][0]) + std::fabs(y.v[1] - inv[1][1]);
    print_message("Jet derivative of the inverse vs the inverse of the forward Jacobian: %.2e\n", e);
    assert_true(e < 1e-6);
}

void test_error_stats(void **)
{
    ErrorStats s;
    assert_true(std::isnan(s.rms()));
    assert_true(s.rms(0) == 0);
    s.add(3);
    s.add(4);
    ErrorStats t;
    t.add(5);
    s.add(t);
    assert_int_equal(s.n, 3);
    assert_true(s.worst == 5);
    assert_true(std::fabs(s.rms() - std::sqrt(50.0 / 3)) < 1e-12);
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_same_as_the_renderer),
        cmocka_unit_test(test_inverse_and_pixels),
        cmocka_unit_test(test_jacobian_through_jets),
        cmocka_unit_test(test_error_stats),
    };
    return cmocka_run_group_tests_name("lens", tests, nullptr, nullptr);
}
