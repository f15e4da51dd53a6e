// `ballcal sphere workflow-demo`: Gu 2012's full workflow (§4.1) on frames
// the project renders itself, with every intermediate file written so each
// step can be rerun by hand with the CLI (docs/correction.md):
//   stage positions + pose -> `sphere ideal`; frames -> `sphere detect`;
//   pairs -> `sphere fit-correction` -> PARAMS.json -> `sphere detect --params`.
#include "studies/workflow.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "sphere/bias.h"
#include "sphere/correction.h"
#include "sphere/engine.h"
#include "common/stats.h"
#include "common/image_io.h"
#include "common/output.h"
#include "sim/scene.h"

namespace ballcal
{

namespace
{
// The demo's rig: camera, stage-to-camera pose, sphere radius (mm).
struct DemoRig {
    Camera cam;
    cv::Vec3d rvec{0.02, -0.03, 0.01}, tvec{-5, -3, 900};
    cv::Matx33d R;
    cv::Mat K, D;
    double radius = 20;
};

DemoRig demo_rig()
{
    DemoRig r;
    r.cam.width = 1392;
    r.cam.height = 1040;
    r.cam.fx = r.cam.fy = 2000;
    r.cam.cx = 695.5;
    r.cam.cy = 519.5;
    cv::Rodrigues(r.rvec, r.R);
    r.K = (cv::Mat_<double>(3, 3) << r.cam.fx, 0, r.cam.cx, 0, r.cam.fy, r.cam.cy, 0, 0, 1);
    r.D = cv::Mat::zeros(1, 5, CV_64F);
    return r;
}

void write_positions(const std::string &p, const std::vector<cv::Point3d> &P)
{
    std::ofstream f(p);
    f << "x_mm,y_mm,z_mm\n";
    for (const auto &q : P) f << q.x << "," << q.y << "," << q.z << "\n";
}

// One frame per stage position (the stage steps one sphere through), written to dir/frames/TAG_NN.pgm and
// measured by the board's core: the measured spheres and the ideal points of the known pose.
void render_and_measure(const DemoRig &rig, const std::string &dir, const std::vector<cv::Point3d> &P,
                        const std::string &tag, bc_workspace &ws, std::vector<SphereOut> &meas,
                        std::vector<cv::Point2d> &ideal)
{
    const Camera &cam = rig.cam;
    cv::projectPoints(P, rig.rvec, rig.tvec, rig.K, rig.D, ideal);
    for (size_t k = 0; k < P.size(); k++) {
        const cv::Vec3d c = rig.R * cv::Vec3d(P[k].x, P[k].y, P[k].z) + rig.tvec;
        bcr_scene s;
        bcr_scene_default(&s);
        s.cam = {cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, {0, 0, 0, 0, 0}};
        s.s[0] = {{c[0], c[1], c[2]}, rig.radius};
        s.nspheres = 1;
        s.seed = 100 + k + (tag == "test" ? 1000 : 0);
        s.noise = 2;
        const Image img = render_image(s);
        char name[64];
        std::snprintf(name, sizeof name, "/frames/%s_%02zu.pgm", tag.c_str(), k);
        save_pgm(dir + name, img);
        Params none;
        FrameOut fo = detect_fixed(img, to_fixed(none), ws);
        if (fo.spheres.size() != 1 || (fo.spheres[0].flags & ~BC_FLAGS_MEASURED))
            throw std::runtime_error(dir + name + ": expected one unflagged sphere");
        meas.push_back(fo.spheres[0]);
    }
}
} // namespace

WorkflowReport workflow_demo(const std::string &dir)
{
    namespace fs = std::filesystem;
    fs::create_directories(dir + "/frames");
    const DemoRig rig = demo_rig();
    const Camera &cam = rig.cam;
    save_camera_yaml(dir + "/camera.yaml", cam);
    save_pose_yaml(dir + "/pose.yaml",
                   Pose{{rig.rvec[0], rig.rvec[1], rig.rvec[2]}, {rig.tvec[0], rig.tvec[1], rig.tvec[2]}});
    // Stage positions (mm): a 5 x 4 calibration grid and 12 test positions between its nodes.
    std::vector<cv::Point3d> cal, test;
    for (int j = 0; j < 4; j++)
        for (int i = 0; i < 5; i++) cal.push_back({-270.0 + 135 * i, -190.0 + 127 * j, 30.0 * ((i + j) % 3)});
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 4; i++)
            test.push_back({-200.0 + 135 * i, -125.0 + 127 * j, 40.0 * ((i + 2 * j) % 2)});
    write_positions(dir + "/positions_cal.csv", cal);
    write_positions(dir + "/positions_test.csv", test);
    auto ws = std::make_unique<bc_workspace>();
    std::vector<SphereOut> mcal, mtest;
    std::vector<cv::Point2d> ical, itest;
    render_and_measure(rig, dir, cal, "cal", *ws, mcal, ical);
    render_and_measure(rig, dir, test, "test", *ws, mtest, itest);
    std::vector<Pair> pairs;
    {
        std::ofstream f(dir + "/pairs.csv");
        f << "u_ideal,v_ideal,u_measured,v_measured\n";
        char b[128];
        for (size_t k = 0; k < cal.size(); k++) {
            pairs.push_back({ical[k].x, ical[k].y, mcal[k].ecx, mcal[k].ecy});
            std::snprintf(b, sizeof b, "%.6f,%.6f,%.6f,%.6f\n", ical[k].x, ical[k].y, mcal[k].ecx,
                          mcal[k].ecy);
            f << b;
        }
    }
    WorkflowReport r;
    r.calibration_positions = cal.size();
    r.test_positions = test.size();
    r.fit = fit_poly(pairs, cam.cx, cam.cy);
    Params p;
    p.poly = r.fit.poly;
    p.correction = "poly";
    p.camera = cam; // what fit-correction --camera writes: the board can check it, exact is one edit away
    write_text_file(dir + "/PARAMS.json", params_to_json(p).dump(1) + "\n", "parameter file");
    // Test positions: uncorrected, poly through the board's fixed point, exact.
    const bc_params bpoly = to_fixed(p);
    Params pe;
    pe.camera = cam;
    pe.correction = "exact";
    const bc_params bexact = to_fixed(pe);
    ErrorStats e0, e1, e2; // the ellipse centres, poly-corrected, exact
    for (size_t k = 0; k < test.size(); k++) {
        char name[64];
        std::snprintf(name, sizeof name, "/frames/test_%02zu.pgm", k);
        const Image img = load_image(dir + name);
        const SphereOut a = detect_fixed(img, bpoly, *ws).spheres.at(0),
                        e = detect_fixed(img, bexact, *ws).spheres.at(0);
        e0.add(std::hypot(a.ecx - itest[k].x, a.ecy - itest[k].y));
        e1.add(std::hypot(a.u - itest[k].x, a.v - itest[k].y));
        e2.add(std::hypot(e.u - itest[k].x, e.v - itest[k].y));
    }
    r.uncorrected_rms_px = e0.rms();
    r.poly_rms_px = e1.rms();
    r.exact_rms_px = e2.rms();
    const nlohmann::json summary = {{"calibration_positions", cal.size()},
                                    {"test_positions", test.size()},
                                    {"uncorrected_rms_px", r.uncorrected_rms_px},
                                    {"poly_rms_px", r.poly_rms_px},
                                    {"exact_rms_px", r.exact_rms_px}};
    std::ofstream(dir + "/summary.json") << summary.dump(1) << "\n";
    return r;
}

} // namespace ballcal
