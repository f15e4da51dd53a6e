// Line-scan calibration against ground truth: the independent POV-Ray sample
// (tests/data/povray/linescan_a) and the project's own renders (f 4000-5000,
// tilt up to 5 deg, distortion 5 px at the ends, 8 and 16 bit); the Monte
// Carlo check of the reported 1 sigma; Wang 2014's features and distortion;
// its eq. 20-24 against direct projection; the readers' refusals, and a frame
// with a stripe missing.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include <glog/logging.h>
#include <nlohmann/json.hpp>

#include "common/image_io.h"
#include "common/input.h"
#include "linescan/linescan.h"
#include "studies/linescan_sim.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using namespace ballcal;
using nlohmann::json;

namespace
{
const std::string kDir = "tests/data/povray/linescan_a";

void test_povray_against_truth(void **)
{
    const FrameSet fs = load_frames_json(kDir + "/frames.json");
    const CalibReport r = calibrate_linescan(fs, CalibOptions{});
    const json t = json::parse(std::ifstream(kDir + "/truth.json"));
    const LineScanModel &m = r.model;
    const double f = t["f_px"].get<double>(), u0 = t["u0"].get<double>();
    // the model's projection of the true crossings against their true images
    const TruthScore sc = score_linescan(m, t, "truth.json");
    const double rms = sc.rms_px, worst = sc.worst_px;
    const int n = sc.crossings;
    double rdiff = 0;
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            rdiff = std::max(rdiff, std::fabs(m.R[size_t(3 * i + k)] - t["R"][i][k].get<double>()));
    print_message("      POV-Ray: f %.3f (truth %.1f, %.4f%%), u0 %.3f (truth %.1f), |dR| %.2e, "
                  "true crossings reprojected %.4f px rms (worst %.4f, n %d); fit rms %.4f px\n",
                  m.f, f, 100 * std::fabs(m.f - f) / f, m.u0, u0, rdiff, rms, worst, n, r.rms);
    assert_near(m.f, f, 1e-4 * f); // f within 0.01 %
    assert_near(m.u0, u0, 0.5);
    assert_true(rms <= 0.010);
    assert_true(rdiff < 1e-3);
    // docs/geometry.md §2: on view-plane points Wang 2014's DLT has rank 5; the report says so (dlt_rank, the
    // summary line), and no warning repeats it on every valid run (issue 22)
    assert_int_equal(r.dlt_rank, 5);
    for (const auto &w : r.warnings) assert_null(std::strstr(w.c_str(), "rank"));
    // this sample's feature errors are systematic (the residual is many times the measured noise):
    // the tool says so, and the residual-scaled 1 sigma covers the actual error (within 4 sigma)
    bool said = false;
    for (const auto &w : r.warnings)
        said |= w.find("systematic feature or model errors") != std::string::npos;
    assert_true(said);
    assert_true(std::fabs(m.f - f) < 4 * r.sigma_residual[0]);
    assert_true(std::fabs(m.u0 - u0) < 4 * r.sigma_residual[1]);
}

void test_readers_refuse_bad_input(void **)
{
    expect_error([] { parse_pattern_json("{\"height\": 100, \"stripes\": []}", "p.json"); }, "stripe_width");
    expect_error(
        [] { parse_pattern_json("{\"height\": 100, \"stripe_width\": 1, \"stripes\": [1,2]}", "p.json"); },
        "4..4096 stripes");
    expect_error([] { parse_pattern_json("[", "p.json"); }, "not valid JSON");
    expect_error([] { parse_frames_json("{\"pattern\": 3}", kDir + "/x.json"); },
                 "pattern must be a file name");
    expect_error(
        [] {
            parse_frames_json("{\"pattern\": \"pattern.json\", \"frames\": [{\"image\": \"f000.pgm\"}]}",
                              kDir + "/x.json");
        },
        "frames[0]: needs stage_mm");
    // issue 21: a copy of a frame is not a second observation; a misspelt key is named
    expect_error(
        [] {
            parse_frames_json(
                R"({"pattern": "pattern.json", "frames": [{"image": "f000.pgm", "stage_mm": [0, 0, 0]},
                {"image": "./f000.pgm", "stage_mm": [1, 0, 0]}]})",
                kDir + "/x.json");
        },
        "frames[1]: the image ./f000.pgm is listed twice (frames[0] too)");
    expect_error([] { parse_frames_json(R"({"pattern": "pattern.json", "frame": []})", kDir + "/x.json"); },
                 "unknown key 'frame' (did you mean 'frames'?)");
    expect_error(
        [] {
            parse_frames_json(
                R"({"pattern": "pattern.json", "frames": [{"image": "f000.pgm", "stage": [0, 0, 0]}]})",
                kDir + "/x.json");
        },
        "frames[0]: unknown key 'stage' (did you mean 'stage_mm'?)");
    // linescan project: a point behind the camera, or at 1e308 mm, has no image
    std::filesystem::create_directories("build/test/ls_project");
    std::ofstream("build/test/ls_project/model.json")
        << R"({"model": "ballcal-linescan-v1", "width": 2048, "f_px": 4500, "u0_px": 1010,
              "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T_mm": [0, 0, 1000],
              "distortion": {"model": "none", "k1": 0, "k2": 0, "p2": 0}})";
    const std::string mp = "build/test/ls_project/model.json";
    const LineScanModel m = model_from_json(parse_json_input(read_input_file(mp), mp), mp);
    expect_error([&] { project_points(m, json::parse(R"({"points_mm": [[0, 0, 0], [0, 0, -1005]]})"), "points.json"); },
                 "points.json: points_mm[1] is -5.000000 mm in front of the camera (behind it or on its plane)");
    expect_error([&] { project_points(m, json::parse(R"({"points_mm": [[1e308, 0, 0]]})"), "points.json"); },
                 "points_mm[0] is not within +-1e7 mm");
    const LineProjection p = project_points(m, json::parse(R"({"points_mm": [[0, 0, 0], [10, 0, 0]]})"), "p.json");
    assert_int_equal(p.u.size(), 2);
    assert_near(p.u[0], 1010, 1e-9);         // on the axis: u0
    assert_near(p.u[1], 1010 + 45, 1e-9);    // 10 mm at 1000 mm: f x 0.01
    assert_near(p.plane_distance_mm[1], 0, 1e-9);
}

