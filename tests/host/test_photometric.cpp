// Host tests: spheres as a bench shows them. A POV-Ray frame of lamp-lit matte spheres
// (tests/data/povray/lamp_a): the core flags the shading it cannot measure, and the photometric
// refinement recovers the centres against the renderer's truth, with a 1 sigma that the truth bears out.
// The flat POV-Ray sample stays where it was under the refinement. The refinement's trust: its noise is
// the background's even with an object in the band, it clears no geometry flag, and a fit that does not
// explain the pixels is refused. `sphere detect` refines by itself (--refine auto). Bit depth detection
// of 16-bit containers.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>

#include "host_test_util.h"

#include <nlohmann/json.hpp>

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

// The nearest truth's offset (u, v) of a sphere, px.
std::array<double, 2> offset(const SphereOut &sp, const nlohmann::json &truth)
{
    std::array<double, 2> best{1e9, 1e9};
    for (const auto &t : truth["spheres"]) {
        const double du = sp.u - t["proj"][0].get<double>(), dv = sp.v - t["proj"][1].get<double>();
        if (std::hypot(du, dv) < std::hypot(best[0], best[1])) best = {du, dv};
    }
    return best;
}

// The error over the stated covariance: sqrt(e^T C^-1 e), 2-D (beyond 3 for 1.1 % of a normal's draws).
double z_score(const std::array<double, 2> &e, const std::array<double, 3> &c)
{
    const double det = c[0] * c[2] - c[1] * c[1];
    return std::sqrt((c[2] * e[0] * e[0] - 2 * c[1] * e[0] * e[1] + c[0] * e[1] * e[1]) / det);
}

// A sphere's (JSON, from sphere detect) distance to the nearest truth, px.
double truth_distance(const nlohmann::json &s, const nlohmann::json &truth)
{
    double e = 1e9;
    for (const auto &t : truth["spheres"])
        e = std::min(e, std::hypot(s["u"].get<double>() - t["proj"][0].get<double>(),
                                   s["v"].get<double>() - t["proj"][1].get<double>()));
    return e;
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
    double zmax = 0;
    for (auto &s : fo.spheres) {
        const PhotoFit f = refine_photometric(img, *dp.camera, s, *c.ws);
        assert_true(f.ok);
        assert_true(f.rms_dn < 1.3 * f.noise_dn + 0.5);    // the model explains the pixels
        assert_true(f.sigma_px > 0.5 && f.sigma_px < 0.8); // 0.6 px blur and the pixel's box
        assert_true(f.noise_dn > 1.3 && f.noise_dn < 1.7); // the renderer's 1.5 DN
        {
            // an applied refinement clears the outline's quality flags (poor_fit too: the centre no longer
            // rests on the outline's points) and keeps its geometry ones
            SphereOut t = s;
            t.flags |= BC_FLAG_POOR_FIT | BC_FLAG_MODEL_MISMATCH | BC_FLAG_PARTIAL_ARC;
            assert_true(apply_photometric(f, *dp.camera, 0, t));
            assert_int_equal(t.flags & ~BC_FLAGS_INFO, BC_FLAG_PARTIAL_ARC);
        }
        assert_true(apply_photometric(f, *dp.camera, 0, s));
        assert_int_equal(s.flags & ~BC_FLAGS_INFO, 0);
        assert_true(s.path == SpherePath::photometric);
        // the stated 1 sigma: a few thousandths of a pixel, and the truth within 4.5 of it
        assert_true(f.center_sigma_px > 0.002 && f.center_sigma_px < 0.02);
        zmax = std::max(zmax, z_score(offset(s, truth), s.center_cov));
    }
    const Score after = score(fo, truth);
    print_message("lamp_a: core rms %.4f px (flagged shaded), photometric rms %.4f px worst %.4f px, "
                  "largest error over its 1 sigma %.2f\n",
                  before.rms, after.rms, after.worst, zmax);
    assert_true(before.rms > 0.08);
    assert_true(after.rms <= 0.012);
    assert_true(after.worst <= 0.02);
    assert_true(zmax < 4.5);
}

