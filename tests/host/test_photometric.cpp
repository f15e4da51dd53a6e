// Host tests: spheres as a bench shows them. A POV-Ray frame of lamp-lit matte spheres
// (tests/data/povray/lamp_a): the core flags the shading it cannot measure, and the photometric
// refinement recovers the centres against the renderer's truth. The flat POV-Ray sample stays
// where it was under the refinement. Bit depth detection of 16-bit containers.
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>

#include "host_test_util.h"

#include "common/camera.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "sphere/photometric.h"

using namespace ballcal;

namespace
{

struct Score {
    double rms = 0, worst = 0;
    size_t n = 0;
};

Score score(const FrameOut &fo, const nlohmann::json &truth)
{
    Score s;
    double s2 = 0;
    for (const auto &sp : fo.spheres) {
        double best = 1e9;
        for (const auto &t : truth["spheres"])
            best = std::min(best,
                            std::hypot(t["proj"][0].get<double>() - sp.u, t["proj"][1].get<double>() - sp.v));
        s2 += best * best;
        s.worst = std::max(s.worst, best);
        s.n++;
    }
    s.rms = s.n ? std::sqrt(s2 / double(s.n)) : 0;
    return s;
}

// A POV-Ray case: its frame, camera (exact correction), truth, and the core's result.
struct Case {
    Image img;
    Params dp;
    nlohmann::json truth;
    FrameOut fo;
    std::unique_ptr<bc_workspace> ws; // the frame's thresholds
};

Case load_case(const std::string &frame, const std::string &camera, const std::string &truth)
{
    Case c;
    c.img = load_image(frame);
    c.dp.camera = load_camera_yaml(camera);
    c.dp.correction = "exact";
    std::ifstream f(truth);
    c.truth = nlohmann::json::parse(f);
    c.ws = std::make_unique<bc_workspace>();
    c.fo = detect_fixed(c.img, to_fixed(c.dp), *c.ws);
    return c;
}

void test_lamp_flagged_then_refined(void **)
{
    const std::string dir = "tests/data/povray/lamp_a/";
    Case c = load_case(dir + "frame.png", dir + "camera.yaml", dir + "truth.json");
    FrameOut &fo = c.fo;
    const Image &img = c.img;
    const Params &dp = c.dp;
    const nlohmann::json &truth = c.truth;
    assert_int_equal(fo.spheres.size(), truth["spheres"].size());
    const Score before = score(fo, truth);
    for (const auto &s : fo.spheres) assert_true(s.flags & BC_FLAG_SHADED); // the core says what it cannot do
    for (auto &s : fo.spheres) {
        const PhotoFit f = refine_photometric(img, *dp.camera, s, *c.ws);
        assert_true(f.ok);
        assert_true(f.rms_dn < 1.3 * f.noise_dn + 0.5);    // the model explains the pixels
        assert_true(f.sigma_px > 0.5 && f.sigma_px < 0.8); // 0.6 px blur and the pixel's box
        apply_photometric(f, *dp.camera, 0, s);
        assert_int_equal(s.flags & ~BC_FLAGS_INFO, 0);
    }
    const Score after = score(fo, truth);
    print_message("lamp_a: core rms %.4f px (flagged shaded), photometric rms %.4f px worst %.4f px\n",
                  before.rms, after.rms, after.worst);
    assert_true(before.rms > 0.08);
    assert_true(after.rms <= 0.012);
    assert_true(after.worst <= 0.02);
}

void test_flat_sample_unchanged(void **)
{
    // Flat discs: the shaded-sphere model reduces to a flat one and must not move good centres.
    const std::string dir = "tests/data/povray/";
    Case c = load_case(dir + "spheres_a.png", dir + "spheres_a.camera.yaml", dir + "spheres_a.truth.json");
    FrameOut &fo = c.fo;
    const Image &img = c.img;
    const Params &dp = c.dp;
    // The first four of the ten spheres (raster order): each refinement costs about 10 s under the
    // sanitizers. make povray-check refines every sphere of its 14 bench cases, flat ones among them.
    assert_true(fo.spheres.size() >= 4);
    fo.spheres.resize(4);
    const Score before = score(fo, c.truth);
    for (auto &s : fo.spheres) {
        assert_int_equal(s.flags, 0);
        const PhotoFit f = refine_photometric(img, *dp.camera, s, *c.ws);
        assert_true(f.ok);
        apply_photometric(f, *dp.camera, 0, s);
        assert_int_equal(s.flags, 0);
    }
    const Score after = score(fo, c.truth);
    print_message("spheres_a, %zu spheres: core rms %.4f px, photometric rms %.4f px worst %.4f px\n",
                  fo.spheres.size(), before.rms, after.rms, after.worst);
    assert_true(after.rms <= 0.008);
}

void test_bit_depth_of_16bit_data(void **)
{
    // 12-bit data in a 16-bit container is 12-bit data; --bits refuses what does not fit.
    Image img;
    img.width = img.height = 8;
    img.bits = 16;
    img.data.assign(128, 0);
    const uint16_t v = 4000;
    std::memcpy(&img.data[10], &v, 2);
    assert_int_equal(significant_bits(img), 12);
    set_bits(img, 12, "m12.png");
    assert_int_equal(img.bits, 12);
    img.bits = 16;
    expect_error([&] { set_bits(img, 10, "m12.png"); }, "m12.png: pixel (5, 0) is 4000, above --bits 10");
    img.data.assign(128, 0);
    assert_int_equal(significant_bits(img), 9); // the core's least for 16-bit storage
    Image eight;
    eight.width = eight.height = 8;
    eight.data.assign(64, 200);
    assert_int_equal(significant_bits(eight), 8);
    expect_error([&] { set_bits(eight, 12, "e.png"); }, "e.png: is 8-bit data");
}

} // namespace

int main()
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_lamp_flagged_then_refined),
        cmocka_unit_test(test_flat_sample_unchanged),
        cmocka_unit_test(test_bit_depth_of_16bit_data),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
