// Camera calibration from spheres (issue 8) against ground truth: a rendered
// two-camera rig 60 deg apart (f 1000 and 1040 px, k1 -0.2 and -0.14, 1392 x
// 1040, 30 positions, 2 DN noise) and a single f 1500 camera (48 positions); held-out sphere
// centres; the relative rotation; OpenCV calibrateCamera on the ellipse
// centres beside it; and the readers' refusals.
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "camcal/camcal.h"
#include "common/image_io.h"
#include "studies/rig_sim.h"
#include "studies/wand_sim.h"
#include "sphere/detector.h"
#include "sphere/wand.h"
#include "sim/scene.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using namespace ballcal;
using nlohmann::json;

namespace
{

struct Calibrated {
    std::vector<CamCalResult> r;
    std::vector<std::vector<SphereView>> views;
    json truth;
};

// The two-camera rig's frames and truth, rendered once a run (test_two_cameras_60_deg and
// test_unknown_positions read the same frames: rendering them under the sanitizers is most of their cost).
const json &two_camera_frames(const RigSimSpec &s, const std::string &dir)
{
    static json truth;
    if (truth.is_null()) {
        std::filesystem::remove_all(dir);
        truth = simulate_rig(s, dir, false);
    }
    return truth;
}

// The two-camera rig's outlines, measured once a run (test_two_cameras_60_deg, test_iac_start and
// test_unknown_positions fit the same ones: measuring them under the sanitizers costs seconds a camera).
const std::vector<std::vector<SphereView>> &two_camera_views(const Rig &rig)
{
    static std::vector<std::vector<SphereView>> views;
    if (views.empty())
        for (const auto &cam : rig.cameras) views.push_back(measure_rig_camera(cam));
    return views;
}

Calibrated calibrate_views(const Rig &rig, std::vector<std::vector<SphereView>> views, json truth)
{
    Calibrated c;
    c.truth = std::move(truth);
    c.views = std::move(views);
    for (size_t i = 0; i < rig.cameras.size(); i++) {
        const RigCamera &cam = rig.cameras[i];
        c.r.push_back(calibrate_camera_views(c.views[i], rig.radius_mm, cam.width, cam.height, cam.name));
    }
    return c;
}

Calibrated run_rig(const RigSimSpec &s, const std::string &dir)
{
    std::filesystem::remove_all(dir);
    json truth = simulate_rig(s, dir, false);
    const Rig rig = load_rig(dir + "/rig.json");
    std::vector<std::vector<SphereView>> views;
    for (const auto &cam : rig.cameras) views.push_back(measure_rig_camera(cam));
    return calibrate_views(rig, std::move(views), std::move(truth));
}

void check_camera(const Calibrated &c, size_t i)
{
    const CamCalResult &r = c.r[i];
    const CamScore s = score_camera(r.cam, r.rvec, r.tvec, c.truth["cameras"][i]);
    std::array<double, 3> orv, otv;
    const Camera oc = opencv_on_ellipse_centres(c.views[i], r.cam.width, r.cam.height, r.init, &orv, &otv);
    const CamScore os = score_camera(oc, orv, otv, c.truth["cameras"][i]);
    print_message(
        "      %s: f %+.4f%% (1 sigma %.4f%%), principal point %+.3f %+.3f px, held-out %.4f px rms (worst "
        "%.4f); outline rms %.4f px over %d points; OpenCV on ellipse centres: f %+.4f%%, pp %+.3f %+.3f, "
        "held-out %.4f px\n",
        r.name.c_str(), s.f_err_pct, 100 * r.sigma[0] / r.cam.fx, s.cx_err, s.cy_err, s.heldout_rms,
        s.heldout_worst, r.rms, r.points, os.f_err_pct, os.cx_err, os.cy_err, os.heldout_rms);
    assert_true(std::fabs(s.f_err_pct) <= 0.05 && std::fabs(s.fy_err_pct) <= 0.05);
    assert_true(std::hypot(s.cx_err, s.cy_err) <= 0.5);
    assert_true(s.heldout >= 12 && s.heldout_rms <= 0.02);
    assert_int_equal(r.outliers, 0);
    // the distortion is recovered
    assert_near(r.cam.dist[0], c.truth["cameras"][i]["dist"][0].get<double>(), 0.005);
    // the ellipse centres' bias is what the outline fit removes
    assert_true(s.heldout_rms < 0.5 * os.heldout_rms);
    // the projection uncertainty map is there and grows off the data
    assert_int_equal(r.grid_sigma.size(), size_t(r.grid_nx * r.grid_ny));
    assert_true(r.grid_sigma[r.grid_sigma.size() / 2] < 0.01);
}

// The two-camera rig of the tests: 60 deg apart, f 1000 and 1040 px, 30 positions.
RigSimSpec two_camera_rig()
{
    RigSimSpec s;
    s.cameras = 2;
    s.sep_deg = 60;
    s.f = 1000;
    s.positions = 30;
    return s;
}

Eigen::Matrix3d rot(const std::array<double, 3> &rv)
{
    const Eigen::Vector3d v(rv[0], rv[1], rv[2]);
    return Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix();
}

// The error, deg, of an estimated rotation from camera 0's frame to camera 1's, against the truth's.
double relative_rotation_error_deg(const Eigen::Matrix3d &est, const json &truth)
{
    auto tr = [&](size_t k) {
        const json &v = truth["cameras"][k]["rvec"];
        return rot({v[0].get<double>(), v[1].get<double>(), v[2].get<double>()});
    };
    return Eigen::AngleAxisd(est * (tr(1) * tr(0).transpose()).transpose()).angle() * 180 / M_PI;
}

void test_two_cameras_60_deg(void **)
{
    const json &truth = two_camera_frames(two_camera_rig(), "build/test/rig_two");
    const Rig rig = load_rig("build/test/rig_two/rig.json");
    const Calibrated c = calibrate_views(rig, two_camera_views(rig), truth);
    check_camera(c, 0);
    check_camera(c, 1);
    // the relative rotation against the truth's
    const Eigen::Matrix3d est = rot(c.r[1].rvec) * rot(c.r[0].rvec).transpose();
    const double err = relative_rotation_error_deg(est, c.truth);
    print_message("      relative rotation %.4f deg, error %.5f deg\n",
                  Eigen::AngleAxisd(est).angle() * 180 / M_PI, err);
    assert_true(err <= 0.01);
}

void test_single_camera_f1500(void **)
{
    RigSimSpec s;
    s.f = 1500;
    s.k1 = -0.1;
    s.distance_mm = 1000;
    s.positions = 48; // a long lens: 32 positions leave the principal point at 0.13 px 1 sigma
    s.radius_mm = 15;
    s.seed = 5;
    const Calibrated c = run_rig(s, "build/test/rig_f1500");
    check_camera(c, 0);
    // issue 21: the same frames with radius_mm half the truth are refused, naming the radius they fit
    // (was: f off 19 %, "13 outliers" only). On 12 of the 48 (the refusal's robust solves took 16 of this
    // test's 26 s under ASan on all 48, 3 s more on 20)
    std::string msg;
    try {
        const std::vector<SphereView> some(c.views[0].begin(), c.views[0].begin() + 12);
        calibrate_camera_views(some, 7.5, 1392, 1040, "cam0");
    } catch (const std::runtime_error &e) {
        msg = e.what();
    }
    print_message("      radius_mm 7.5 for 15: %s\n", msg.c_str());
    for (const char *needle : {"cam0: the outlines do not fit spheres of radius_mm 7.5 at these positions",
                               "with the radius free they fit 15.0", "check radius_mm in RIG.json"})
        assert_true(msg.find(needle) != std::string::npos);
    // one CSV row's position 3 mm off: that image is left out by name, the camera is the same
    std::vector<SphereView> bad = c.views[0];
    bad[7].pos_mm[0] += 3;
    const CamCalResult r = calibrate_camera_views(bad, 15, 1392, 1040, "cam0");
    print_message("      a position 3 mm off: %zu left out (%s: %s); f %.4f (clean %.4f)\n",
                  r.rejected.size(), r.rejected.empty() ? "" : r.rejected[0].first.c_str(),
                  r.rejected.empty() ? "" : r.rejected[0].second.c_str(), r.cam.fx, c.r[0].cam.fx);
    assert_int_equal(r.rejected.size(), 1);
    assert_string_equal(r.rejected[0].first.c_str(), bad[7].image.c_str());
    assert_int_equal(r.spheres, int(bad.size()) - 1);
    assert_near(r.cam.fx, c.r[0].cam.fx, 3 * c.r[0].sigma[0]);
}

void test_iac_start(void **)
{
    // intrinsics from the outlines alone (no positions, no radius, no K): the start for unknown positions.
    // Without distortion it is a few % off; with k1 -0.2 it is far off, and the bundle adjustment has to
    // recover (test_unknown_positions starts there)
    // k1 -0.2 is camera 0 of the two-camera rig (f 1000, 30 positions)
    for (double k1 : {0.0, -0.2}) {
        RigSimSpec s;
        s.f = 1000;
        s.k1 = k1;
        s.positions = 30;
        s.heldout = 0;
        const bool two = k1 != 0.0;
        const std::string dir = two ? "build/test/rig_two" : "build/test/rig_iac";
        if (!two) std::filesystem::remove_all(dir);
        const json truth = two ? two_camera_frames(two_camera_rig(), dir) : simulate_rig(s, dir, false);
        const Rig rig = load_rig(dir + "/rig.json");
        const std::vector<SphereView> v = two ? two_camera_views(rig)[0] : measure_rig_camera(rig.cameras[0]);
        const IacResult r = iac_intrinsics(v, rig.cameras[0].width, rig.cameras[0].height);
        const json &t = truth["cameras"][0];
        const double fe = 100 * (r.cam.fx / t["fx"].get<double>() - 1),
                     ce = std::hypot(r.cam.cx - t["cx"].get<double>(), r.cam.cy - t["cy"].get<double>());
        print_message("      absolute conic, k1 %+.2f: %d pairs: f %+.3f%% %+.3f%%, pp %.2f px off\n", k1,
                      r.pairs, fe, 100 * (r.cam.fy / t["fy"].get<double>() - 1), ce);
        assert_true(r.ok);
        assert_true(r.pairs >= 100);
        if (k1 == 0.0) {
            assert_true(std::fabs(fe) < 5);
            assert_true(ce < 5);
        }
    }
    // fewer than 3 outlines: refused with the reason
    std::vector<SphereView> two(2);
    const IacResult r = iac_intrinsics(two, 640, 480);
    assert_false(r.ok);
    assert_non_null(std::strstr(r.why.c_str(), "3 or more"));
}

void test_unknown_positions(void **)
{
    // the same two-camera rig, the CSVs without positions and no f_guess: the start is the absolute conic,
    // f and the principal point land within 3 sigma, and the tool says the principal point is weak
    // The frames are the two-camera rig's; the rig file and CSVs are rig-simulate --unknown-positions' (the
    // same frames, the CSVs with the image column alone), written beside links to those frames.
    const std::string two = "build/test/rig_two", dir = "build/test/rig_unknown";
    const json truth = two_camera_frames(two_camera_rig(), two);
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    std::filesystem::copy_file(two + "/rig.json", dir + "/rig.json");
    for (const char *cam : {"cam0", "cam1"}) {
        std::filesystem::create_directory_symlink(std::filesystem::absolute(two + "/" + cam), dir + "/" + cam);
        std::ifstream in(two + "/" + cam + ".csv");
        std::ofstream out(dir + "/" + cam + ".csv");
        std::string line;
        std::getline(in, line);
        out << "image\n";
        while (std::getline(in, line)) out << line.substr(0, line.find(',')) << "\n";
    }
    Rig rig = load_rig(dir + "/rig.json");
    assert_false(rig.cameras[0].positions_known);
    for (auto &c : rig.cameras) c.f_guess = 0;
    // the outlines are the two-camera rig's (the same frames), without their positions
    std::vector<std::vector<SphereView>> v = two_camera_views(load_rig(two + "/rig.json"));
    for (size_t i = 0; i < v.size(); i++) {
        assert_int_equal(v[i].size(), rig.cameras[i].frames.size());
        for (size_t k = 0; k < v[i].size(); k++) {
            assert_string_equal(std::filesystem::path(v[i][k].image).filename().c_str(),
                                std::filesystem::path(rig.cameras[i].frames[k].image).filename().c_str());
            v[i][k].pos_mm = rig.cameras[i].frames[k].pos_mm;
        }
    }
    const std::vector<CamCalResult> r = calibrate_rig_unknown(v, rig.radius_mm, rig.cameras);
    for (size_t i = 0; i < 2; i++) {
        const json &t = truth["cameras"][i];
        const double ft = t["fx"].get<double>(), ct = t["cx"].get<double>(), cyt = t["cy"].get<double>();
        print_message(
            "      unknown positions, %s (start: %s): f %+.4f%% (1 sigma %.4f%%), pp %+.3f %+.3f px (1 "
            "sigma %.3f %.3f), edge blur %.3f px^2\n",
            r[i].name.c_str(), r[i].init_note.c_str(), 100 * (r[i].cam.fx - ft) / ft,
            100 * r[i].sigma[0] / ft, r[i].cam.cx - ct, r[i].cam.cy - cyt, r[i].sigma[2], r[i].sigma[3],
            r[i].edge_blur);
        assert_non_null(std::strstr(r[i].init_note.c_str(), "absolute conic"));
        assert_true(std::fabs(r[i].cam.fx - ft) <= std::max(3 * r[i].sigma[0], 0.0002 * ft));
        assert_true(std::fabs(r[i].cam.fx - ft) / ft <= 0.001);
        assert_true(std::fabs(r[i].cam.cx - ct) <= 3 * r[i].sigma[2]);
        assert_true(std::fabs(r[i].cam.cy - cyt) <= 3 * r[i].sigma[3]);
        bool said = false;
        for (const auto &w : r[i].warnings)
            said |= w.find("unknown positions: the principal point") != std::string::npos;
        assert_true(said);
    }
    // r[1] maps camera 0's frame to camera 1's
    const double err = relative_rotation_error_deg(rot(r[1].rvec), truth);
    print_message("      unknown positions: relative rotation error %.4f deg\n", err);
    assert_true(err < 0.15); // 0.095 deg measured; 0.20 before the edge-blur term
    // one of the two cameras alone: f and k1 trade along the outlines, and the solve is refused, not written
    // with a nan sigma (the default rig-simulate --unknown-positions rig once gave f -7 % and exit 0)
    // (on every fourth outline point: the same refusal, in a quarter of the solve's time)
    std::vector<SphereView> few = v[0];
    for (auto &view : few) {
        std::vector<std::array<double, 2>> kept;
        for (size_t j = 0; j < view.edge.size(); j += 4) kept.push_back(view.edge[j]);
        view.edge = kept;
    }
    expect_error([&] { calibrate_rig_unknown({few}, rig.radius_mm, {rig.cameras[0]}); },
                 {"cam0: these spheres determine the focal length only to",
                  "with one camera and unknown positions", "add a second camera"});
}

void test_inputs_refused(void **)
{
    expect_error([] { parse_rig("{\"cameras\": []}", "rig.json"); }, "rig.json: missing radius_mm");
    expect_error([] { parse_rig("{\"radius_mm\": 10, \"cameras\": []}", "rig.json"); }, "1..16 cameras");
    // camera names become <name>.yaml in the output folder: confined to it, once each (issue 21)
    for (const char *bad : {"../../x", "", ".hidden", "a/b", "x\\033[2J"}) {
        const json rig = {
            {"radius_mm", 10},
            {"cameras", {{{"name", bad}, {"positions", "c.csv"}, {"width", 640}, {"height", 480}}}}};
        expect_error([&] { parse_rig(rig.dump(), "rig.json"); },
                     "rig.json: cameras[0]: name must be 1-64 letters");
    }
    expect_error([] { parse_rig(R"({"radius_mm": 10, "camreas": []})", "rig.json"); },
                 "rig.json: unknown key 'camreas' (did you mean 'cameras'?)");
    std::filesystem::create_directories("build/test/rig_names");
    std::ofstream("build/test/rig_names/c.csv") << "image,x_mm,y_mm,z_mm\np0.pgm,1,2,3\n";
    const json twice = {{"radius_mm", 10},
                        {"cameras",
                         {{{"name", "cam"}, {"positions", "c.csv"}, {"width", 640}, {"height", 480}},
                          {{"name", "cam"}, {"positions", "c.csv"}, {"width", 640}, {"height", 480}}}}};
    expect_error([&] { parse_rig(twice.dump(), "build/test/rig_names/rig.json"); },
                 "cameras[1]: the name 'cam' is used twice");
    // inline positions rows (the in-memory form) are checked as the CSV's rows are, by their index
    const json inl = {{"radius_mm", 10},
                      {"cameras",
                       {{{"name", "cam"},
                         {"positions", {{"p0.pgm", 1, 2, 3}, {"p1.pgm", 1, 2}}},
                         {"width", 640},
                         {"height", 480}}}}};
    expect_error([&] { parse_rig(inl.dump(), "rig"); }, "rig: cameras[0].positions[1]: needs [image, x_mm, y_mm, z_mm]");
    json dup = inl;
    dup["cameras"][0]["positions"][1] = {"./p0.pgm", 4, 5, 6};
    expect_error([&] { parse_rig(dup.dump(), "rig"); },
                 "rig: cameras[0].positions[1]: the image ./p0.pgm is listed twice (rig: cameras[0].positions[0] too)");
    json half = inl;
    half["cameras"][0]["positions"][1] = {"p1.pgm", 4, 5, 6};
    half["cameras"][0]["width"] = 640.5;
    expect_error([&] { parse_rig(half.dump(), "rig"); }, "rig: cameras[0]: width = 640.5 is not a whole number of pixels");
    expect_error([] { parse_positions_csv("image,x_mm,y_mm,z_mm\np0.pgm,1,2\n", "c.csv", "."); },
                 "c.csv: line 2: needs image,x_mm,y_mm,z_mm");
    expect_error([] { parse_positions_csv("p0.pgm,1,abc,3\n", "c.csv", "."); },
                 "c.csv: line 1: y_mm ('abc') is not a number");
    // coplanar stage positions: the initial solve is refused, naming the reason
    std::vector<SphereView> v;
    for (int i = 0; i < 10; i++) {
        SphereView s;
        s.pos_mm = {double(i % 4) * 50, double(i / 4) * 40, 0};
        s.ecx = 300 + 50 * (i % 4);
        s.ecy = 200 + 40 * (i / 4);
        s.edge = {{s.ecx + 10, s.ecy}, {s.ecx - 10, s.ecy}, {s.ecx, s.ecy + 10}, {s.ecx, s.ecy - 10}};
        v.push_back(s);
    }
    expect_error([&] { calibrate_camera_views(v, 10, 1392, 1040, "camX"); },
                 "camX: the sphere positions are degenerate");
    // the same positions written in metres: refused by their span before any solve (issue 21: a
    // SIGSEGV inside Ceres's covariance)
    std::vector<SphereView> m = v;
    for (auto &s : m)
        for (auto &x : s.pos_mm) x /= 1000;
    expect_error([&] { calibrate_camera_views(m, 10, 1392, 1040, "camX"); },
                 "camX: the stage positions span 0.15 mm, less than the sphere's radius (10 mm): are "
                 "they in metres?");
    v.resize(5);
    expect_error([&] { calibrate_camera_views(v, 10, 1392, 1040, "camX"); }, "needs 6 or more spheres");
    // an image listed twice in a positions CSV
    expect_error(
        [] { parse_positions_csv("image,x_mm,y_mm,z_mm\np0.pgm,1,2,3\np0.pgm,4,5,6\n", "c.csv", "."); },
        "c.csv: line 3: the image p0.pgm is listed twice");
    // a frame with two spheres where the CSV lists one
    bcr_scene sc;
    bcr_scene_default(&sc);
    sc.cam = {640, 480, 800, 800, 319.5, 239.5, {0, 0, 0, 0, 0}};
    sc.nspheres = 2;
    sc.s[0] = {{-60, 0, 600}, 12};
    sc.s[1] = {{60, 0, 600}, 12};
    std::filesystem::create_directories("build/test/rig_bad");
    save_pgm("build/test/rig_bad/two.pgm", render_image(sc));
    RigCamera rc;
    rc.name = "cam0";
    rc.width = 640;
    rc.height = 480;
    rc.frames = {{"build/test/rig_bad/two.pgm", {0, 0, 0}}};
    expect_error([&] { measure_rig_camera(rc); },
                 "two.pgm: shows 2 measurable spheres; one sphere per image");
    rc.width = 800;
    expect_error([&] { measure_rig_camera(rc); }, "is 640 x 480, the camera cam0 is 800 x 480");
}

} // namespace