void test_flat_sample_unchanged(void **)
{
    // Flat discs: the shaded-sphere model reduces to a flat one and must not move good centres.
    const std::string dir = "tests/data/povray/";
    Case c = load_case(dir + "spheres_a.png", dir + "spheres_a.camera.yaml", dir + "spheres_a.truth.json");
    FrameOut &fo = c.fo;
    const Image &img = c.img;
    const Params &dp = c.dp;
    assert_int_equal(fo.spheres.size(), 10);
    const Score before = score(fo, c.truth);
    double z2 = 0;
    for (auto &s : fo.spheres) {
        assert_int_equal(s.flags, 0);
        const PhotoFit f = refine_photometric(img, *dp.camera, s, *c.ws);
        assert_true(f.ok);
        assert_true(apply_photometric(f, *dp.camera, 0, s));
        assert_int_equal(s.flags, 0);
        const double z = z_score(offset(s, c.truth), s.center_cov);
        assert_true(z < 4.5);
        z2 += z * z;
    }
    const Score after = score(fo, c.truth);
    // E z^2 = 2 for a 2-D normal: a stated sigma far too large (or small) shows in the mean
    const double mz2 = z2 / double(fo.spheres.size());
    print_message("spheres_a, %zu spheres: core rms %.4f px, photometric rms %.4f px worst %.4f px, "
                  "mean (error / 1 sigma)^2 %.2f (2 for a normal)\n",
                  fo.spheres.size(), before.rms, after.rms, after.worst, mz2);
    assert_true(after.rms <= 0.008);
    assert_true(mz2 > 0.5 && mz2 < 5);
}

// lamp_a with a dim object (below the frame's threshold: not foreground) drawn across the band of sphere
// 0, outside its outline over 90 degrees, and the inside of sphere 1 painted with a +-25 DN checkerboard.
void test_trust_not_talked_round(void **)
{
    const std::string dir = "tests/data/povray/lamp_a/";
    Case c = load_case(dir + "frame.png", dir + "camera.yaml", dir + "truth.json");
    Image img = c.img;
    const SphereOut s0 = c.fo.spheres[0], s1 = c.fo.spheres[1];
    const uint32_t thr = c.ws->threshold, bg = img.at(uint32_t(s0.ecx + s0.ea + 12), uint32_t(s0.ecy));
    assert_true(thr > bg + 20);
    int drawn = 0;
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 0; x < img.width; x++) {
            const double dx = x - s0.ecx, dy = y - s0.ecy, r = std::hypot(dx, dy), a = std::atan2(dy, dx);
            if (r > s0.ea + 1.5 && r < s0.ea + 9 && std::fabs(a - 0.3) < M_PI / 4) {
                img.data[y * img.width + x] =
                    uint8_t(std::min<uint32_t>(img.at(x, y) + (thr - bg) * 2 / 3, 255));
                drawn++;
            }
            const double ex = x - s1.ecx, ey = y - s1.ecy;
            if (std::hypot(ex, ey) < s1.ea - 1.5) {
                const int v = int(img.at(x, y)) + (((x / 2) + (y / 2)) % 2 ? 25 : -25);
                img.data[y * img.width + x] = uint8_t(std::clamp(v, 0, 255));
            }
        }
    assert_true(drawn > 200);
    // sphere 0: the noise is the background's (1.5 DN), not the object's; the fit either explains the
    // pixels and is right, or is refused
    SphereOut a = s0;
    a.flags |= BC_FLAG_PARTIAL_ARC | BC_FLAG_MERGED; // geometry flags: a refinement never clears them
    const PhotoFit f0 = refine_photometric(img, *c.dp.camera, a, *c.ws);
    assert_true(f0.ok);
    print_message("object in the band: noise %.2f DN (truth 1.5), residual %.2f DN, worst sector %.2f DN\n",
                  f0.noise_dn, f0.rms_dn, f0.worst_sector_rms_dn);
    assert_true(f0.noise_dn > 1.3 && f0.noise_dn < 1.7);
    const bool applied = apply_photometric(f0, *c.dp.camera, 0, a);
    assert_true(a.flags & BC_FLAG_PARTIAL_ARC);
    assert_true(a.flags & BC_FLAG_MERGED);
    if (applied) {
        assert_false(a.flags & BC_FLAG_SHADED);
        const std::array<double, 2> e = offset(a, c.truth);
        assert_true(std::hypot(e[0], e[1]) < 0.02);
    } else {
        assert_true(a.flags & BC_FLAG_SHADED);
        assert_true(a.photo_why.find("refused") != std::string::npos);
    }
    // sphere 1: a texture the model cannot explain: refused, the core's centre and flags kept
    SphereOut b = s1;
    const PhotoFit f1 = refine_photometric(img, *c.dp.camera, b, *c.ws);
    assert_true(f1.ok);
    assert_false(photometric_explains(f1, nullptr));
    assert_false(apply_photometric(f1, *c.dp.camera, 0, b));
    assert_int_equal(b.flags, s1.flags);
    assert_true(b.u == s1.u && b.v == s1.v);
    assert_true(b.path == SpherePath::core);
    assert_true(b.photo_why.find("refused") != std::string::npos);
}

