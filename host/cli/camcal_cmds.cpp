// The body of `ballcal sphere calibrate-camera`: cameras from spheres (docs/camcal.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <ceres/rotation.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "camcal/camcal.h"
#include "cli/commands.h"
#include "common/camera.h"
#include "common/input.h"
#include "common/plot.h"
#include "studies/rig_sim.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

// One camera's result as calibration.json holds it.
json rejected_json(const CamCalResult &r)
{
    json a = json::array();
    for (const auto &x : r.rejected) a.push_back({{"image", x.first}, {"why", x.second}});
    return a;
}

json camera_json(const RigCamera &rc, const CamCalResult &r, bool known)
{
    json jc = {
        {"name", rc.name},
        {"fx", r.cam.fx},
        {"fy", r.cam.fy},
        {"cx", r.cam.cx},
        {"cy", r.cam.cy},
        {"dist", r.cam.dist},
        {"rvec_stage_to_camera", r.rvec},
        {"tvec_stage_to_camera_mm", r.tvec},
        {"rms_px", r.rms},
        {"worst_px", r.worst},
        {"points", r.points},
        {"spheres", r.spheres},
        {"outliers", r.outliers},
        {"rejected_images", rejected_json(r)},
        {"warnings", r.warnings},
        {"edge_blur_px2", {{"value", r.edge_blur}, {"sigma", r.edge_blur_sigma}}},
        {"initial_solve",
         {{"method", known ? "DLT on the ellipse centres" : r.init_note},
          {"fx", r.init.fx},
          {"fy", r.init.fy},
          {"cx", r.init.cx},
          {"cy", r.init.cy}}},
        {"projection_sigma_px",
         {{"nx", r.grid_nx}, {"ny", r.grid_ny}, {"depth_mm", r.mean_depth_mm}, {"sigma", r.grid_sigma}}}};
    json sg = json::object();
    for (size_t i = 0; i < r.names.size(); i++) sg[r.names[i]] = r.sigma[i];
    jc["sigma"] = sg;
    return jc;
}

// The camera against rig-simulate's truth (and, with --compare-opencv, OpenCV's calibrateCamera on the
// ellipse centres against it too). With unknown positions the calibration's frame is camera 0's: the
// held-out stage points are carried there with the truth's pose of camera 0 first.
void truth_json(json &jc, const json &truth, size_t ci, const RigCamera &rc, const CamCalResult &r,
                const std::vector<SphereView> &views, bool known, bool opencv)
{
    json tc = truth["cameras"][ci];
    if (!known) {
        const json &t0 = truth["cameras"][0];
        const std::array<double, 3> rv0 = {t0["rvec"][0].get<double>(), t0["rvec"][1].get<double>(),
                                           t0["rvec"][2].get<double>()};
        for (auto &h : tc["heldout"]) {
            const double P[3] = {h["stage_mm"][0].get<double>(), h["stage_mm"][1].get<double>(),
                                 h["stage_mm"][2].get<double>()};
            double X[3];
            ceres::AngleAxisRotatePoint(rv0.data(), P, X);
            for (int k = 0; k < 3; k++) X[k] += t0["tvec"][size_t(k)].get<double>();
            h["stage_mm"] = {X[0], X[1], X[2]};
        }
    }
    const CamScore s = score_camera(r.cam, r.rvec, r.tvec, tc);
    jc["truth"] = {{"f_error_percent", s.f_err_pct},
                   {"cx_error_px", s.cx_err},
                   {"cy_error_px", s.cy_err},
                   {"heldout_rms_px", s.heldout_rms},
                   {"heldout_worst_px", s.heldout_worst},
                   {"heldout", s.heldout}};
    if (opencv && known) {
        std::array<double, 3> orv, otv;
        const Camera oc = opencv_on_ellipse_centres(views, rc.width, rc.height, r.init, &orv, &otv);
        const CamScore os = score_camera(oc, orv, otv, tc);
        jc["opencv_ellipse_centres"] = {{"fx", oc.fx},
                                        {"f_error_percent", os.f_err_pct},
                                        {"cx_error_px", os.cx_err},
                                        {"cy_error_px", os.cy_err},
                                        {"heldout_rms_px", os.heldout_rms}};
    }
}

