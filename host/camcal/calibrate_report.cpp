// The camera calibrations' reports (calibrate.h): calibration.json's content (docs/formats.md) and the files
// of the output folder, written whole or not at all (OutDir).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <ceres/rotation.h>

#include "camcal/calibrate.h"
#include "common/camera.h"
#include "common/input.h"
#include "common/plot.h"
#include "common/stats.h"

namespace ballcal
{

using nlohmann::json;

namespace
{

json rejected_json(const CamCalResult &result)
{
    json a = json::array();
    for (const auto &x : result.rejected) a.push_back({{"image", x.first}, {"why", x.second}});
    return a;
}

// One camera's result as calibration.json holds it.
json camera_json(const std::string &name, const CamCalResult &result, bool known)
{
    json jc = {{"name", name},
               {"fx", result.cam.fx},
               {"fy", result.cam.fy},
               {"cx", result.cam.cx},
               {"cy", result.cam.cy},
               {"dist", result.cam.dist},
               {"rvec_stage_to_camera", result.rvec},
               {"tvec_stage_to_camera_mm", result.tvec},
               {"rms_px", result.rms},
               {"worst_px", result.worst},
               {"points", result.points},
               {"spheres", result.spheres},
               {"outliers", result.outliers},
               {"rejected_images", rejected_json(result)},
               {"warnings", result.warnings},
               {"edge_blur_px2", {{"value", result.edge_blur}, {"sigma", result.edge_blur_sigma}}},
               {"initial_solve",
                {{"method", known ? "DLT on the ellipse centres" : result.init_note},
                 {"fx", result.init.fx},
                 {"fy", result.init.fy},
                 {"cx", result.init.cx},
                 {"cy", result.init.cy}}},
               {"projection_sigma_px",
                {{"nx", result.grid_nx},
                 {"ny", result.grid_ny},
                 {"depth_mm", result.mean_depth_mm},
                 {"sigma", result.grid_sigma}}}};
    json sg = json::object();
    for (size_t i = 0; i < result.names.size(); i++) sg[result.names[i]] = result.sigma[i];
    jc["sigma"] = sg;
    return jc;
}

// The camera against rig-simulate's truth (and, with opencv, OpenCV's calibrateCamera on the ellipse centres
// against it too). With unknown positions the calibration's frame is camera 0's: the held-out stage points
// are carried there with the truth's pose of camera 0 first.
void truth_json(json &jc, const json &truth, size_t ci, const RigCamera &rig_cam, const CamCalResult &result,
                const std::vector<SphereView> &views, bool known, bool opencv)
{
    json tc = truth["cameras"][ci];
    if (!known) {
        const json &t0 = truth["cameras"][0];
        const std::array<double, 3> rv0 = json_vec3(t0["rvec"]);
        for (auto &h : tc["heldout"]) {
            const std::array<double, 3> P = json_vec3(h["stage_mm"]);
            double X[3];
            ceres::AngleAxisRotatePoint(rv0.data(), P.data(), X);
            for (int k = 0; k < 3; k++) X[k] += t0["tvec"][size_t(k)].get<double>();
            h["stage_mm"] = {X[0], X[1], X[2]};
        }
    }
    const CamScore s = score_camera(result.cam, result.rvec, result.tvec, tc);
    jc["truth"] = {{"f_error_percent", s.f_err_pct},
                   {"cx_error_px", s.cx_err},
                   {"cy_error_px", s.cy_err},
                   {"heldout_rms_px", s.heldout_rms},
                   {"heldout_worst_px", s.heldout_worst},
                   {"heldout", s.heldout}};
    if (opencv && known) {
        std::array<double, 3> orv, otv;
        const Camera oc =
            opencv_on_ellipse_centres(views, rig_cam.width, rig_cam.height, result.init, &orv, &otv);
        const CamScore os = score_camera(oc, orv, otv, tc);
        jc["opencv_ellipse_centres"] = {{"fx", oc.fx},
                                        {"f_error_percent", os.f_err_pct},
                                        {"cx_error_px", os.cx_err},
                                        {"cy_error_px", os.cy_err},
                                        {"heldout_rms_px", os.heldout_rms}};
    }
}

json coverage_json(const Coverage &coverage)
{
    return {{"nx", coverage.nx},
            {"ny", coverage.ny},
            {"rms_px", coverage.rms},
            {"empty_cells", coverage.empty_cells}};
}

// The ten used images of a camera whose outlines fit worst, with their rms.
json worst_images_json(const CamCalResult &result)
{
    std::vector<std::pair<std::string, double>> v = result.view_rms;
    std::sort(v.begin(), v.end(), [](const auto &a, const auto &b) { return a.second > b.second; });
    json out = json::array();
    for (size_t k = 0; k < v.size() && k < 10; k++)
        out.push_back({{"image", v[k].first}, {"rms_px", v[k].second}});
    return out;
}

// A camera's warnings, the coverage warning naming its plot when one is written.
std::vector<std::string> warnings_with_plots(const CamCalResult &result, const OutDir &out)
{
    std::vector<std::string> w = result.warnings;
    if (out.on())
        for (std::string &x : w)
            if (!result.coverage.warning.empty() && x == result.coverage.warning)
                x += " (the cells: " + out.final_path(result.name + "_residuals.png") + ")";
    return w;
}

// A camera's entry in either calibration's report: its result, warnings (naming the plots) and coverage.
json camera_entry(const CamCalResult &result, bool known, const OutDir &out)
{
    json jc = camera_json(result.name, result, known);
    jc["warnings"] = warnings_with_plots(result, out);
    jc["coverage"] = coverage_json(result.coverage);
    return jc;
}

// Every image of a camera: its stage position, outline rms, used or rejected, and why.
std::string views_csv(const CamCalResult &result, const std::vector<SphereView> &views)
{
    std::ostringstream f;
    f << "image,x_mm,y_mm,z_mm,points,rms_px,status,why\n";
    for (const SphereView &v : views) {
        std::string status = "used", why;
        double rms = NAN;
        for (const auto &x : result.view_rms)
            if (x.first == v.image) rms = x.second;
        for (const auto &x : result.rejected)
            if (x.first == v.image) status = "rejected", why = x.second;
        f << csv_field(v.image) << "," << v.pos_mm[0] << "," << v.pos_mm[1] << "," << v.pos_mm[2] << ","
          << v.edge.size() << "," << rms << "," << status << "," << csv_field(why) << "\n";
    }
    return f.str();
}

// The outline rms over the image's grid (0: nothing seen) with each sphere seen marked.
void residuals_png(const std::string &path, const std::string &name, const CamCalResult &c,
                   const std::string &what)
{
    std::vector<double> cells = c.coverage.rms;
    for (double &x : cells)
        if (!std::isfinite(x)) x = 0;
    heatmap_png(path,
                name + ": outline rms per cell (0: none seen), " + std::to_string(c.coverage.seen.size()) +
                    " " + what,
                cells, Coverage::nx, Coverage::ny, 0, c.cam.width - 1, 0, c.cam.height - 1, c.coverage.seen,
                "rms (px)", what + " seen");
}

// Camera i from camera 0, against the truth's when there is one.
json relative_pose_json(const std::vector<CamCalResult> &res, size_t i, const json &truth)
{
    const RelativePose p = relative_pose(res[0], res[i]);
    json jp = {{"from", res[0].name}, {"to", res[i].name},    {"rotation_deg", p.rotation_deg},
               {"rvec", p.rvec},      {"tvec_mm", p.tvec_mm}, {"rotation_sigma_deg", p.rotation_sigma_deg}};
    if (!truth.is_null() && i < truth["cameras"].size())
        jp["rotation_error_deg"] =
            rotation_error_deg(p, json_vec3(truth["cameras"][0]["rvec"]), json_vec3(truth["cameras"][i]["rvec"]));
    return jp;
}

// The exports both calibrations write for each camera: <camera>.yaml (K, distortion), <camera>.pose.yaml
// (rvec, tvec: the stage, or the world, to the camera; sphere ideal and board session read it), the
// residual and uncertainty maps; `seen` marks where the spheres or balls were measured.
void write_camera_files(OutDir &out, json &jc, const CamCalResult &c,
                        const std::vector<std::array<double, 2>> &seen, const std::string &what)
{
    save_camera_yaml(out.stage(c.name + ".yaml"), c.cam);
    save_pose_yaml(out.stage(c.name + ".pose.yaml"), Pose{c.rvec, c.tvec});
    jc["yaml"] = out.final_path(c.name + ".yaml");
    jc["pose"] = out.final_path(c.name + ".pose.yaml");
    residuals_png(out.stage(c.name + "_residuals.png"), c.name, c, what);
    if (!c.grid_sigma.empty())
        heatmap_png(out.stage(c.name + "_uncertainty.png"),
                    c.name + ": projection 1 sigma of a point at " + depth_text(c.mean_depth_mm),
                    c.grid_sigma, c.grid_nx, c.grid_ny, 0, c.cam.width - 1, 0, c.cam.height - 1, seen,
                    "1 sigma (px)", what + " seen (" + std::to_string(seen.size()) + ")");
}

// Each pair (the first camera, camera k): <cam0>-<camK>.stereo.yaml, camera k's pose in camera 0's frame as
// OpenCV's stereoCalibrate writes it (common/camera.h).
void write_stereo_files(OutDir &out, json &relative_poses, const std::vector<CamCalResult> &cams)
{
    for (size_t i = 1; i < cams.size(); i++) {
        const std::string name = cams[0].name + "-" + cams[i].name + ".stereo.yaml";
        const RelativePose p = relative_pose(cams[0], cams[i]);
        save_stereo_yaml(out.stage(name), cams[0].name, cams[0].cam, cams[i].name, cams[i].cam, p.rvec, p.tvec_mm);
        relative_poses[i - 1]["stereo_yaml"] = out.final_path(name);
    }
}

} // namespace

json report_camera_calibration(const CameraCalibration &cal, OutDir &out)
{
    const bool known = cal.positions_known;
    json jr = {{"rig", cal.options.rig}, {"cameras", json::array()}, {"relative_poses", json::array()}};
    jr["positions"] = known ? "stage-known" : "unknown (solved, scale from the radius)";
    for (size_t ci = 0; ci < cal.cams.size(); ci++) {
        const CamCalResult &r = cal.cams[ci];
        json jc = camera_entry(r, known, out);
        jc["worst_images"] = worst_images_json(r);
        if (!cal.truth.is_null() && ci < cal.truth["cameras"].size())
            truth_json(jc, cal.truth, ci, cal.rig.cameras[ci], r, cal.views[ci], known, cal.options.opencv);
        jr["cameras"].push_back(jc);
    }
    for (size_t i = 1; i < cal.cams.size(); i++)
        jr["relative_poses"].push_back(relative_pose_json(cal.cams, i, cal.truth));
    if (!out.on()) return jr;
    for (size_t ci = 0; ci < cal.cams.size(); ci++) {
        const CamCalResult &r = cal.cams[ci];
        json &jc = jr["cameras"][ci];
        std::vector<std::array<double, 2>> centres; // where the spheres were measured
        for (const SphereView &v : cal.views[ci]) centres.push_back({v.ecx, v.ecy});
        write_camera_files(out, jc, r, centres, "spheres");
        const std::string vc = r.name + "_views.csv";
        write_text_file(out.stage(vc), views_csv(r, cal.views[ci]), "views table");
        jc["views_csv"] = out.final_path(vc);
    }
    write_stereo_files(out, jr["relative_poses"], cal.cams);
    write_text_file(out.stage("calibration.json"), jr.dump(1) + "\n", "calibration");
    out.commit();
    return jr;
}

// ---- calibrate-wand ---------------------------------------------------------------------------------

namespace
{

json length_check_json(const WandCalibration &cal)
{
    const WandCalResult &r = cal.result;
    const Wand::Length &L0 = cal.session.wand.lengths[0];
    return {{"given_mm", L0.mm},
            {"given_sigma_mm", L0.sigma_mm},
            {"from_radii_mm", r.length_free_mm},
            {"from_radii_sigma_mm", r.length_free_sigma_mm},
            {"check_sigma_mm", r.length_check_sigma_mm},
            {"sigmas", r.length_sigmas},
            {"warned_beyond_sigmas", kLengthWarnSigmas},
            {"refused_beyond_sigmas", kLengthRefuseSigmas},
            {"warning", r.length_warning}};
}

json stage_json(const WandCalibration &cal)
{
    const WandCalResult &r = cal.result;
    json sj = {{"rig", cal.options.stage},
               {"radius_mm", cal.stage.radius_mm},
               {"rvec_stage_to_world", r.stage_rvec},
               {"tvec_stage_to_world_mm", r.stage_tvec},
               {"rvec_sigma_rad", r.stage_rvec_sigma},
               {"tvec_sigma_mm", r.stage_tvec_sigma},
               {"views", r.stage_views},
               {"rms_px", r.stage_rms},
               {"rejected", json::array()}};
    for (const auto &x : r.stage_rejected) sj["rejected"].push_back({{"image", x.first}, {"why", x.second}});
    if (!cal.truth.is_null()) { // the truth's stage is its world: camera 0's pose is stage -> camera 0
        const json &t0 = cal.truth["cameras"][0];
        RelativePose p;
        p.rvec = r.stage_rvec;
        const double rot_err = rotation_error_deg(p, {0, 0, 0}, json_vec3(t0["rvec"]));
        const std::array<double, 3> tt = json_vec3(t0["tvec"]);
        const double te = std::hypot(r.stage_tvec[0] - tt[0], r.stage_tvec[1] - tt[1], r.stage_tvec[2] - tt[2]);
        sj["truth"] = {{"rotation_error_deg", rot_err}, {"translation_error_mm", te}};
    }
    return sj;
}

json axis_json(const WandCalibration &cal, const OutDir &out)
{
    const WandAxis &ax = cal.axis;
    json ja = {{"frames", cal.options.axis},
               {"origin_mm", {ax.origin(0), ax.origin(1), ax.origin(2)}},
               {"cameras", json::array()}};
    json Rm = json::array();
    for (int a = 0; a < 3; a++) Rm.push_back({ax.R(a, 0), ax.R(a, 1), ax.R(a, 2)});
    ja["R_world_to_axis"] = Rm;
    for (size_t i = 0; i < cal.result.cams.size(); i++) {
        json jc = {{"name", cal.result.cams[i].name}, {"rvec", ax.rvec[i]}, {"tvec_mm", ax.tvec[i]}};
        if (out.on()) jc["pose"] = out.final_path(cal.result.cams[i].name + ".axis.pose.yaml");
        ja["cameras"].push_back(jc);
    }
    return ja;
}

// Rejected and corrected views by name, and the ten used views that fit worst.
void views_json(const WandCalibration &cal, json &jr)
{
    const WandSession &s = cal.session;
    json rej = json::array(), notes = json::array();
    std::vector<const WandView *> used;
    for (const auto &v : cal.result.views) {
        if (v.rejected && !v.why.empty())
            rej.push_back({{"frame", s.frames[v.frame].id},
                           {"camera", s.cameras[v.cam].name},
                           {"image", v.image},
                           {"why", v.why}});
        else if (!v.why.empty())
            notes.push_back({{"frame", s.frames[v.frame].id},
                             {"camera", s.cameras[v.cam].name},
                             {"image", v.image},
                             {"note", v.why}});
        if (!v.rejected && std::isfinite(v.rms_px)) used.push_back(&v);
    }
    std::sort(used.begin(), used.end(), [](const WandView *a, const WandView *b) { return a->rms_px > b->rms_px; });
    json worst = json::array();
    for (size_t k = 0; k < used.size() && k < 10; k++)
        worst.push_back({{"image", used[k]->image}, {"rms_px", used[k]->rms_px}, {"balls", used[k]->balls}});
    jr["rejected"] = rej;
    jr["notes"] = notes;
    jr["worst_views"] = worst;
}

json check_frames_json(const WandCalibration &cal)
{
    ErrorStats e;
    json jf = json::array();
    for (const auto &f : cal.check_frames) {
        jf.push_back({{"frame", f.id}, {"length_error_mm", f.length_error_mm}, {"why", f.why}});
        if (std::isfinite(f.length_error_mm)) e.add(std::fabs(f.length_error_mm));
    }
    const double L = cal.session.wand.lengths[0].mm;
    return {{"frames", cal.check_frames.size()}, {"measured", e.n},
            {"length_rms_mm", e.rms(0)},         {"length_rms_percent", 100 * e.rms(0) / L},
            {"length_worst_mm", e.worst},        {"list", jf}};
}

json centres_json(const WandCalibration &cal)
{
    if (!cal.centres_error.empty()) return {{"error", cal.centres_error}};
    const WandCalResult &a = cal.centres;
    json ja = {{"method", "ellipse centres as the centres' images, the same start and length constraint"},
               {"cameras", json::array()}};
    for (size_t i = 0; i < a.cams.size(); i++)
        ja["cameras"].push_back({{"name", a.cams[i].name},
                                 {"fx", a.cams[i].cam.fx},
                                 {"cx", a.cams[i].cam.cx},
                                 {"cy", a.cams[i].cam.cy},
                                 {"rms_px", a.cams[i].rms}});
    if (!cal.centres_scores.is_null()) ja["truth"] = cal.centres_scores;
    return ja;
}

// views.csv and frames.csv: every view and every frame, used or left out and why.
void write_wand_tables(const WandCalibration &cal, OutDir &out)
{
    const WandSession &s = cal.session;
    std::ostringstream v;
    v << "frame,camera,image,balls,rms_px,status,why\n";
    for (const auto &x : cal.result.views)
        v << s.frames[x.frame].id << "," << csv_field(s.cameras[x.cam].name) << "," << csv_field(x.image) << ","
          << x.balls << "," << x.rms_px << "," << (x.rejected ? "rejected" : "used") << "," << csv_field(x.why)
          << "\n";
    write_text_file(out.stage("views.csv"), v.str(), "views table");
    std::ostringstream fc;
    fc << "frame,length_error_mm,status,why\n";
    for (const auto &f : cal.result.frames)
        fc << f.id << "," << f.length_error_mm << "," << (f.rejected ? "rejected" : "used") << ","
           << csv_field(f.why) << "\n";
    write_text_file(out.stage("frames.csv"), fc.str(), "frames table");
}

} // namespace

json report_wand_calibration(const WandCalibration &cal, OutDir &out)
{
    const WandSession &s = cal.session;
    const WandCalResult &r = cal.result;
    json jr = {{"wand", cal.options.wand},
               {"start", r.start},
               {"start_tests", r.start_tests},
               {"frames", s.frames.size()},
               {"frames_used", r.frames_used},
               {"renamed", r.renamed},
               {"scale_sigma_percent", 100 * r.scale_sigma_rel},
               {"length_free_triangulation_rms_mm", r.length_rms_mm},
               {"length_check", length_check_json(cal)},
               {"cameras", json::array()},
               {"relative_poses", json::array()}};
    for (size_t i = 0; i < r.cams.size(); i++) {
        json jc = camera_entry(r.cams[i], false, out);
        if (!cal.scores.is_null()) jc["truth"] = cal.scores[i];
        jr["cameras"].push_back(jc);
    }
    for (size_t i = 1; i < r.cams.size(); i++) {
        json jp = relative_pose_json(r.cams, i, cal.truth);
        if (!cal.scores.is_null())
            jp["translation_error_percent"] = cal.scores[i]["translation_error_percent"];
        jr["relative_poses"].push_back(jp);
    }
    if (r.has_stage) jr["stage"] = stage_json(cal);
    if (cal.options.axis.size() == 2) jr["axis"] = axis_json(cal, out);
    views_json(cal, jr);
    // per frame: the bar's length from a free triangulation, used or left out and why
    json fl = json::array();
    for (const auto &f : r.frames)
        fl.push_back({{"frame", f.id}, {"length_error_mm", f.length_error_mm}, {"used", !f.rejected}, {"why", f.why}});
    jr["frame_lengths"] = fl;
    if (!s.check_frames.empty()) jr["check_frames"] = check_frames_json(cal);
    if (cal.centres_run) jr["centres"] = centres_json(cal);
    if (!out.on()) return jr;
    for (size_t i = 0; i < r.cams.size(); i++)
        write_camera_files(out, jr["cameras"][i], r.cams[i], r.cams[i].coverage.seen, "balls");
    write_stereo_files(out, jr["relative_poses"], r.cams);
    if (cal.options.axis.size() == 2)
        for (size_t i = 0; i < r.cams.size(); i++)
            save_pose_yaml(out.stage(r.cams[i].name + ".axis.pose.yaml"),
                           Pose{cal.axis.rvec[i], cal.axis.tvec[i]});
    write_wand_tables(cal, out);
    write_text_file(out.stage("calibration.json"), jr.dump(1) + "\n", "calibration");
    out.commit();
    return jr;
}

} // namespace ballcal