// sphere detect refines by itself with a camera (--refine auto), and says which path each centre took.
void test_detect_refines_by_itself(void **)
{
    const std::string dir = "tests/data/povray/lamp_a/";
    const std::string f = dir + "frame.png", cam = " --camera " + dir + "camera.yaml";
    const auto spheres = [](const Run &r) {
        assert_int_equal(r.code, 0);
        return nlohmann::json::parse(r.out.substr(0, r.out.find('\n')));
    };
    const nlohmann::json a = spheres(run("sphere detect " + f + cam + " --json"));
    assert_int_equal(a["spheres"].size(), 6);
    assert_int_equal(a["rejected"].size(), 0);
    for (const auto &s : a["spheres"]) {
        assert_string_equal(s["path"].get<std::string>().c_str(), "photometric");
        assert_true(s["flags"].empty());
        assert_true(s["center_sigma_px"].get<double>() > 0.002);
        assert_true(s["photometric"]["ok"].get<bool>());
    }
    const nlohmann::json n = spheres(run("sphere detect " + f + cam + " --refine none --json"));
    assert_int_equal(n["rejected"].size(), 6);
    for (const auto &s : n["spheres"]) {
        assert_string_equal(s["path"].get<std::string>().c_str(), "core");
        assert_false(s.contains("photometric"));
    }
    // without a camera, auto is the core's answer
    const nlohmann::json nc = spheres(run("sphere detect " + f + " --json"));
    for (const auto &s : nc["spheres"]) assert_string_equal(s["path"].get<std::string>().c_str(), "core");
    expect(run("sphere detect --help"), 0, "auto (default)");
}

// A 3 px blur (review of session 19): the refinement moved centres by up to 1.7 px with a stated 1 sigma of
// up to 5 px, and they were trusted. A refined centre that moves more than 1 px, or states a 1 sigma above
// 0.05 px, is refused: the core's centre and flags stay, and the record says why.
void test_refinement_bounded(void **)
{
    const std::string d = "build/test/photometric_blur3";
    std::filesystem::create_directories(d);
    assert_int_equal(run("sphere render --random 12 --blur 3 --noise 2 --seed 2 -o " + d + "/f.pgm --truth " +
                         d + "/f.json")
                         .code,
                     0);
    const Run r = run("sphere detect " + d + "/f.pgm --camera " + d + "/f.camera.yaml --json");
    assert_int_equal(r.code, 0);
    const nlohmann::json j = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')));
    int refused = 0;
    for (const auto &s : j["spheres"]) {
        if (s.contains("photometric") && s["photometric"].contains("why") &&
            s["photometric"]["why"].get<std::string>().find("its centre moved") != std::string::npos)
            refused++;
        if (s["path"] == "photometric") {
            // the fit's 1 sigma within 0.1 px and 1 % of the radius; the stated one adds the lighting
            // model's 0.15 of the move
            const double shift = s["photometric"]["shift_px"].get<double>(),
                         fit = std::min(0.1, 0.01 * s["ellipse"]["b"].get<double>());
            assert_true(s["center_sigma_px"].get<double>() <= std::hypot(fit, 0.15 * shift) + 1e-4);
            assert_true(shift <= 1.0);
        }
    }
    print_message("blur 3 px: %d of %zu refinements refused by the bounds\n", refused, j["spheres"].size());
    assert_true(refused >= 1);
}