void print_camera(const RigCamera &rc, const CamCalResult &r, const json &jc, bool known)
{
    std::printf("%s: %d spheres, %d outline points; rms %.4f px, worst %.4f px, %d outliers\n",
                rc.name.c_str(), r.spheres, r.points, r.rms, r.worst, r.outliers);
    std::printf("  start (%s): f %.1f %.1f, principal point %.1f %.1f\n",
                known ? "DLT on the ellipse centres" : r.init_note.c_str(), r.init.fx, r.init.fy, r.init.cx,
                r.init.cy);
    for (size_t i = 0; i < 8; i++)
        std::printf("  %-6s %s\n", r.names[i].c_str(), value_pm(r.values[i], r.sigma[i]).c_str());
    std::printf("  edge blur %s px^2 (the PSF's variance with the pixel and edge operator)\n",
                value_pm(r.edge_blur, r.edge_blur_sigma).c_str());
    if (!r.grid_sigma.empty())
        std::printf("  projection 1 sigma at %.0f mm: %s px at the centre, %s px worst over the image\n",
                    r.mean_depth_mm, sig3(r.grid_sigma[r.grid_sigma.size() / 2]).c_str(),
                    sig3(*std::max_element(r.grid_sigma.begin(), r.grid_sigma.end())).c_str());
    if (jc.contains("truth")) {
        const json &t = jc["truth"];
        std::printf("  against truth: f %+.4f%%, principal point %+.3f, %+.3f px; ",
                    t["f_error_percent"].get<double>(), t["cx_error_px"].get<double>(),
                    t["cy_error_px"].get<double>());
        if (t["heldout"].get<int>() > 0)
            std::printf("held-out centres %.4f px rms (worst %.4f, %d)\n", t["heldout_rms_px"].get<double>(),
                        t["heldout_worst_px"].get<double>(), t["heldout"].get<int>());
        else
            std::printf("no held-out positions\n");
    }
    if (jc.contains("opencv_ellipse_centres"))
        std::printf("  OpenCV calibrateCamera on ellipse centres: f %+.4f%%, principal point %+.3f, "
                    "%+.3f px; "
                    "held-out centres %.4f px rms\n",
                    jc["opencv_ellipse_centres"]["f_error_percent"].get<double>(),
                    jc["opencv_ellipse_centres"]["cx_error_px"].get<double>(),
                    jc["opencv_ellipse_centres"]["cy_error_px"].get<double>(),
                    jc["opencv_ellipse_centres"]["heldout_rms_px"].get<double>());
    for (const auto &w : r.warnings) std::printf("  warning: %s\n", w.c_str());
}

// Camera i from camera 0, against the truth's when there is one.
json relative_pose_json(const std::vector<CamCalResult> &res, size_t i, const json &truth, bool json_out)
{
    const RelativePose p = relative_pose(res[0], res[i]);
    json jp = {{"from", res[0].name}, {"to", res[i].name},    {"rotation_deg", p.rotation_deg},
               {"rvec", p.rvec},      {"tvec_mm", p.tvec_mm}, {"rotation_sigma_deg", p.rotation_sigma_deg}};
    if (!truth.is_null() && i < truth["cameras"].size()) {
        auto rv = [&](size_t k) {
            const json &c = truth["cameras"][k]["rvec"];
            return std::array<double, 3>{c[0].get<double>(), c[1].get<double>(), c[2].get<double>()};
        };
        jp["rotation_error_deg"] = rotation_error_deg(p, rv(0), rv(i));
    }
    if (!json_out) {
        std::printf("relative pose %s -> %s: rotation %.4f deg +- %.5f, translation %.2f %.2f %.2f mm",
                    res[0].name.c_str(), res[i].name.c_str(), p.rotation_deg, p.rotation_sigma_deg,
                    p.tvec_mm[0], p.tvec_mm[1], p.tvec_mm[2]);
        if (jp.contains("rotation_error_deg"))
            std::printf("; against truth %.5f deg", jp["rotation_error_deg"].get<double>());
        std::printf("\n");
    }
    return jp;
}

} // namespace

