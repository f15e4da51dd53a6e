// Line-scan calibration against ground truth: the independent POV-Ray sample
// (tests/data/povray/linescan_a), the readers' refusals, and a frame with a
// stripe missing.
#include <cmath>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "image_io.h"
#include "linescan.h"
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
    const CalibReport r = calibrate_linescan(fs, "none", false);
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
    // NOTES §3: on view-plane points the seed's DLT has rank 5, and the tool says so
    assert_int_equal(r.dlt_rank, 5);
    assert_true(!r.warnings.empty() && r.warnings[0].find("rank 5") != std::string::npos);
    // the reported 1 sigma is consistent with the actual error (within 4 sigma)
    assert_true(std::fabs(m.f - f) < 4 * r.sigma[0]);
    assert_true(std::fabs(m.u0 - u0) < 4 * r.sigma[1]);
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
}

void test_missing_stripe_named(void **)
{
    Image img = load_image(kDir + "/f000.pgm");
    // paint over the 6th stripe with the background level
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 610; x < 628; x++) img.data[y * img.width + x] = 215;
    expect_error([&] { find_stripes(img, 21, "f000.pgm"); }, "f000.pgm: sees 20 stripes, the pattern has 21");
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_povray_against_truth),
        cmocka_unit_test(test_readers_refuse_bad_input),
        cmocka_unit_test(test_missing_stripe_named),
    };
    return cmocka_run_group_tests_name("line-scan calibration", tests, nullptr, nullptr);
}