// Issue 21: degenerate data is refused (exit 3) with what to add, not fitted; a frame that disagrees
// with the others is left out by name, and a solve that would need to leave out too many is refused.
void test_degenerate_data_refused(void **)
{
    LineSimSpec s;
    s.lines = 4;
    const CalibOptions o;
    // every frame at one position; then a stage that moves only within the pattern's plane
    s.stages_mm.assign(4, {0, 0, 0});
    SimSet one = simulate_obs(s, 3);
    expect_error([&] { calibrate_linescan_obs(one.fs, one.obs, s.width, o); },
                 "every frame is at one stage position (0.000000, 0.000000, 0.000000 mm)");
    s.stages_mm = {{-90, -30, 0}, {0, -30, 0}, {90, 10, 0}, {0, 10, 0}};
    one = simulate_obs(s, 3);
    expect_error([&] { calibrate_linescan_obs(one.fs, one.obs, s.width, o); },
                 "every crossing lies on one line of the view plane");
    // the minimum: two frames at two depths
    s.stages_mm = {{-90, -30, 0}, {0, -10, -100}};
    one = simulate_obs(s, 3);
    CalibReport r = calibrate_linescan_obs(one.fs, one.obs, s.width, o);
    TruthScore sc = score_linescan(r.model, one.truth, "simulated truth");
    print_message("      2 frames at 2 depths: f %+.4f%% (1 sigma %.2f px), true crossings %.4f px rms\n",
                  sc.f_error_percent, r.sigma[0], sc.rms_px);
    assert_true(std::fabs(sc.f_error_percent) < 0.05 && sc.rms_px < 0.02);

    // the default 27 frames, then wrong stage positions in the frame list
    s.stages_mm.clear();
    const SimSet ss = simulate_obs(s, 3);
    SimSet bad = ss;
    bad.fs.frames[5].stage_mm[0] += 1e5;
    r = calibrate_linescan_obs(bad.fs, bad.obs, s.width, o);
    sc = score_linescan(r.model, ss.truth, "simulated truth");
    print_message("      a frame at +1e5 mm: left out (%s), true crossings %.4f px rms\n",
                  r.rejected.empty() ? "none" : r.rejected[0].why.c_str(), sc.rms_px);
    assert_int_equal(r.rejected.size(), 1);
    assert_int_equal(r.rejected[0].frame, 5);
    assert_true(r.rejected[0].image.find("f005") != std::string::npos);
    assert_true(sc.rms_px <= 0.010);
    bad = ss;
    for (size_t i : {2, 14, 23}) bad.fs.frames[i].stage_mm[0] += 2;
    r = calibrate_linescan_obs(bad.fs, bad.obs, s.width, o);
    assert_int_equal(r.rejected.size(), 3);
    CalibOptions strict;
    strict.max_rejected_share = 0.1;
    expect_error([&] { calibrate_linescan_obs(bad.fs, bad.obs, s.width, strict); },
                 "3 of 27 frames disagree with the rest, more than 10 %");
    // more than a fifth of the frames: refused, every one named
    for (size_t i : {5, 9, 20}) bad.fs.frames[i].stage_mm[0] += 50;
    expect_error([&] { calibrate_linescan_obs(bad.fs, bad.obs, s.width, o); },
                 {"6 of 27 frames disagree with the rest, more than 20 %", "(simulated)/f014.pgm: residual"});
    // the pattern file twice its size
    bad = ss;
    bad.fs.pattern.height *= 2;
    for (auto &st : bad.fs.pattern.stripes) st = {2 * st[0], 2 * st[1]};
    expect_error([&] { calibrate_linescan_obs(bad.fs, bad.obs, s.width, o); },
                 {"px rms (over 0.5 px, worst", "check pattern.json's dimensions (mm)"});
}