// Issue 19's renderer: a wand of 10 and 14 mm balls at 250 mm waved through three cameras. Every frame
// shows both balls to every camera, apart; the core finds both, trusted, at their true centre images; the
// truth's bar is 250 mm in every frame; held-out frames are truth only.
void test_wand_simulate(void **)
{
    ballcal::WandSimSpec w;
    w.rig.cameras = 3;
    w.rig.sep_deg = 40;
    w.rig.width = 640;
    w.rig.height = 480;
    w.rig.f = 700;
    w.rig.distance_mm = 1000;
    w.frames = 4;
    w.heldout = 2;
    const std::string dir = "build/test/wand";
    std::filesystem::remove_all(dir);
    const nlohmann::json sum = ballcal::simulate_wand(w, dir, false);
    assert_int_equal(sum["frames"], 4);
    const nlohmann::json truth = nlohmann::json::parse(std::ifstream(dir + "/truth.json"));
    const nlohmann::json wand = nlohmann::json::parse(std::ifstream(dir + "/wand.json"));
    assert_int_equal(truth["frames"].size(), 4);
    assert_int_equal(truth["heldout"].size(), 2);
    assert_int_equal(wand["frames"].size(), 4);
    assert_string_equal(wand["format"].get<std::string>().c_str(), "ballcal-wand");
    double worst = 0;
    for (int c = 0; c < 3; c++) {
        const std::string cam = "cam" + std::to_string(c);
        ballcal::DetectSettings ds;
        ds.camera = dir + "/" + cam + ".truth.yaml";
        ballcal::Detector det(ballcal::make_detect_config(ds));
        for (size_t k = 0; k < 4; k++) {
            const auto &ft = truth["frames"][k];
            assert_true(std::fabs(ft["length_mm"].get<double>() - 250) < 1e-9);
            const ballcal::Image img =
                ballcal::load_image(dir + "/" + wand["frames"][k]["images"][cam].get<std::string>());
            const ballcal::FrameReport r = det.measure(img, "f");
            assert_int_equal(r.fo.spheres.size(), 2);
            for (const auto &b : ft["balls"]) {
                const double u = b["proj"][cam][0], v = b["proj"][cam][1];
                double best = 1e9;
                for (const auto &s : r.fo.spheres) {
                    assert_true(!(s.flags & ~BC_FLAGS_INFO));
                    best = std::min(best, std::hypot(s.u - u, s.v - v));
                }
                worst = std::max(worst, best);
            }
        }
    }
    print_message("wand-simulate: 24 balls in 3 cameras, worst centre %.4f px from truth\n", worst);
    assert_true(worst < 0.05);
    // --wand: each frame's balls named by their radii and the bar's length, in one calibrated camera
    ballcal::DetectSettings wd;
    wd.camera = dir + "/cam1.truth.yaml";
    wd.wand = dir + "/wand.json";
    ballcal::Detector wdet(ballcal::make_detect_config(wd));
    double worst_len = 0;
    for (size_t k = 0; k < 4; k++) {
        const ballcal::Image img =
            ballcal::load_image(dir + "/" + wand["frames"][k]["images"]["cam1"].get<std::string>());
        const ballcal::FrameReport r = wdet.measure(img, "f");
        const nlohmann::json &wj = r.record["wand"];
        assert_true(wj["found"].get<bool>() && !wj["ambiguous"].get<bool>());
        for (const auto &b : wj["balls"]) {
            const auto &s = r.record["spheres"][b["sphere"].get<size_t>()];
            const auto &tb = truth["frames"][k]["balls"][b["name"] == "A" ? 0 : 1];
            assert_true(std::hypot(s["u"].get<double>() - tb["proj"]["cam1"][0].get<double>(),
                                   s["v"].get<double>() - tb["proj"]["cam1"][1].get<double>()) < 0.05);
            assert_true(s.contains("center_mm"));
        }
        worst_len = std::max(worst_len, std::fabs(wj["length_errors_mm"][0].get<double>()));
    }
    print_message("--wand: 4 frames, both balls named right, worst bar length error %.3f mm of 250\n",
                  worst_len);
    assert_true(worst_len < 2.0);
    // the matching itself: a stray trusted sphere beside the bar is passed over, a flagged one ignored
    ballcal::Wand bar = ballcal::load_wand(dir + "/wand.json");
    std::vector<ballcal::SphereOut> sp(4);
    const double za = 1000,
                 zb = 1100; // unit-radius centres: ball A (10 mm) at 1000 mm, B (14 mm) 250 mm from it
    sp[0].center_mm = {0, 0, za / 10};
    sp[1].center_mm = {30, 0, 40}; // stray
    sp[2].center_mm = {std::sqrt(250.0 * 250 - 100.0 * 100) / 14, 0, zb / 14};
    sp[3].center_mm = {0, 0, zb / 14}; // flagged
    for (auto &s : sp) s.has_3d = true;
    sp[3].flags = BC_FLAG_POOR_FIT;
    const ballcal::WandMatch m = ballcal::match_wand(bar, sp);
    assert_true(m.found && m.candidates == 3);
    assert_int_equal(m.sphere[0], 0);
    assert_int_equal(m.sphere[1], 2);
    assert_true(std::fabs(m.length_mm[0] - 250) < 1e-9);
    expect_error(
        [&] {
            ballcal::parse_wand(
                nlohmann::json::parse(R"({"format": "ballcal-wand", "version": 1, "wand": {"balls":
            [{"name": "A", "radius_mm": 10}, {"name": "B", "radius_mm": 12}, {"name": "C", "radius_mm": 10}],
            "lengths": []}})"),
                "w.json");
        },
        "a three-ball wand's balls are told apart by their radii");
    expect_error(
        [&] {
            ballcal::parse_wand(
                nlohmann::json::parse(R"({"format": "ballcal-wand", "version": 1, "wand": {"balls":
            [{"name": "A", "radius_mm": 10}, {"name": "B", "radius_mm": 14}], "lengths": [{"balls": ["A", "C"], "mm": 250}]}})"),
                "w.json");
        },
        "no ball named C");
    // refused: one camera, a bar shorter than its balls
    w.rig.cameras = 1;
    expect_error([&] { ballcal::simulate_wand(w, dir, false); }, "2..8 cameras");
    w.rig.cameras = 2;
    w.length_mm = 20;
    expect_error([&] { ballcal::simulate_wand(w, dir, false); }, "must exceed the sum of the radii");
}

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_two_cameras_60_deg), cmocka_unit_test(test_single_camera_f1500),
        cmocka_unit_test(test_iac_start),          cmocka_unit_test(test_unknown_positions),
        cmocka_unit_test(test_inputs_refused),     cmocka_unit_test(test_wand_simulate),
    };
    if (const char *only = std::getenv("CMOCKA_TEST_FILTER")) cmocka_set_test_filter(only);
    return cmocka_run_group_tests_name("camera calibration from spheres", tests, nullptr, nullptr);
}