// A centre whose 1 sigma is above the core's 0.02 px / 3 (12 DN of noise on 170 DN discs: 0.017-0.023 px):
// the core's answer flags it imprecise; the host without a camera keeps the core's centre, clears the flag
// and states the 1 sigma with the shading pull the core's test cannot exclude (6.5 px x the harmonic's
// 1 sigma); with a camera it refines it (most of the 8 here), each refined centre within 5 of its 1 sigma of
// the truth, and the others say why not.
void test_imprecise_paths(void **)
{
    const std::string d = "build/test/photometric_imprecise";
    std::filesystem::create_directories(d);
    assert_int_equal(
        run("sphere render --random 8 --width 800 --height 600 --fx 900 --noise 12 --seed 5 -o " + d + "/f.pgm --truth " +
            d + "/f.json")
            .code,
        0);
    const auto detect = [&](const std::string &opt) {
        const Run r = run("sphere detect " + d + "/f.pgm --json" + opt);
        assert_int_equal(r.code, 0);
        return nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["spheres"];
    };
    nlohmann::json truth;
    std::ifstream(d + "/f.json") >> truth;
    const auto error = [&](const nlohmann::json &s) {
        double best = 1e30;
        for (const auto &t : truth["spheres"])
            best = std::min(best, std::hypot(s["u"].get<double>() - t["proj"][0].get<double>(),
                                             s["v"].get<double>() - t["proj"][1].get<double>()));
        return best;
    };
    const auto has = [](const nlohmann::json &s, const char *flag) {
        for (const auto &f : s["flags"])
            if (f == flag) return true;
        return false;
    };
    const nlohmann::json none = detect(" --refine none"), host = detect(""),
                         cam = detect(" --camera " + d + "/f.camera.yaml");
    assert_int_equal(none.size(), 8);
    assert_int_equal(host.size(), 8);
    int refined = 0, shaded = 0;
    double worst = 0;
    for (size_t k = 0; k < none.size(); k++) {
        const double sn = none[k]["center_sigma_px"].get<double>(), sh = host[k]["center_sigma_px"].get<double>();
        assert_true(sn > 0.005);
        assert_true(has(none[k], "imprecise"));
        // the interior rise's harmonic at 3 sigma of its noise on a flat disc: flagged shaded, which no 1 sigma
        // clears (at 12 DN of noise, 1 of the 8)
        if (has(none[k], "shaded")) {
            assert_true(has(host[k], "shaded"));
            shaded++;
            continue;
        }
        assert_true(host[k]["flags"].empty());
        assert_string_equal(host[k]["path"].get<std::string>().c_str(), "core");
        const double pull = 6.5 * host[k]["shade"]["sigma"].get<double>();
        assert_true(std::fabs(sh - std::hypot(sn, pull)) < 0.002 * sh + 2e-5);
        // (without a camera the centre is the ellipse's, uncorrected: not the truth's projection)
        if (cam[k]["path"] != "photometric") {
            // not applied: the record says why (refused by its bounds, or an unlit fit of a flat disc)
            assert_true(cam[k]["photometric"].contains("why") || cam[k]["photometric"].value("unlit", false));
            continue;
        }
        refined++;
        assert_true(cam[k]["flags"].empty());
        const double e = error(cam[k]) / cam[k]["center_sigma_px"].get<double>();
        assert_true(e <= 5);
        worst = std::max(worst, e);
    }
    print_message("noise 12 DN: core 1 sigma %.4f-%.4f px, all imprecise; refined with a camera: %d of 8, the "
                  "worst error %.2f of its 1 sigma\n",
                  none[0]["center_sigma_px"].get<double>(), none[1]["center_sigma_px"].get<double>(), refined, worst);
    assert_true(shaded <= 1);
    assert_true(refined >= 5);
}