void test_missing_stripe_named(void **)
{
    Image img = load_image(kDir + "/f000.pgm");
    // paint over the 6th stripe with the background level
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 610; x < 628; x++) img.data[y * img.width + x] = 215;
    expect_error([&] { find_stripes(img, 21, "f000.pgm"); }, "f000.pgm: sees 20 stripes, the pattern has 21");
}

// The project's renders: calibrated from the in-memory frames, scored against their truth.
TruthScore own_render(LineSimSpec s, uint64_t seed, const CalibOptions &o, CalibReport *rep = nullptr)
{
    const SimSet ss = simulate_obs(s, seed);
    const CalibReport r = calibrate_linescan_obs(ss.fs, ss.obs, s.width, o);
    if (rep) *rep = r;
    return score_linescan(r.model, ss.truth, "simulated truth");
}

void test_own_renders_against_truth(void **)
{
    struct Case {
        double f, u0, rx, ry, rz, end_px;
        int bits;
    } cases[] = {
        {4500, 1010, 1.0, -0.5, 0.7, 5, 8},  // the default render
        {4000, 1040, 0.5, 5.0, 2.0, -5, 16}, // the pattern tilted 5 deg against the line, 16 bit
        {5000, 1000, -1.0, -3.0, -1.5, 5, 8},
    };
    for (const Case &c : cases) {
        LineSimSpec s;
        s.f = c.f;
        s.u0 = c.u0;
        s.bits = c.bits;
        s.T_mm = {-100, -45, 1100 * c.f / 4500}; // the same field of view
        s.rotate_about_target({c.rx, c.ry, c.rz});
        s.set_end_distortion(c.end_px);
        CalibReport r;
        const TruthScore sc = own_render(s, 5, CalibOptions{}, &r);
        print_message(
            "      own render f %.0f tilt %.1f deg, %d bit, %+.0f px at the end: f %+.5f%%, u0 %+.4f px, "
            "true crossings %.4f px rms (worst %.4f); fit rms %.4f, noise %.4f px\n",
            c.f, c.ry, c.bits, c.end_px, sc.f_error_percent, sc.u0_error_px, sc.rms_px, sc.worst_px, r.rms,
            r.feature_noise_px);
        assert_true(std::fabs(sc.f_error_percent) <= 0.01);
        assert_true(std::fabs(sc.u0_error_px) <= 0.5);
        assert_true(sc.rms_px <= 0.010);
        assert_int_equal(sc.crossings, 27 * 21);
        assert_int_equal(r.outliers, 0);
        // the distortion is recovered, not absorbed: k1 against the render's
        assert_near(r.model.k1, s.k1, 0.05 * std::fabs(s.k1));
    }
}

