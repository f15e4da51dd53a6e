// The sphere-correction study and fit (issue 4): Gu 2012's targets against
// the exact geometry, the fit's refusals, and the fixed-point round trip.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <stdexcept>

#include "host_test_util.h"

#include "sphere/bias.h"
#include "common/camera.h"
#include "common/stats.h"
#include "sphere/correction.h"
#include "sphere/engine.h"
#include "studies/simulate.h"
#include "studies/workflow.h"

using namespace ballcal;

namespace
{

Camera seed_camera()
{
    Camera c;
    c.width = 1392;
    c.height = 1040;
    c.fx = c.fy = 3600;
    c.cx = 695.5;
    c.cy = 519.5;
    return c;
}

void test_exact_conic_matches_notes(void **)
{
    // docs/geometry.md §1: the offset is about rho b^2 / f^2, towards the principal point.
    const Camera c = seed_camera();
    const auto s = sphere_image(c, sphere_at(c, 1300, 950, 1000), 20);
    const double rho = std::hypot(s.eu - c.cx, s.ev - c.cy), e = std::hypot(s.eu - s.u, s.ev - s.v);
    print_message("rho %.1f px, b %.2f px, offset %.4f px, rho b^2 / f^2 = %.4f px\n", rho, s.b, e,
                  rho * s.b * s.b / (c.fx * c.fx));
    assert_near(e, rho * s.b * s.b / (c.fx * c.fx), 0.05 * e);
    assert_true(std::hypot(s.u - c.cx, s.v - c.cy) < rho); // the true centre is nearer the principal point
}

void test_seed_targets(void **)
{
    // Seed camera, sigma 0.02, 10 points in a quadrant: the polynomial leaves
    // <= 0.02 px over that quadrant; the exact model <= 0.001 px.
    SimulateOpts o;
    o.camera = seed_camera();
    o.out = "build/test/simulate";
    o.grid = 21;
    std::filesystem::create_directories(o.out);
    const nlohmann::json j = simulate_study(o);
    std::ifstream f(o.out + "/summary.json");
    assert_true(nlohmann::json::parse(f) == j); // the file holds what the call returned
    const double poly = j["seed_case"]["quadrant_rms_px"], exact = j["failures"]["exact_model_worst_px"];
    const double depth = j["failures"]["depth_varies"]["quadrant_rms_px"];
    print_message(
        "seed case: poly %.5f px RMS over the quadrant; exact worst %.2g px; depth varies: poly %.4f px\n",
        poly, exact, depth);
    assert_true(poly <= 0.02);
    assert_true(exact <= 0.001);
    assert_true(depth > 5 * poly); // the polynomial ignores apparent size
    // every pair in the fit, as Gu 2012 fits them: docs/correction.md's 0.079 px at grid 41 (a robust fit
    // once left the pairs of other depths out and reported 0.062)
    assert_true(depth > 0.07 && depth < 0.09);
}

// A polynomial of the size Gu 2012 reports, about the principal point of a 1392 x 1040 frame.
Poly known_poly()
{
    Poly p;
    p.u0 = 695.5;
    p.v0 = 519.5;
    p.a = {-1.8e-7, -6.9e-8, -2.26e-7, 2.03e-4, 8.3e-5, 0.011};
    p.b = {-1e-7, -2e-7, -3e-8, 1e-4, 2e-4, 0.005};
    return p;
}

void test_fit_recovers_a_known_polynomial(void **)
{
    const Poly truth = known_poly();
    std::vector<Pair> P;
    for (int j = 0; j < 5; j++)
        for (int i = 0; i < 6; i++) {
            // all four quadrants, folded by Table 1
            const double ud = 40 + 260.0 * i, vd = 30 + 240.0 * j;
            double u, v;
            poly_correct_d(truth, ud, vd, u, v);
            P.push_back({u, v, ud, vd});
        }
    const PolyFitReport r = fit_poly(P, truth.u0, truth.v0);
    print_message("fit: rms u %.2g v %.2g px, loo %.2g px, condition %.3g\n", r.rms_u, r.rms_v, r.loo_rms,
                  r.condition);
    assert_true(r.rms_u < 1e-9 && r.rms_v < 1e-9 && r.loo_rms < 1e-8);
    for (size_t k = 0; k < 6; k++) {
        assert_near(r.poly.a[k], truth.a[k], 1e-9 + 1e-6 * std::fabs(truth.a[k]));
        assert_near(r.poly.b[k], truth.b[k], 1e-9 + 1e-6 * std::fabs(truth.b[k]));
    }
}

void test_fit_refuses_bad_sets(void **)
{
    std::vector<Pair> P;
    for (int i = 0; i < 5; i++) P.push_back({100.0 + i, 100, 100.2 + i, 100.1});
    expect_error([&] { fit_poly(P, 695.5, 519.5); }, "needs at least 6");
    P.clear();
    for (int i = 0; i < 12; i++) P.push_back({800.0 + 30 * i, 700, 800.1 + 30 * i, 700.1}); // one line
    expect_error([&] { fit_poly(P, 695.5, 519.5); }, "rank-deficient");
    P.clear();
    for (int i = 0; i < 12; i++)
        P.push_back({900.0 + 0.01 * i, 800 + 0.01 * (i % 3), 900.2, 800.2}); // one patch
    expect_error([&] { fit_poly(P, 695.5, 519.5); }, "rank-deficient");
    const char *path = "build/test/pairs_bad.csv";
    std::ofstream(path) << "u_ideal,v_ideal,u_measured,v_measured\n1,2,3,x\n";
    expect_error([&] { load_pairs_csv(path); }, "pairs_bad.csv: line 2: v_measured ('x') is not a number");
    std::ofstream(path) << "u,v\n";
    expect_error([&] { load_pairs_csv(path); }, "header must be");
    // a copied row is not a second observation (issue 21)
    std::ofstream(path) << "u_ideal,v_ideal,u_measured,v_measured\n1,2,3,4\n5,6,7,8\n# note\n1,2,3,4\n";
    expect_error([&] { load_pairs_csv(path); }, "pairs_bad.csv: line 5: the same pair as line 2");
}

// Issue 21: a wild row is left out by name, not fitted; too many are refused (exit 3 in the tool).
void test_fit_leaves_out_wild_pairs(void **)
{
    const Poly truth = known_poly();
    std::vector<Pair> P;
    uint32_t lcg = 12345;
    auto noise = [&] { // uniform, 0.005 px rms
        lcg = lcg * 1664525u + 1013904223u;
        return 0.005 * std::sqrt(12.0) * (double(lcg >> 8) / double(1u << 24) - 0.5);
    };
    for (int j = 0; j < 5; j++)
        for (int i = 0; i < 6; i++) {
            const double ud = 40 + 260.0 * i, vd = 30 + 240.0 * j;
            double u, v;
            poly_correct_d(truth, ud, vd, u, v);
            P.push_back({u + noise(), v + noise(), ud, vd, 2 + 6 * j + i});
        }
    const PolyFitReport clean = fit_poly(P, truth.u0, truth.v0);
    assert_int_equal(clean.rejected.size(), 0);
    std::vector<Pair> W = P;
    W[5].u_meas = 1e6;  // a typo: no bias is 1e6 px
    W[17].v_ideal += 2; // a mismatched pair, 2 px off
    const PolyFitReport r = fit_poly(W, truth.u0, truth.v0);
    print_message("wild pairs: %zu left out (%s / %s); loo rms %.4f px (clean %.4f)\n", r.rejected.size(),
                  r.rejected.size() > 0 ? r.rejected[0].why.c_str() : "",
                  r.rejected.size() > 1 ? r.rejected[1].why.c_str() : "", r.loo_rms, clean.loo_rms);
    assert_int_equal(r.rejected.size(), 2);
    assert_int_equal(r.rejected[0].line, 7);
    assert_int_equal(r.rejected[1].line, 19);
    assert_int_equal(r.points, 28);
    assert_true(r.loo_rms < 2 * clean.loo_rms);
    // the correction it gives, against the truth over the quadrant
    double worst = 0;
    for (double ud = 40; ud <= 1340; ud += 100)
        for (double vd = 30; vd <= 1000; vd += 100) {
            double u, v, tu, tv;
            poly_correct_d(r.poly, ud, vd, u, v);
            poly_correct_d(truth, ud, vd, tu, tv);
            worst = std::max(worst, std::hypot(u - tu, v - tv));
        }
    print_message("  the correction without them: worst %.4f px from the truth over the quadrant\n", worst);
    assert_true(worst < 0.02);
    // 7 of 30 bad: more than a fifth, refused with each named
    for (int k : {1, 9, 12, 22, 26}) W[size_t(k)].u_ideal -= 3;
    expect_error([&] { fit_poly(W, truth.u0, truth.v0); },
                 {"7 of 30 pairs disagree with the rest, more than 20 %",
                  "line 7: measured and ideal are 9.987e+05 px apart"});
    // pairs that follow no one correction (0.4 px of random scatter): refused on the leave-one-out rms
    W = P;
    for (Pair &q : W) q.u_ideal += 80 * noise(); // 0.4 px rms
    expect_error([&] { fit_poly(W, truth.u0, truth.v0); }, "the pairs do not follow one correction");
    // the studies' plain least squares (Gu 2012's fit) keeps every pair and has no gate
    const PolyFitReport plain = fit_poly(W, truth.u0, truth.v0, PolyFitLimits::plain());
    assert_int_equal(plain.points, 30);
    assert_int_equal(plain.rejected.size(), 0);
    assert_true(plain.loo_rms > 0.25);
}

// Gu 2012 §4.2 as `sphere sensitivity` runs it: stage errors of +-0.1 mm at 1 m are 0.36 px of ideal-point
// error at f 3600, which the plain fit absorbs into its coefficients; the exact model with K off by 0.1 % and
// 0.5 px stays under a thousandth of a pixel. (A robust fit here once refused the study: the scatter is the
// thing measured.)
void test_sensitivity_study(void **)
{
    SensitivityOpts o;
    o.camera = seed_camera();
    o.trials = 40;
    const SensitivityReport r = sensitivity_study(o);
    assert_int_equal(r.err_poly.size(), 40 * 81);
    auto rms = [](const std::vector<double> &e) {
        ErrorStats st;
        for (double x : e) st.add(x);
        return st.rms();
    };
    print_message(
        "sensitivity, 40 trials: poly %.4f px rms, exact %.2g px, exact with K error %.5f px; std a6 %.3f\n",
        rms(r.err_poly), rms(r.err_exact), rms(r.err_exact_k), r.a_std[5]);
    assert_true(rms(r.err_poly) > 0.15 &&
                rms(r.err_poly) < 0.4); // 0.256 px over 300 trials (docs/correction.md)
    assert_true(rms(r.err_exact) < 1e-9);
    assert_true(rms(r.err_exact_k) < 0.001);
    assert_true(r.a_std[5] > 0.1); // the constant term takes the stage error (0.28 px over 300 trials)
}

void test_round_trip_through_the_board_format(void **)
{
    // fit -> PARAMS.json -> fixed point -> the core's eq. 12 reproduces the
    // double correction within 0.001 px over the whole frame.
    const Camera c = seed_camera();
    std::vector<Pair> P;
    for (int j = 0; j < 4; j++)
        for (int i = 0; i < 5; i++) {
            const auto s = sphere_image(c, sphere_at(c, 720 + 160.0 * i, 540 + 150.0 * j, 1000), 20);
            P.push_back({s.u, s.v, s.eu, s.ev});
        }
    const PolyFitReport r = fit_poly(P, c.cx, c.cy);
    Params p;
    p.poly = r.poly;
    p.correction = "poly";
    const Params back = parse_params_json(params_to_json(p).dump(), "round-trip.json");
    const bc_params b = to_fixed(back);
    double worst = 0;
    for (int j = 0; j <= 20; j++)
        for (int i = 0; i <= 20; i++) {
            const double ud = 1391.0 * i / 20, vd = 1039.0 * j / 20;
            double u, v;
            poly_correct_d(r.poly, ud, vd, u, v);
            bc_q16_t uq, vq;
            assert_ok(bc_poly_correct(&b.poly, bc_q16_t(std::llround(ud * 65536)),
                                      bc_q16_t(std::llround(vd * 65536)), &uq, &vq));
            worst = std::max(worst, std::hypot(uq / 65536.0 - u, vq / 65536.0 - v));
        }
    print_message("round trip: worst %.6f px over the frame\n", worst);
    assert_true(worst <= 0.001);
}

void test_workflow_demo(void **)
{
    // The paper's whole workflow on rendered stage frames: poly beats the
    // ellipse centre on new positions, exact beats both.
    const WorkflowReport w = workflow_demo("build/test/workflow");
    std::ifstream f("build/test/workflow/summary.json");
    const nlohmann::json j = nlohmann::json::parse(f);
    const double r0 = j["uncorrected_rms_px"], r1 = j["poly_rms_px"], r2 = j["exact_rms_px"];
    assert_true(r1 == w.poly_rms_px && r2 == w.exact_rms_px &&
                w.fit.points == 20); // the file says what it measured
    assert_true(r1 < 0.5 * r0);
    assert_true(r2 < 0.01 && r2 < 0.2 * r1);
    const Params p = load_params_json("build/test/workflow/PARAMS.json");
    assert_true(p.poly.has_value());
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_conic_matches_notes),
        cmocka_unit_test(test_seed_targets),
        cmocka_unit_test(test_fit_recovers_a_known_polynomial),
        cmocka_unit_test(test_fit_refuses_bad_sets),
        cmocka_unit_test(test_fit_leaves_out_wild_pairs),
        cmocka_unit_test(test_sensitivity_study),
        cmocka_unit_test(test_round_trip_through_the_board_format),
        cmocka_unit_test(test_workflow_demo),
    };
    return cmocka_run_group_tests_name("correction", tests, nullptr, nullptr);
}