// calibrate-camera: measures every camera of RIG.json, calibrates (known positions: each camera on its
// own; unknown: all together), writes <camera>.yaml, calibration.json and the uncertainty maps, and
// with --truth scores the result.
int cmd_calibrate_camera(const CalibrateCameraOpts &cmd)
{
    const Rig rig = load_rig(cmd.rig);
    const json truth = cmd.truth.empty() ? json() : parse_json_input(read_input_file(cmd.truth), cmd.truth);
    if (!cmd.out.empty()) std::filesystem::create_directories(cmd.out);
    json jr = {{"rig", cmd.rig}, {"cameras", json::array()}, {"relative_poses", json::array()}};
    std::vector<CamCalResult> res;
    std::vector<std::vector<SphereView>> allviews;
    const bool known = rig.cameras[0].positions_known;
    for (const RigCamera &rc : rig.cameras) {
        if (!cmd.json_out && isatty(2))
            std::fprintf(stderr, "  calibrate-camera: measuring %s (%zu frames)\n", rc.name.c_str(),
                         rc.frames.size());
        allviews.push_back(measure_rig_camera(rc));
        if (known) {
            res.push_back(calibrate_camera_views(allviews.back(), rig.radius_mm, rc.width, rc.height, rc.name,
                                                 cmd.max_rms_px));
            for (const auto &x : res.back().rejected)
                std::fprintf(stderr, "ballcal: %s: %s: left out of the solve: %s\n", rc.name.c_str(),
                             x.first.c_str(), x.second.c_str());
        }
    }
    if (!known) {
        res = calibrate_rig_unknown(allviews, rig.radius_mm, rig.cameras);
        for (size_t ci = 0; ci < res.size(); ci++)
            if (!(res[ci].rms <= cmd.max_rms_px))
                input_error(rig.cameras[ci].name,
                            "the outlines are left at " + sig3(res[ci].rms) +
                                " px rms by the solve with unknown positions (over --max-rms-px " +
                                sig3(cmd.max_rms_px) +
                                "): check radius_mm, that each image shows the same sphere, and the frames");
    }
    jr["positions"] = known ? "stage-known" : "unknown (solved, scale from the radius)";
    for (size_t ci = 0; ci < rig.cameras.size(); ci++) {
        const RigCamera &rc = rig.cameras[ci];
        const CamCalResult &r = res[ci];
        json jc = camera_json(rc, r, known);
        if (!cmd.out.empty()) {
            save_camera_yaml(cmd.out + "/" + rc.name + ".yaml", r.cam);
            jc["yaml"] = cmd.out + "/" + rc.name + ".yaml";
            if (!r.grid_sigma.empty()) {
                std::vector<std::array<double, 2>> seen; // where the spheres were measured
                for (const SphereView &v : allviews[ci]) seen.push_back({v.ecx, v.ecy});
                heatmap_png(cmd.out + "/" + rc.name + "_uncertainty.png",
                            rc.name + ": projection 1 sigma of a point at " +
                                std::to_string(int(r.mean_depth_mm)) + " mm",
                            r.grid_sigma, r.grid_nx, r.grid_ny, 0, rc.width - 1, 0, rc.height - 1, seen,
                            "1 sigma (px)", "sphere centres measured (" + std::to_string(seen.size()) + ")");
            }
        }
        if (!truth.is_null() && ci < truth["cameras"].size())
            truth_json(jc, truth, ci, rc, r, allviews[ci], known, cmd.opencv);
        if (!cmd.json_out) print_camera(rc, r, jc, known);
        jr["cameras"].push_back(jc);
    }
    for (size_t i = 1; i < res.size(); i++)
        jr["relative_poses"].push_back(relative_pose_json(res, i, truth, cmd.json_out));
    if (!cmd.out.empty()) std::ofstream(cmd.out + "/calibration.json") << jr.dump(1) << "\n";
    if (cmd.json_out) std::cout << jr.dump() << "\n";
    return 0;
}

} // namespace ballcal::cli