// Stripe centres against their true images from sharp focus to the default blur. A sharp stripe's
// darkness centroid errs with the pixel phase (0.011 px rms at blur 0, 0.006 px at 0.2 px, noise-free);
// the estimator blends to the edges' mean there, which is exact for sharp edges.
void test_stripe_centres_sharp_to_blurred(void **)
{
    for (double blur : {0.0, 0.15, 0.3, 0.45, 0.6, 0.8}) {
        LineSimSpec s;
        s.blur_px = blur;
        const SimSet ss = simulate_obs(s, 11);
        double s2 = 0, worst = 0;
        int n = 0;
        for (size_t i = 0; i < ss.obs.size(); i++)
            for (size_t k = 0; k < ss.obs[i].stripes.size(); k++) {
                const double e = ss.obs[i].stripes[k].center - ss.truth["frames"][i][k]["u"].get<double>();
                s2 += e * e;
                worst = std::max(worst, std::fabs(e));
                n++;
            }
        const double rms = std::sqrt(s2 / n);
        print_message("      blur %.2f px: stripe centres against truth %.4f px rms (worst %.4f, n %d)\n",
                      blur, rms, worst, n);
        assert_int_equal(n, 27 * 21);
        assert_true(rms <= 0.004);
    }
}

void test_monte_carlo_sigma(void **)
{
    LineSimSpec s;
    s.set_end_distortion(5);
    const McResult mc = linescan_monte_carlo(s, 100, "radial", false);
    for (size_t i = 0; i < mc.names.size(); i++) {
        const double q = mc.predicted[i] / mc.observed[i];
        print_message("      %-6s predicted %.4g observed %.4g ratio %.3f\n", mc.names[i].c_str(),
                      mc.predicted[i], mc.observed[i], q);
        assert_true(q > 0.8 && q < 1.2); // within 20 %
    }
    const double q = mc.proj_predicted / mc.proj_observed;
    print_message(
        "      projection at the centre: predicted %.5f observed %.5f px (ratio %.3f); f bias %.4f px\n",
        mc.proj_predicted, mc.proj_observed, q, mc.bias[0]);
    assert_true(q > 0.8 && q < 1.2);
    // what is left systematic (the mean estimate against the truth) is below one calibration's noise
    print_message("      bias: f %.4f px, u0 %.4f px\n", mc.bias[0], mc.bias[1]);
    assert_true(std::fabs(mc.bias[0]) < mc.observed[0]);
    assert_true(std::fabs(mc.bias[1]) < mc.observed[1]);
}

void test_paper_features_and_distortion(void **)
{
    // parallel (no tilt, no distortion): Wang 2014's eq. 3 is exact and both feature sets agree
    LineSimSpec s;
    s.rotate_about_target({0, 0, 0});
    const TruthScore p0 = own_render(s, 9, calib_options("paper", "none")),
                     e0 = own_render(s, 9, calib_options("exact", "none"));
    print_message("      parallel: paper %.4f px, exact %.4f px\n", p0.rms_px, e0.rms_px);
    assert_true(p0.rms_px < 0.003 && e0.rms_px < 0.003);
    // tilted 5 deg: eq. 3's error shows; the exact features do not move
    s.rotate_about_target({0, 5, 0});
    const TruthScore p5 = own_render(s, 9, calib_options("paper", "none")),
                     e5 = own_render(s, 9, calib_options("exact", "none"));
    print_message("      tilt 5 deg: paper %.4f px, exact %.4f px\n", p5.rms_px, e5.rms_px);
    assert_true(p5.rms_px > 3 * e5.rms_px);
    assert_true(e5.rms_px < 0.003);
    // Wang 2014's eq. 11 by its Fig. 3 iteration: runs, recovers the distortion's size, and says what it is
    s.set_end_distortion(5);
    CalibReport r;
    const TruthScore d = own_render(s, 9, calib_options("exact", "paper"), &r);
    print_message("      --distortion paper: f %+.4f%%, u0 %+.3f px, %.4f px rms; k0 %.4f (render %.4f)\n",
                  d.f_error_percent, d.u0_error_px, d.rms_px, r.model.k1, s.k1);
    assert_true(d.rms_px < 0.05);
    assert_string_equal(r.model.distortion.c_str(), "paper");
    bool said = false;
    for (const auto &w : r.warnings) said |= w.find("Fig. 3 iteration") != std::string::npos;
    assert_true(said);
}

