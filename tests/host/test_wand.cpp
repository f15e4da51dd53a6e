// Wand calibration (issue 19) against ground truth: three cameras 40 deg apart (640 x 480, f 700-756 px,
// k1 -0.2 to -0.08, 2 DN noise, 0.7 px blur) and a bar of 10 and 14 mm balls at 250 mm waved through them,
// no focal length given. With a ball hidden in one view, a wrong sphere in another and a bad outline in
// two frames of 30, the calibration still meets its figures and names every view it left out or changed.
// With stage-known positions of the same cameras in the same solve (a mixed rig), the stage's pose is found.
// A symmetric bar (equal balls) is calibrated by geometry alone.
// The session's reader refuses what it cannot use, by name.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "camcal/wand_cal.h"
#include "common/camera.h"
#include "studies/rig_sim.h"
#include "studies/wand_sim.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using namespace ballcal;
using nlohmann::json;

namespace
{

Eigen::Matrix3d rot(const json &v)
{
    const Eigen::Vector3d r(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
    return r.norm() > 0 ? Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix()
                        : Eigen::Matrix3d::Identity();
}
Eigen::Vector3d vec(const json &v)
{
    return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}
Eigen::Matrix3d rot(const std::array<double, 3> &v)
{
    return rot(json{v[0], v[1], v[2]});
}

const WandView *view(const WandCalResult &r, size_t frame, size_t cam)
{
    for (const auto &v : r.views)
        if (v.frame == frame && v.cam == cam) return &v;
    return nullptr;
}

} // namespace

void test_wand_calibration(void **)
{
    WandSimSpec w;
    w.rig.cameras = 3;
    w.rig.sep_deg = 40;
    w.rig.width = 640;
    w.rig.height = 480;
    w.rig.f = 700;
    w.rig.distance_mm = 800;
    w.frames = 30;
    w.heldout = 4;
    const std::string dir = "build/test/wandcal";
    std::filesystem::remove_all(dir);
    simulate_wand(w, dir, false);
    const json truth = json::parse(std::ifstream(dir + "/truth.json"));
    const WandSession s = load_wand_session(dir + "/wand.json");
    assert_int_equal(s.frames.size(), 30);
    assert_int_equal(s.check_frames.size(), 4);
    std::vector<WandObs> obs = measure_wand_frames(s, s.frames, false);
    assert_int_equal(obs.size(), 30 * 3 * 2);
    // The faults: ball B hidden from cam1 in frame 3; cam2's ball B in frame 5 replaced by a sphere 40 px
    // away (a wrong detection, named B by its radius alone); in frames 7 and 19 half of cam0's ball A outline
    // pushed out by 1 px (a glint on the edge).
    auto find = [&](size_t f, size_t c, bool big) {
        std::vector<size_t> k;
        for (size_t i = 0; i < obs.size(); i++)
            if (obs[i].frame == f && obs[i].cam == c) k.push_back(i);
        assert_int_equal(k.size(), 2);
        return obs[k[0]].radius_px > obs[k[1]].radius_px ? (big ? k[0] : k[1]) : (big ? k[1] : k[0]);
    };
    const size_t hidden = find(3, 1, true);
    const size_t wrong = find(5, 2, true);
    for (auto &e : obs[wrong].edge) e[0] += 40;
    obs[wrong].ecx += 40;
    for (size_t f : {size_t(7), size_t(19)}) {
        WandObs &o = obs[find(f, 0, false)];
        for (auto &e : o.edge)
            if (e[0] > o.ecx) e[0] += 1.0;
    }
    obs.erase(obs.begin() + long(hidden));
    const WandCalResult r = calibrate_wand(s, obs, WandCalOptions{});
    // each fault is named
    const WandView *v3 = view(r, 3, 1), *v5 = view(r, 5, 2), *v7 = view(r, 7, 0), *v19 = view(r, 19, 0);
    assert_non_null(v3);
    assert_non_null(v5);
    assert_non_null(v7);
    assert_non_null(v19);
    assert_int_equal(v3->balls, 1);
    assert_false(v3->rejected);
    print_message("      frame 5, cam2: %s\n", v5->why.c_str());
    assert_non_null(std::strstr(v5->why.c_str(), "stray sphere"));
    assert_int_equal(v5->balls, 1);
    for (const WandView *v : {v7, v19}) {
        print_message("      frame %zu, cam0: %s\n", v->frame, v->why.c_str());
        assert_true(v->rejected);
        assert_non_null(std::strstr(v->why.c_str(), "px rms from the predicted one"));
        assert_non_null(std::strstr(v->image.c_str(), "cam0/f00"));
    }
    int rejected = 0;
    for (const auto &v : r.views) rejected += v.rejected;
    assert_int_equal(rejected, 2); // nothing else
    assert_int_equal(r.frames_used, 30);
    assert_non_null(std::strstr(r.start.c_str(), "from the bar's length"));
    // against truth: f, principal point, distortion, relative poses
    const Eigen::Matrix3d R0 = rot(truth["cameras"][0]["rvec"]);
    const Eigen::Vector3d t0 = vec(truth["cameras"][0]["tvec"]);
    for (size_t i = 0; i < 3; i++) {
        const json &tc = truth["cameras"][i];
        const CamCalResult &c = r.cams[i];
        const double fe = 100 * (c.cam.fx / tc["fx"].get<double>() - 1);
        const double pe = std::hypot(c.cam.cx - tc["cx"].get<double>(), c.cam.cy - tc["cy"].get<double>());
        double rot_err = 0, tr_err = 0;
        if (i > 0) {
            const Eigen::Matrix3d Rt = rot(tc["rvec"]) * R0.transpose();
            const Eigen::Vector3d tt = vec(tc["tvec"]) - Rt * t0;
            rot_err = Eigen::AngleAxisd(rot(c.rvec) * Rt.transpose()).angle() * 180 / M_PI;
            tr_err = 100 * (Eigen::Vector3d(c.tvec[0], c.tvec[1], c.tvec[2]) - tt).norm() / tt.norm();
        }
        print_message(
            "      %s: f %+.4f%% (1 sigma %.4f%%), principal point %.3f px off (1 sigma %.3f, %.3f), "
            "k1 %+.5f (truth %+.5f); rotation %.5f deg, translation %.4f %% of the baseline; rms "
            "%.4f px\n",
            c.name.c_str(), fe, 100 * c.sigma[0] / c.cam.fx, pe, c.sigma[2], c.sigma[3], c.cam.dist[0],
            tc["dist"][0].get<double>(), rot_err, tr_err, c.rms);
        assert_true(std::fabs(fe) < 0.05);
        assert_true(pe < 0.6);
        assert_near(c.cam.dist[0], tc["dist"][0].get<double>(), 0.005);
        // the relative rotation against its own 1 sigma (both poses' covariances): within 3 sigma, and 0.1
        // deg
        const double rot_sigma = i > 0 ? relative_pose(r.cams[0], c).rotation_sigma_deg : 0;
        if (i > 0)
            print_message("      %s: rotation error %.4f deg, 1 sigma %.4f deg\n", c.name.c_str(), rot_err,
                          rot_sigma);
        assert_true(rot_err < 0.1 && (i == 0 || rot_err < 3 * rot_sigma) && tr_err < 0.06);
        assert_true(c.rms < 0.04);
        assert_true(std::isfinite(c.sigma[0]) && std::isfinite(c.sigma[13]));
    }
    // the bar in the check frames (not in the solve): its length from a free triangulation
    const std::vector<WandObs> cobs = measure_wand_frames(s, s.check_frames, false);
    const std::vector<WandFrame> chk = check_wand_frames(s, r, cobs, s.check_frames.size());
    double worst = 0;
    for (const auto &f : chk) {
        assert_true(std::isfinite(f.length_error_mm));
        worst = std::max(worst, std::fabs(f.length_error_mm));
    }
    print_message("      check frames: the bar's length within %.4f mm of 250 (4 frames); in the solve's "
                  "frames %.4f mm rms\n",
                  worst, r.length_rms_mm);
    assert_true(worst < 0.05);
    // the exports: each camera's pose as sphere ideal reads it, the stereo pair as OpenCV writes it, the axis
    // frame from two frames of the bar
    save_pose_yaml(dir + "/cam1.pose.yaml", Pose{r.cams[1].rvec, r.cams[1].tvec});
    const Pose p1 = load_pose_file(dir + "/cam1.pose.yaml");
    for (size_t q = 0; q < 3; q++) assert_near(p1.tvec[q], r.cams[1].tvec[q], 1e-9);
    const RelativePose rp = relative_pose(r.cams[0], r.cams[2]);
    save_stereo_yaml(dir + "/st.yaml", "cam0", r.cams[0].cam, "cam2", r.cams[2].cam, rp.rvec, rp.tvec_mm);
    {
        cv::FileStorage fs(dir + "/st.yaml", cv::FileStorage::READ);
        cv::Mat K1, D2, R, T;
        fs["K1"] >> K1;
        fs["D2"] >> D2;
        fs["R"] >> R;
        fs["T"] >> T;
        assert_true(K1.rows == 3 && K1.cols == 3 && D2.total() == 5 && R.rows == 3 && T.total() == 3);
        assert_near(K1.at<double>(0, 0), r.cams[0].cam.fx, 1e-9);
        assert_near(K1.at<double>(1, 2), r.cams[0].cam.cy, 1e-9);
        assert_near(D2.at<double>(0), r.cams[2].cam.dist[0], 1e-12);
        const Eigen::Matrix3d Rr = rot(r.cams[2].rvec) * rot(r.cams[0].rvec).transpose();
        for (int a = 0; a < 3; a++) {
            assert_near(T.at<double>(a), rp.tvec_mm[size_t(a)], 1e-9);
            for (int b = 0; b < 3; b++) assert_near(R.at<double>(a, b), Rr(a, b), 1e-9);
        }
    }
    const WandAxis ax = wand_axis(s, r, s.frames[2].id, s.frames[9].id);
    {
        // in the axis frame: frame 2's ball A at the origin, its ball B on +x, frame 9's ball A at z = 0
        auto in_axis = [&](size_t f, size_t b) {
            const auto P = wand_ball(s, r, f, b);
            return Eigen::Vector3d(ax.R * (Eigen::Vector3d(P[0], P[1], P[2]) - ax.origin));
        };
        const Eigen::Vector3d a0 = in_axis(2, 0), b0 = in_axis(2, 1), a1 = in_axis(9, 0);
        assert_true(a0.norm() < 1e-9 && std::fabs(b0(1)) < 1e-9 && std::fabs(b0(2)) < 1e-9 && b0(0) > 200);
        assert_true(std::fabs(a1(2)) < 1e-9 && a1(1) > 0);
        // each camera's axis pose images a world point as its camera-0-frame pose does
        const std::array<double, 3> P = wand_ball(s, r, 5, 1);
        const Eigen::Vector3d Pa = ax.R * (Eigen::Vector3d(P[0], P[1], P[2]) - ax.origin);
        const auto u0 = project_center(r.cams[1].cam, r.cams[1].rvec, r.cams[1].tvec, P);
        const auto u1 = project_center(r.cams[1].cam, ax.rvec[1], ax.tvec[1], {Pa(0), Pa(1), Pa(2)});
        assert_true(std::hypot(u0[0] - u1[0], u0[1] - u1[1]) < 1e-6);
    }
    expect_error([&] { wand_axis(s, r, s.frames[2].id, 99999); }, "--axis: no frame 99999");
    // the anchor method on the same frames: the ellipse centres' bias stays in it
    WandCalOptions co;
    co.centres_only = true;
    co.max_rms_px = 10;
    const WandCalResult a = calibrate_wand(s, obs, co);
    double fo = 0, fa = 0;
    for (size_t i = 0; i < 3; i++) {
        fo += std::fabs(r.cams[i].cam.fx / truth["cameras"][i]["fx"].get<double>() - 1);
        fa += std::fabs(a.cams[i].cam.fx / truth["cameras"][i]["fx"].get<double>() - 1);
    }
    print_message(
        "      anchor method (ellipse centres): mean |f error| %.4f %% against the outlines' %.4f %%\n",
        100 * fa / 3, 100 * fo / 3);
}

// A mixed rig: the same three cameras, 12 stage-known positions of a 12 mm sphere (rig-simulate's renderer)
// and the first 12 wand frames of test_wand_calibration's session, solved together: the stage's pose in the
// world is found, and the principal points, which a short wand session leaves loose, are held.
void test_wand_with_stage(void **)
{
    const std::string dir = "build/test/wandcal", rdir = "build/test/wandcal_stage";
    const WandSession full = load_wand_session(dir + "/wand.json"); // written by test_wand_calibration
    RigSimSpec rs;
    rs.cameras = 3;
    rs.sep_deg = 40;
    rs.width = 640;
    rs.height = 480;
    rs.f = 700;
    rs.distance_mm = 800;
    rs.positions = 12;
    rs.heldout = 0;
    std::filesystem::remove_all(rdir);
    const json rtruth = simulate_rig(rs, rdir, false);
    const json truth = json::parse(std::ifstream(dir + "/truth.json"));
    // the same cameras in both renderers
    for (size_t i = 0; i < 3; i++)
        assert_true(rtruth["cameras"][i]["fx"] == truth["cameras"][i]["fx"] &&
                    rtruth["cameras"][i]["rvec"] == truth["cameras"][i]["rvec"]);
    const Rig rig = load_rig(rdir + "/rig.json");
    WandStage st;
    st.radius_mm = rig.radius_mm;
    for (const auto &c : rig.cameras) st.views.push_back(measure_rig_camera(c));
    WandSession s = full;
    s.frames.resize(12);
    const std::vector<WandObs> obs = measure_wand_frames(s, s.frames, false);
    WandCalOptions o;
    const WandCalResult alone = calibrate_wand(s, obs, o);
    o.stage = &st;
    const WandCalResult mixed = calibrate_wand(s, obs, o);
    assert_true(mixed.has_stage);
    assert_non_null(std::strstr(mixed.start.c_str(), "the DLT on its 12 stage positions"));
    double pa = 0, pm = 0;
    for (size_t i = 0; i < 3; i++) {
        const json &tc = truth["cameras"][i];
        pa = std::max(pa, std::hypot(alone.cams[i].cam.cx - tc["cx"].get<double>(),
                                     alone.cams[i].cam.cy - tc["cy"].get<double>()));
        pm = std::max(pm, std::hypot(mixed.cams[i].cam.cx - tc["cx"].get<double>(),
                                     mixed.cams[i].cam.cy - tc["cy"].get<double>()));
        assert_int_equal(mixed.stage_views[i], 12);
        assert_true(mixed.stage_rms[i] < 0.04);
    }
    // the stage's pose: the truth's world is the stage, camera 0's pose stage -> camera 0
    const Eigen::Matrix3d Rs = rot(mixed.stage_rvec), Rt = rot(truth["cameras"][0]["rvec"]);
    const double rot_err = Eigen::AngleAxisd(Rs * Rt.transpose()).angle() * 180 / M_PI;
    const double t_err = (Eigen::Vector3d(mixed.stage_tvec[0], mixed.stage_tvec[1], mixed.stage_tvec[2]) -
                          vec(truth["cameras"][0]["tvec"]))
                             .norm();
    print_message(
        "      12 wand frames alone: principal points within %.3f px; with 12 stage positions: %.3f px; "
        "the stage's pose %.5f deg, %.4f mm from truth (1 sigma %.2g rad, %.2g mm)\n",
        pa, pm, rot_err, t_err, mixed.stage_rvec_sigma[1], mixed.stage_tvec_sigma[2]);
    assert_true(pm < 0.5 * pa);
    assert_true(rot_err < 0.02 && t_err < 0.5);
    assert_true(mixed.stage_rejected.empty());
}

// A symmetric bar (two 12 mm balls): the ends are told apart by geometry alone, the cameras placed on the
// bar's middles and each view's ends paired across the cameras; the calibration meets the same figures.
void test_wand_symmetric(void **)
{
    WandSimSpec w;
    w.rig.cameras = 3;
    w.rig.sep_deg = 40;
    w.rig.width = 640;
    w.rig.height = 480;
    w.rig.f = 700;
    w.rig.distance_mm = 800;
    w.frames = 30;
    w.heldout = 3;
    w.radius_a_mm = w.radius_b_mm = 12;
    const std::string dir = "build/test/wandsym";
    std::filesystem::remove_all(dir);
    simulate_wand(w, dir, false);
    const json truth = json::parse(std::ifstream(dir + "/truth.json"));
    const WandSession s = load_wand_session(dir + "/wand.json");
    assert_true(s.wand.symmetric());
    const std::vector<WandObs> obs = measure_wand_frames(s, s.frames, false);
    const WandCalResult r = calibrate_wand(s, obs, WandCalOptions{});
    int rejected = 0;
    for (const auto &v : r.views) rejected += v.rejected;
    assert_int_equal(rejected, 0);
    assert_int_equal(r.frames_used, 30);
    double fe = 0, pe = 0;
    for (size_t i = 0; i < 3; i++) {
        const json &tc = truth["cameras"][i];
        fe = std::max(fe, std::fabs(100 * (r.cams[i].cam.fx / tc["fx"].get<double>() - 1)));
        pe = std::max(pe, std::hypot(r.cams[i].cam.cx - tc["cx"].get<double>(),
                                     r.cams[i].cam.cy - tc["cy"].get<double>()));
    }
    const std::vector<WandFrame> chk =
        check_wand_frames(s, r, measure_wand_frames(s, s.check_frames, false), s.check_frames.size());
    double worst = 0;
    for (const auto &f : chk) {
        assert_true(std::isfinite(f.length_error_mm));
        worst = std::max(worst, std::fabs(f.length_error_mm));
    }
    print_message(
        "      symmetric bar: f within %.4f %%, principal points within %.3f px, the bar in 3 check "
        "frames within %.4f mm; in the solve's frames %.4f mm rms\n",
        fe, pe, worst, r.length_rms_mm);
    assert_true(fe < 0.05 && pe < 0.8 && worst < 0.05 && r.length_rms_mm < 0.02);
}

void test_wand_session_refused(void **)
{
    const std::string bar = R"("format": "ballcal-wand", "version": 1, "wand": {"balls": [{"name": "A",
        "radius_mm": 10}, {"name": "B", "radius_mm": 14}], "lengths": [{"balls": ["A", "B"], "mm": 250}]})";
    auto parse = [&](const std::string &rest) { parse_wand_session("{" + bar + rest + "}", "w.json"); };
    expect_error([&] { parse(""); }, "cameras must be an array of 1..8 cameras");
    expect_error([&] { parse(R"(, "cameras": [{"name": "a/b", "width": 64, "height": 64}])"); },
                 "name must be 1-64 letters");
    expect_error([&] { parse(R"(, "cameras": [{"name": "c", "width": 64, "height": 64}])"); },
                 "no \"frames\"");
    expect_error(
        [&] {
            parse(R"(, "cameras": [{"name": "c", "width": 64, "height": 64}], "frames": [{"frame": 0,
                "images": {"d": "x.pgm"}}])");
        },
        "no camera named 'd'");
    expect_error(
        [&] {
            parse(R"(, "cameras": [{"name": "c", "width": 64, "height": 64}], "frames": [{"frame": 0,
                "images": {"c": "x.pgm"}}, {"frame": 0, "images": {"c": "y.pgm"}}])");
        },
        "frame 0 twice");
    expect_error(
        [&] { parse(R"(, "cameras": [{"name": "c", "width": 64, "height": 64, "lens": 1}], "frames": [])"); },
        "lens");
    // a bent three-ball bar is refused, a straight one read
    const std::string three = R"({"format": "ballcal-wand", "version": 1, "wand": {"balls": [{"name": "A",
        "radius_mm": 10}, {"name": "B", "radius_mm": 12}, {"name": "C", "radius_mm": 14}], "lengths": [
        {"balls": ["A", "B"], "mm": 100}, {"balls": ["B", "C"], "mm": 150}, {"balls": ["A", "C"], "mm": )";
    const std::string cams =
        R"(, "cameras": [{"name": "c", "width": 64, "height": 64}], "frames": [{"frame": 0,
        "images": {"c": "x.pgm"}}]})";
    expect_error([&] { parse_wand_session(three + "200}]}" + cams, "w.json"); }, "not on one line");
    const WandSession s = parse_wand_session(three + "250}]}" + cams, "dir/w.json");
    assert_int_equal(s.frames.size(), 1);
    assert_string_equal(s.frames[0].images[0].c_str(), "dir/x.pgm");
}

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_wand_calibration),
        cmocka_unit_test(test_wand_with_stage),
        cmocka_unit_test(test_wand_symmetric),
        cmocka_unit_test(test_wand_session_refused),
    };
    return cmocka_run_group_tests_name("wand calibration", tests, nullptr, nullptr);
}