// A backlit sphere under a 2 px blur (tests/data/povray/backlit_blur): the core does not trust it (imprecise: its
// 1 sigma 0.013 px; before the blur's rise was taken beyond its fall, shaded); the refinement finds no light on
// it and fits the flat disc (unlit). The host trusts the fit or the outline, whichever is the more precise,
// within 3 of the 1 sigma it states.
void test_backlit_blur_unlit(void **)
{
    const std::string dir = "tests/data/povray/backlit_blur/";
    const std::string cmd = "sphere detect " + dir + "frame.png --camera " + dir + "camera.yaml --json";
    nlohmann::json truth;
    std::ifstream(dir + "truth.json") >> truth;
    const double tu = truth["spheres"][0]["proj"][0].get<double>(), tv = truth["spheres"][0]["proj"][1].get<double>();
    const auto one = [&](const std::string &opt) {
        const Run r = run(cmd + opt);
        assert_int_equal(r.code, 0);
        const nlohmann::json j = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["spheres"];
        assert_int_equal(j.size(), 1);
        return j[0];
    };
    const nlohmann::json core = one(" --refine none"), host = one("");
    assert_false(core["flags"].empty());
    assert_true(host["flags"].empty());
    assert_true(host["photometric"]["unlit"].get<bool>());
    // the fit stands in for the outline only where it is the more precise: since the plateaus are read along
    // the ray (session 25) the outline's own 1 sigma is 0.0082 px and the fit's 0.0086, so the outline is
    // kept, with the 1 sigma the host states for it (the pull of a shading its test cannot exclude)
    if (host["path"] == "core")
        assert_true(host["center_sigma_px"].get<double>() > core["center_sigma_px"].get<double>());
    else
        assert_string_equal(host["path"].get<std::string>().c_str(), "photometric");
    const double e = std::hypot(host["u"].get<double>() - tu, host["v"].get<double>() - tv),
                 sig = host["center_sigma_px"].get<double>();
    print_message("backlit, blur 2 px: the core's centre %.4f px off (%s); the host's (path %s) %.4f px at a stated "
                  "%.4f px\n",
                  std::hypot(core["u"].get<double>() - tu, core["v"].get<double>() - tv), core["flags"].dump().c_str(),
                  host["path"].get<std::string>().c_str(), e, sig);
    assert_true(e <= 0.03);
    assert_true(e <= 3 * sig);
}

// Matte spheres under a lamp 20-25 degrees off the rays (tests/data/povray/lamp_side, a crop of make
// povray-check's bench-lamp-30deg): the dark side's edge is weak and left out of the outline fit, but it is
// seen over the plain ground, so the core flags the spheres shaded and none partial_arc (one was, at an arc
// of 260 degrees, until session 29), and the host refines all four (a geometry flag would have kept it
// untrusted) within max(0.05 px, 5 sigma) of the truth and 0.02 px.
void test_lamp_side_is_seen(void **)
{
    const std::string dir = "tests/data/povray/lamp_side/";
    nlohmann::json truth;
    std::ifstream(dir + "truth.json") >> truth;
    for (const std::string refine : {"none", "auto"}) {
        const Run r = run("sphere detect " + dir + "frame.png --camera " + dir + "camera.yaml --refine " +
                          refine + " --json");
        assert_int_equal(r.code, 0);
        const nlohmann::json j = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["spheres"];
        assert_int_equal(j.size(), 4);
        int trusted = 0;
        for (const auto &s : j) {
            const double e = truth_distance(s, truth);
            bool ok = true;
            for (const auto &f : s["flags"]) {
                assert_string_not_equal(f.get<std::string>().c_str(), "partial_arc");
                ok &= f == "occluded";
            }
            print_message("refine %s: flags %s, arc %d, %.4f px off at a stated %.4f\n", refine.c_str(),
                          s["flags"].dump().c_str(), s["arc_coverage_deg"].get<int>(), e,
                          s["center_sigma_px"].get<double>());
            if (refine == "none") {
                assert_false(ok); // the lamp's pull: shaded
                continue;
            }
            assert_true(ok);
            trusted++;
            assert_true(e <= std::max(0.05, 5 * s["center_sigma_px"].get<double>()));
            assert_true(e <= 0.02);
        }
        if (refine == "auto") assert_int_equal(trusted, 4);
    }
}