void test_render_truth_is_the_model(void **)
{
    // the renderer's truth is its camera's projection of the crossings, and the crossings are on the
    // view plane and on their stripes
    LineSimSpec s;
    s.set_end_distortion(4);
    s.fill_defaults();
    const LineScanModel m = s.model();
    const SimFrame fr = render_linescan_frame(s, s.stages_mm[13], 3);
    assert_int_equal(fr.truth.size(), 21);
    for (size_t i = 0; i < fr.truth.size(); i++) {
        const SimCrossing &c = fr.truth[i];
        assert_near(m.project(c.world_mm), c.u, 1e-9);
        assert_near(m.plane_distance(c.world_mm), 0, 1e-9);
        const auto &st = s.pattern.stripes[i];
        const double x = c.world_mm[0] - s.stages_mm[13][0];
        assert_near(x, st[0] + (st[1] - st[0]) * c.pattern_y / s.pattern.height, 1e-9);
    }
    // 16 bit: the same scene, 256 times the levels
    LineSimSpec s16 = s;
    s16.bits = 16;
    s16.noise_dn = 0;
    s.noise_dn = 0;
    const SimFrame a = render_linescan_frame(s, s.stages_mm[0], 1),
                   b = render_linescan_frame(s16, s.stages_mm[0], 1);
    for (uint32_t x = 0; x < a.image.width; x += 97)
        assert_near(double(b.image.at(x, 0)) / 256, a.image.at(x, 0), 0.51);
}

void test_seed_parallelism_formulas(void **)
{
    // eq. 20 and 24 agree with direct projection; eq. 23 as printed ((1 - cos)^2) does not: the direct
    // error is 1 - cos theta, which is also what eq. 22 gives at phi = psi = 0
    const nlohmann::json j = linescan_parallelism("", true);
    for (const auto &r : j["translation"])
        assert_near(r["eq20_percent"].get<double>(), r["direct_percent"].get<double>(), 1e-3);
    for (const auto &r : j["rotation"]) {
        assert_near(r["eq24_percent"].get<double>(), r["direct_phi_psi_percent"].get<double>(), 1e-3);
        const double d = r["direct_theta_percent"].get<double>(),
                     c = r["one_minus_cos_percent"].get<double>();
        assert_near(d, c, 0.02 * c + 1e-9);
        if (r["angle_deg"].get<double>() >= 2) assert_true(r["eq23_percent"].get<double>() < 0.01 * d);
    }
}

} // namespace

int main()
{
    FLAGS_minloglevel = google::GLOG_FATAL; // the tool reports a rank-deficient covariance itself
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_povray_against_truth),
        cmocka_unit_test(test_readers_refuse_bad_input),
        cmocka_unit_test(test_missing_stripe_named),
        cmocka_unit_test(test_degenerate_data_refused),
        cmocka_unit_test(test_own_renders_against_truth),
        cmocka_unit_test(test_stripe_centres_sharp_to_blurred),
        cmocka_unit_test(test_monte_carlo_sigma),
        cmocka_unit_test(test_paper_features_and_distortion),
        cmocka_unit_test(test_render_truth_is_the_model),
        cmocka_unit_test(test_seed_parallelism_formulas),
    };
    return cmocka_run_group_tests_name("line-scan calibration", tests, nullptr, nullptr);
}