// Three lamps (tests/data/povray/three_lamps): one distant light, the refinement's model, explains the pixels
// to their noise and misplaces the centres by 0.15-0.19 px. The lighting model's error in the stated 1 sigma
// (the order-2 refit's move beyond its noise) keeps every trusted centre within max(0.05 px, 5 sigma) of the
// truth (before: 5.3-6.7 sigma); the order-2 terms converge and lower the residual.
void test_three_lamps_not_trusted_wrong(void **)
{
    const std::string dir = "tests/data/povray/three_lamps/";
    nlohmann::json truth;
    std::ifstream(dir + "truth.json") >> truth;
    const Run r = run("sphere detect " + dir + "frame.png --camera " + dir + "camera.yaml --json");
    assert_int_equal(r.code, 0);
    const nlohmann::json j = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["spheres"];
    int refined = 0;
    for (const auto &s : j) {
        const double e = truth_distance(s, truth);
        if (e > 5) continue; // the fourth object's edge
        bool trusted = true;
        for (const auto &f : s["flags"]) trusted &= f == "occluded";
        const nlohmann::json &p = s["photometric"];
        assert_true(p["ok"].get<bool>());
        assert_true(p["quadratic_ok"].get<bool>());
        assert_true(p["quadratic_chi2"].get<double>() >
                    20); // the order-2 terms explain what one light leaves
        print_message(
            "three lamps: %.4f px off at a stated %.4f (order-2 move %.4f px, chi-square %.0f), %s\n", e,
            s["center_sigma_px"].get<double>(), p["quadratic_move_px"].get<double>(),
            p["quadratic_chi2"].get<double>(), trusted ? "trusted" : "not trusted");
        refined++;
        if (trusted) assert_true(e <= std::max(0.05, 5 * s["center_sigma_px"].get<double>()));
    }
    assert_int_equal(refined, 3);
}

// The model's derivatives (16 parameters, the order-2 terms among them) against central differences, at
// random parameters and pixels within 4 px of the outline.
void test_model_derivatives(void **)
{
    const double worst = photometric_derivative_check(2000, 1);
    print_message("photometric model: worst relative derivative error %.2e over 2000 pixels\n", worst);
    assert_true(worst < 1e-4);
}

// A tilted rod's end (tests/data/povray/rod_end): a disc whose outline a sphere could have. The core keeps it
// imprecise; the host's refused fit moves it 0.45 px, 8 times the kept centre's 1 sigma, so the host does
// not trust it either. The frame's one sphere, where trusted, is within max(0.05 px, 5 sigma) of the truth.
void test_rod_end_not_trusted(void **)
{
    const std::string dir = "tests/data/povray/rod_end/";
    const Run r = run("sphere detect " + dir + "frame.png --camera " + dir + "camera.yaml --json");
    assert_int_equal(r.code, 0);
    nlohmann::json truth;
    std::ifstream(dir + "truth.json") >> truth;
    const double tu = truth["spheres"][0]["proj"][0].get<double>(), tv = truth["spheres"][0]["proj"][1].get<double>(),
                 tr = truth["spheres"][0]["radius_px"].get<double>();
    const nlohmann::json j = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["spheres"];
    int rods = 0, rods_trusted = 0, spheres = 0;
    for (const auto &s : j) {
        const double e = std::hypot(s["u"].get<double>() - tu, s["v"].get<double>() - tv);
        bool trusted = true;
        for (const auto &f : s["flags"]) trusted &= f == "occluded";
        if (e > 0.75 * tr) {
            rods++;
            rods_trusted += trusted;
            print_message("rod end at (%.1f, %.1f): flags %s, %s\n", s["u"].get<double>(), s["v"].get<double>(),
                          s["flags"].dump().c_str(), s.value("photometric", nlohmann::json::object()).value("why", "").c_str());
        } else {
            spheres++;
            print_message("sphere: %.4f px off at a stated %.4f px, trusted %d\n", e,
                          s["center_sigma_px"].get<double>(), trusted);
            if (trusted) assert_true(e <= std::max(0.05, 5 * s["center_sigma_px"].get<double>()));
        }
    }
    assert_int_equal(spheres, 1);
    assert_int_equal(rods, 1);
    assert_int_equal(rods_trusted, 0);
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
        cmocka_unit_test(test_trust_not_talked_round),
        cmocka_unit_test(test_detect_refines_by_itself),
        cmocka_unit_test(test_bit_depth_of_16bit_data),
        cmocka_unit_test(test_refinement_bounded),
        cmocka_unit_test(test_imprecise_paths),
        cmocka_unit_test(test_backlit_blur_unlit),
        cmocka_unit_test(test_lamp_side_is_seen),
        cmocka_unit_test(test_rod_end_not_trusted),
        cmocka_unit_test(test_three_lamps_not_trusted_wrong),
        cmocka_unit_test(test_model_derivatives),
    };
    return cmocka_run_group_tests_name("photometric", tests, nullptr, nullptr);
}
