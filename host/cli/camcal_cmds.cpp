// The body of `ballcal sphere calibrate-camera`: cameras from spheres (docs/camcal.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <ceres/rotation.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "camcal/camcal.h"
#include "camcal/wand_cal.h"
#include "common/stats.h"
#include <map>

#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>
#include "cli/commands.h"
#include "common/camera.h"
#include "common/input.h"
#include "common/output.h"
#include "common/plot.h"
#include "studies/rig_sim.h"
#include "common/printable.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

// A depth for a plot's title, to the digits it has (780.5 mm, not 780).
std::string depth_text(double mm)
{
    char b[40];
    std::snprintf(b, sizeof b, "%.1f mm", mm);
    return b;
}

// One camera's result as calibration.json holds it.
json rejected_json(const CamCalResult &r)
{
    json a = json::array();
    for (const auto &x : r.rejected) a.push_back({{"image", x.first}, {"why", x.second}});
    return a;
}

json camera_json(const std::string &name, const CamCalResult &r, bool known)
{
    json jc = {
        {"name", name},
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

void print_camera(const std::string &name, const CamCalResult &r, const json &jc, bool known,
                  const std::vector<std::string> &warnings)
{
    std::printf("%s: %d spheres, %d outline points; rms %.4f px, worst %.4f px, %d outliers\n", name.c_str(),
                r.spheres, r.points, r.rms, r.worst, r.outliers);
    std::printf("  start (%s): f %.1f %.1f, principal point %.1f %.1f\n",
                known ? "DLT on the ellipse centres" : r.init_note.c_str(), r.init.fx, r.init.fy, r.init.cx,
                r.init.cy);
    for (size_t i = 0; i < 8; i++)
        std::printf("  %-6s %s\n", r.names[i].c_str(), value_pm(r.values[i], r.sigma[i]).c_str());
    std::printf("  edge blur %s px^2 (the PSF's variance with the pixel and edge operator)\n",
                value_pm(r.edge_blur, r.edge_blur_sigma).c_str());
    if (!r.grid_sigma.empty())
        std::printf("  projection 1 sigma at %s: %s px at the centre, %s px worst over the image\n",
                    depth_text(r.mean_depth_mm).c_str(), sig3(r.grid_sigma[r.grid_sigma.size() / 2]).c_str(),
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
    for (const auto &w : warnings) std::printf("  warning: %s\n", w.c_str());
}

json coverage_json(const Coverage &c)
{
    return {{"nx", c.nx}, {"ny", c.ny}, {"rms_px", c.rms}, {"empty_cells", c.empty_cells}};
}

// The ten used images of a camera whose outlines fit worst, with their rms.
json worst_images_json(const CamCalResult &r)
{
    std::vector<std::pair<std::string, double>> v = r.view_rms;
    std::sort(v.begin(), v.end(), [](const auto &a, const auto &b) { return a.second > b.second; });
    json out = json::array();
    for (size_t k = 0; k < v.size() && k < 10; k++)
        out.push_back({{"image", v[k].first}, {"rms_px", v[k].second}});
    return out;
}

std::string csv_field(const std::string &x)
{
    if (x.find_first_of(",\"\n") == std::string::npos) return x;
    std::string o = "\"";
    for (char c : x) o += c == '"' ? std::string("\"\"") : std::string(1, c);
    return o + "\"";
}

// The output folder (-o) of a calibration, written whole or not at all: the command checks every option
// and input and solves first; only then are the files written, into a staging folder beside DIR, and
// moved into DIR together (each rename atomic). A command that fails leaves DIR as it was.
class OutDir
{
  public:
    explicit OutDir(const std::string &dir) : dir_(dir)
    {
        if (dir_.empty()) return;
        std::error_code ec;
        const auto st = std::filesystem::status(dir_, ec);
        if (std::filesystem::exists(st) && !std::filesystem::is_directory(st))
            input_error(dir_, "-o: exists and is not a folder");
    }
    OutDir(const OutDir &) = delete;
    OutDir &operator=(const OutDir &) = delete;
    ~OutDir()
    {
        std::error_code ec;
        if (!tmp_.empty()) std::filesystem::remove_all(tmp_, ec);
    }
    bool on() const { return !dir_.empty(); }
    // where `name` will be once written (what the outputs name)
    std::string final_path(const std::string &name) const { return dir_ + "/" + name; }
    // where to write `name` now: the staging folder (created on first use)
    std::string stage(const std::string &name)
    {
        if (tmp_.empty()) {
            std::filesystem::path d = std::filesystem::path(dir_).lexically_normal();
            if (d.filename().empty()) d = d.parent_path();
            const std::filesystem::path parent = d.parent_path().empty() ? "." : d.parent_path();
            tmp_ = (parent / ("." + d.filename().string() + ".partial-" + std::to_string(getpid()))).string();
            std::error_code ec;
            std::filesystem::remove_all(tmp_, ec);
            if (!std::filesystem::create_directories(tmp_, ec) || ec)
                throw std::runtime_error(dir_ + ": cannot write the output folder (" + ec.message() + ")");
        }
        names_.push_back(name);
        return tmp_ + "/" + name;
    }
    // moves every staged file into DIR
    void commit()
    {
        std::error_code ec;
        std::filesystem::create_directories(dir_, ec);
        if (ec) throw std::runtime_error(dir_ + ": cannot write the output folder (" + ec.message() + ")");
        for (const std::string &n : names_) {
            std::filesystem::rename(tmp_ + "/" + n, dir_ + "/" + n, ec);
            if (ec) throw std::runtime_error(dir_ + "/" + n + ": cannot write it (" + ec.message() + ")");
        }
    }

  private:
    std::string dir_, tmp_;
    std::vector<std::string> names_;
};

// A camera's warnings, the coverage warning naming its plot when one is written.
std::vector<std::string> warnings_with_plots(const CamCalResult &r, const OutDir &out)
{
    std::vector<std::string> w = r.warnings;
    if (out.on())
        for (std::string &x : w)
            if (!r.coverage.warning.empty() && x == r.coverage.warning)
                x += " (the cells: " + out.final_path(r.name + "_residuals.png") + ")";
    return w;
}

// Every image of a camera: its stage position, outline rms, used or rejected, and why.
std::string views_csv(const CamCalResult &r, const std::vector<SphereView> &views)
{
    std::ostringstream f;
    f << "image,x_mm,y_mm,z_mm,points,rms_px,status,why\n";
    for (const SphereView &v : views) {
        std::string status = "used", why;
        double rms = NAN;
        for (const auto &x : r.view_rms)
            if (x.first == v.image) rms = x.second;
        for (const auto &x : r.rejected)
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

// Camera b's pose in camera a's frame as OpenCV's stereoCalibrate writes it (common/camera.h).
void write_stereo_yaml(const std::string &path, const CamCalResult &a, const CamCalResult &b)
{
    const RelativePose p = relative_pose(a, b);
    save_stereo_yaml(path, a.name, a.cam, b.name, b.cam, p.rvec, p.tvec_mm);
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

// Each pair (the first camera, camera k): <cam0>-<camK>.stereo.yaml.
void write_stereo_files(OutDir &out, json &relative_poses, const std::vector<CamCalResult> &cams)
{
    for (size_t i = 1; i < cams.size(); i++) {
        const std::string name = cams[0].name + "-" + cams[i].name + ".stereo.yaml";
        write_stereo_yaml(out.stage(name), cams[0], cams[i]);
        relative_poses[i - 1]["stereo_yaml"] = out.final_path(name);
    }
}

} // namespace

// calibrate-camera: measures every camera of RIG.json, calibrates (known positions: each camera on its
// own; unknown: all together), and only then writes -o: <camera>.yaml, <camera>.pose.yaml, each pair's
// stereo YAML, calibration.json, the views and the maps; with --truth scores the result.
int cmd_calibrate_camera(const CalibrateCameraOpts &cmd)
{
    OutDir out(cmd.out);
    const Rig rig = load_rig(cmd.rig);
    const json truth = cmd.truth.empty() ? json() : parse_json_input(read_input_file(cmd.truth), cmd.truth);
    json jr = {{"rig", cmd.rig}, {"cameras", json::array()}, {"relative_poses", json::array()}};
    std::vector<CamCalResult> res;
    std::vector<std::vector<SphereView>> allviews;
    const bool known = rig.cameras[0].positions_known;
    SeenImages seen; // one picture under two names is refused, across the cameras too
    for (const RigCamera &rc : rig.cameras) {
        if (!cmd.json_out && isatty(2))
            std::fprintf(stderr, "  calibrate-camera: measuring %s (%zu frames)\n", rc.name.c_str(),
                         rc.frames.size());
        allviews.push_back(measure_rig_camera(rc, &seen));
    }
    if (known)
        for (size_t ci = 0; ci < rig.cameras.size(); ci++) {
            const RigCamera &rc = rig.cameras[ci];
            res.push_back(calibrate_camera_views(allviews[ci], rig.radius_mm, rc.width, rc.height, rc.name,
                                                 cmd.max_rms_px));
            for (const auto &x : res.back().rejected)
                std::fprintf(stderr, "ballcal: %s: %s: left out of the solve: %s\n", rc.name.c_str(),
                             printable(x.first).c_str(), x.second.c_str());
        }
    else {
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
        json jc = camera_json(rc.name, r, known);
        const std::vector<std::string> warnings = warnings_with_plots(r, out);
        jc["warnings"] = warnings;
        jc["coverage"] = coverage_json(r.coverage);
        jc["worst_images"] = worst_images_json(r);
        if (!truth.is_null() && ci < truth["cameras"].size())
            truth_json(jc, truth, ci, rc, r, allviews[ci], known, cmd.opencv);
        if (!cmd.json_out) print_camera(rc.name, r, jc, known, warnings);
        jr["cameras"].push_back(jc);
    }
    for (size_t i = 1; i < res.size(); i++)
        jr["relative_poses"].push_back(relative_pose_json(res, i, truth, cmd.json_out));
    if (out.on()) { // every check passed: the files
        for (size_t ci = 0; ci < rig.cameras.size(); ci++) {
            const CamCalResult &r = res[ci];
            json &jc = jr["cameras"][ci];
            std::vector<std::array<double, 2>> centres; // where the spheres were measured
            for (const SphereView &v : allviews[ci]) centres.push_back({v.ecx, v.ecy});
            write_camera_files(out, jc, r, centres, "spheres");
            const std::string vc = r.name + "_views.csv";
            write_text_file(out.stage(vc), views_csv(r, allviews[ci]), "views table");
            jc["views_csv"] = out.final_path(vc);
        }
        write_stereo_files(out, jr["relative_poses"], res);
        write_text_file(out.stage("calibration.json"), jr.dump(1) + "\n", "calibration");
        out.commit();
    }
    if (cmd.json_out) std::cout << jr.dump() << "\n";
    return 0;
}

} // namespace ballcal::cli

// ---- calibrate-wand ---------------------------------------------------------------------------

namespace ballcal::cli
{

namespace
{

// The truth's cameras and held-out balls carried into the calibration's world, as score_camera reads them:
// per camera {fx, fy, cx, cy, heldout: [{stage_mm, u, v}]}. The calibration's world (camera 0's frame as
// solved) is the truth's camera 0 frame only up to the gauge the outlines leave (a small rotation that
// trades against the principal points): the truth's world is carried into it by the rigid motion that
// best fits the solve's ball centres of the frames it used to the truth's (Umeyama).
json wand_truth_camera(const json &truth, size_t ci, const Eigen::Matrix3d &R, const Eigen::Vector3d &t)
{
    json tc = truth["cameras"][ci];
    tc["heldout"] = json::array();
    const std::string cam = tc["name"].get<std::string>();
    for (const auto &f : truth["heldout"])
        for (const auto &b : f["balls"]) {
            const Eigen::Vector3d X =
                R * Eigen::Vector3d(b["center_mm"][0].get<double>(), b["center_mm"][1].get<double>(),
                                    b["center_mm"][2].get<double>()) +
                t;
            tc["heldout"].push_back(
                {{"stage_mm", {X(0), X(1), X(2)}}, {"u", b["proj"][cam][0]}, {"v", b["proj"][cam][1]}});
        }
    return tc;
}

// The rigid motion truth world -> the solve's world from the frames the solve used; its rms, mm.
double wand_alignment(const WandSession &s, const WandCalResult &r, const json &truth, Eigen::Matrix3d &R,
                      Eigen::Vector3d &t)
{
    std::map<int, const json *> tf;
    for (const auto &f : truth["frames"]) tf[f["frame"].get<int>()] = &f;
    Eigen::Matrix3Xd A(3, 0), B(3, 0);
    std::vector<Eigen::Vector3d> a, b;
    for (size_t f = 0; f < s.frames.size(); f++) {
        if (r.frames[f].rejected || !tf.count(s.frames[f].id)) continue;
        const json &balls = (*tf[s.frames[f].id])["balls"];
        std::vector<Eigen::Vector3d> T, E;
        for (size_t k = 0; k < s.wand.balls.size() && k < balls.size(); k++) {
            const auto P = wand_ball(s, r, f, k);
            T.emplace_back(balls[k]["center_mm"][0].get<double>(), balls[k]["center_mm"][1].get<double>(),
                           balls[k]["center_mm"][2].get<double>());
            E.emplace_back(P[0], P[1], P[2]);
        }
        if (s.wand.symmetric() && T.size() == 2) { // its ends are not named: the middle
            a.push_back(0.5 * (T[0] + T[1]));
            b.push_back(0.5 * (E[0] + E[1]));
        } else {
            a.insert(a.end(), T.begin(), T.end());
            b.insert(b.end(), E.begin(), E.end());
        }
    }
    A.resize(3, long(a.size()));
    B.resize(3, long(b.size()));
    for (size_t k = 0; k < a.size(); k++) A.col(long(k)) = a[k], B.col(long(k)) = b[k];
    const Eigen::Matrix4d T = Eigen::umeyama(A, B, false);
    R = T.topLeftCorner<3, 3>();
    t = T.topRightCorner<3, 1>();
    double ss = 0;
    for (size_t k = 0; k < a.size(); k++) ss += (R * a[k] + t - b[k]).squaredNorm();
    return std::sqrt(ss / double(std::max<size_t>(1, a.size())));
}

// The cameras of one wand solve against the truth: f, principal point, relative pose, held-out centres.
json wand_scores(const WandSession &s, const WandCalResult &r, const json &truth)
{
    json out = json::array();
    Eigen::Matrix3d Ra;
    Eigen::Vector3d ta;
    const double arms = wand_alignment(s, r, truth, Ra, ta);
    for (size_t i = 0; i < r.cams.size() && i < truth["cameras"].size(); i++) {
        const CamScore sc =
            score_camera(r.cams[i].cam, r.cams[i].rvec, r.cams[i].tvec, wand_truth_camera(truth, i, Ra, ta));
        json j = {{"name", r.cams[i].name},
                  {"f_error_percent", sc.f_err_pct},
                  {"fy_error_percent", sc.fy_err_pct},
                  {"cx_error_px", sc.cx_err},
                  {"cy_error_px", sc.cy_err},
                  {"heldout_rms_px", sc.heldout_rms},
                  {"heldout_worst_px", sc.heldout_worst},
                  {"heldout", sc.heldout},
                  {"ball_centres_rms_mm", arms}};
        if (i > 0) {
            auto arr = [&](size_t k, const char *key) {
                const json &c = truth["cameras"][k][key];
                return std::array<double, 3>{c[0].get<double>(), c[1].get<double>(), c[2].get<double>()};
            };
            const RelativePose p = relative_pose(r.cams[0], r.cams[i]);
            j["rotation_error_deg"] = rotation_error_deg(p, arr(0, "rvec"), arr(i, "rvec"));
            // the true relative translation: t_i - R_rel t_0
            double R0t[3], Rit[3];
            const std::array<double, 3> rv0 = arr(0, "rvec"), rvi = arr(i, "rvec"), t0 = arr(0, "tvec"),
                                        ti = arr(i, "tvec");
            // X_i = R_i R_0^T (X_0 - t_0) + t_i
            const std::array<double, 3> nrv0 = {-rv0[0], -rv0[1], -rv0[2]};
            const double mt0[3] = {-t0[0], -t0[1], -t0[2]};
            ceres::AngleAxisRotatePoint(nrv0.data(), mt0, R0t);
            ceres::AngleAxisRotatePoint(rvi.data(), R0t, Rit);
            const double tt[3] = {Rit[0] + ti[0], Rit[1] + ti[1], Rit[2] + ti[2]};
            const double e = std::hypot(p.tvec_mm[0] - tt[0], p.tvec_mm[1] - tt[1], p.tvec_mm[2] - tt[2]);
            j["translation_error_percent"] = 100 * e / std::hypot(tt[0], tt[1], tt[2]);
        }
        out.push_back(j);
    }
    return out;
}

} // namespace

int cmd_calibrate_wand(const CalibrateWandOpts &cmd)
{
    OutDir out(cmd.out);
    const WandSession s = load_wand_session(cmd.wand);
    if (cmd.axis.size() == 2) { // two frames of the solve, checked before anything is measured
        for (int id : cmd.axis) {
            bool solve = false, check = false;
            for (const auto &f : s.frames) solve = solve || f.id == id;
            for (const auto &f : s.check_frames) check = check || f.id == id;
            if (!solve)
                input_error(s.path,
                            "--axis: no frame " + std::to_string(id) + " among its frames" +
                                (check ? " (it is a check frame, which the solve does not use)" : ""));
        }
        if (cmd.axis[0] == cmd.axis[1])
            input_error(s.path, "--axis: F1 and F2 are both frame " + std::to_string(cmd.axis[0]) +
                                    ": the axis needs the bar in two places");
    }
    const json truth = cmd.truth.empty() ? json() : parse_json_input(read_input_file(cmd.truth), cmd.truth);
    const bool progress = !cmd.json_out && isatty(2);
    Rig rig;
    if (!cmd.stage.empty()) {
        rig = load_rig(cmd.stage);
        if (!rig.cameras[0].positions_known)
            input_error(cmd.stage, "has no stage positions (its CSVs name images alone): a mixed rig needs "
                                   "stage-known positions");
        for (const RigCamera &rc : rig.cameras) {
            size_t ci = s.cameras.size();
            for (size_t i = 0; i < s.cameras.size(); i++)
                if (s.cameras[i].name == rc.name) ci = i;
            if (ci == s.cameras.size())
                input_error(cmd.stage, "camera '" + rc.name + "' is not one of WAND.json's cameras");
            if (rc.width != s.cameras[ci].width || rc.height != s.cameras[ci].height)
                input_error(cmd.stage, "camera '" + rc.name + "' is " + std::to_string(rc.width) + " x " +
                                           std::to_string(rc.height) + " there and " +
                                           std::to_string(s.cameras[ci].width) + " x " +
                                           std::to_string(s.cameras[ci].height) + " in WAND.json");
        }
    }
    // every image measured before the solve, check frames too: one picture under two names is refused
    SeenImages seen;
    const std::vector<WandObs> obs = measure_wand_frames(s, s.frames, progress, &seen);
    const std::vector<WandObs> cobs = measure_wand_frames(s, s.check_frames, progress, &seen);
    WandCalOptions opt;
    opt.max_rms_px = cmd.max_rms_px;
    WandStage stage;
    if (!cmd.stage.empty()) { // a mixed rig: the stage's spheres, each camera's by its name in WAND.json
        stage.radius_mm = rig.radius_mm;
        stage.views.resize(s.cameras.size());
        for (const RigCamera &rc : rig.cameras)
            for (size_t i = 0; i < s.cameras.size(); i++)
                if (s.cameras[i].name == rc.name) stage.views[i] = measure_rig_camera(rc, &seen);
        opt.stage = &stage;
    }
    const WandCalResult r = calibrate_wand(s, obs, opt);
    // everything the output holds is computed before anything is written: the axis frame, the check frames
    const WandAxis ax = cmd.axis.size() == 2 ? wand_axis(s, r, cmd.axis[0], cmd.axis[1]) : WandAxis{};
    const std::vector<WandFrame> chk = s.check_frames.empty()
                                           ? std::vector<WandFrame>{}
                                           : check_wand_frames(s, r, cobs, s.check_frames.size());
    const Wand::Length &L0 = s.wand.lengths[0];
    json jr = {{"wand", cmd.wand},
               {"start", r.start},
               {"start_tests", r.start_tests},
               {"frames", s.frames.size()},
               {"frames_used", r.frames_used},
               {"renamed", r.renamed},
               {"scale_sigma_percent", 100 * r.scale_sigma_rel},
               {"length_free_triangulation_rms_mm", r.length_rms_mm},
               {"length_check",
                {{"given_mm", L0.mm},
                 {"given_sigma_mm", L0.sigma_mm},
                 {"from_radii_mm", r.length_free_mm},
                 {"from_radii_sigma_mm", r.length_free_sigma_mm},
                 {"check_sigma_mm", r.length_check_sigma_mm},
                 {"sigmas", r.length_sigmas},
                 {"warned_beyond_sigmas", kLengthWarnSigmas},
                 {"refused_beyond_sigmas", kLengthRefuseSigmas},
                 {"warning", r.length_warning}}},
               {"cameras", json::array()},
               {"relative_poses", json::array()}};
    const json scores = truth.is_null() ? json() : wand_scores(s, r, truth);
    for (size_t i = 0; i < r.cams.size(); i++) {
        const CamCalResult &c = r.cams[i];
        json jc = camera_json(c.name, c, false);
        const std::vector<std::string> warnings = warnings_with_plots(c, out);
        jc["warnings"] = warnings;
        jc["coverage"] = coverage_json(c.coverage);
        if (!scores.is_null()) jc["truth"] = scores[i];
        if (!cmd.json_out) {
            print_camera(c.name, c, json::object(), false, warnings);
            if (!scores.is_null()) {
                const json &t = scores[i];
                std::printf(
                    "  against truth: f %+.4f%%, principal point %+.3f, %+.3f px; held-out centres %.4f px "
                    "rms (worst %.4f, %d)\n",
                    t["f_error_percent"].get<double>(), t["cx_error_px"].get<double>(),
                    t["cy_error_px"].get<double>(), t["heldout_rms_px"].get<double>(),
                    t["heldout_worst_px"].get<double>(), t["heldout"].get<int>());
            }
        }
        jr["cameras"].push_back(jc);
    }
    for (size_t i = 1; i < r.cams.size(); i++) {
        json jp = relative_pose_json(r.cams, i, truth, cmd.json_out);
        if (!scores.is_null()) {
            jp["translation_error_percent"] = scores[i]["translation_error_percent"];
            if (!cmd.json_out)
                std::printf("  translation against truth: %.4f %% of the baseline\n",
                            scores[i]["translation_error_percent"].get<double>());
        }
        jr["relative_poses"].push_back(jp);
    }
    if (!r.length_warning.empty())
        std::fprintf(stderr, "ballcal: warning: %s: %s\n", s.path.c_str(), r.length_warning.c_str());
    if (!cmd.json_out && std::isfinite(r.length_free_sigma_mm))
        std::printf("the length against the radii: with the length free the outlines put the centres %s mm "
                    "apart, %.3g sigma (1 sigma %s mm with the stated one and the model's) from the wand's "
                    "%.6g mm\n",
                    value_pm(r.length_free_mm, r.length_free_sigma_mm).c_str(), r.length_sigmas,
                    sig3(r.length_check_sigma_mm).c_str(), L0.mm);
    if (r.has_stage) {
        json sj = {{"rig", cmd.stage},
                   {"radius_mm", stage.radius_mm},
                   {"rvec_stage_to_world", r.stage_rvec},
                   {"tvec_stage_to_world_mm", r.stage_tvec},
                   {"rvec_sigma_rad", r.stage_rvec_sigma},
                   {"tvec_sigma_mm", r.stage_tvec_sigma},
                   {"views", r.stage_views},
                   {"rms_px", r.stage_rms},
                   {"rejected", json::array()}};
        for (const auto &x : r.stage_rejected)
            sj["rejected"].push_back({{"image", x.first}, {"why", x.second}});
        if (!truth.is_null()) { // the truth's stage is its world: camera 0's pose is stage -> camera 0
            const json &t0 = truth["cameras"][0];
            RelativePose p;
            p.rvec = r.stage_rvec;
            const double rot_err = rotation_error_deg(
                p, {0, 0, 0},
                {t0["rvec"][0].get<double>(), t0["rvec"][1].get<double>(), t0["rvec"][2].get<double>()});
            const double te = std::hypot(r.stage_tvec[0] - t0["tvec"][0].get<double>(),
                                         r.stage_tvec[1] - t0["tvec"][1].get<double>(),
                                         r.stage_tvec[2] - t0["tvec"][2].get<double>());
            sj["truth"] = {{"rotation_error_deg", rot_err}, {"translation_error_mm", te}};
        }
        jr["stage"] = sj;
        if (!cmd.json_out) {
            std::printf("stage (%s): pose in the world rvec %.6f %.6f %.6f (1 sigma %.2g %.2g %.2g rad), "
                        "tvec %.3f %.3f "
                        "%.3f mm (1 sigma %.2g %.2g %.2g)",
                        cmd.stage.c_str(), r.stage_rvec[0], r.stage_rvec[1], r.stage_rvec[2],
                        r.stage_rvec_sigma[0], r.stage_rvec_sigma[1], r.stage_rvec_sigma[2], r.stage_tvec[0],
                        r.stage_tvec[1], r.stage_tvec[2], r.stage_tvec_sigma[0], r.stage_tvec_sigma[1],
                        r.stage_tvec_sigma[2]);
            if (sj.contains("truth"))
                std::printf("; against truth %.5f deg, %.4f mm",
                            sj["truth"]["rotation_error_deg"].get<double>(),
                            sj["truth"]["translation_error_mm"].get<double>());
            std::printf("\n");
            for (size_t i = 0; i < r.stage_views.size(); i++)
                if (r.stage_views[i])
                    std::printf("  %s: %d stage images, outline rms %.4f px\n", s.cameras[i].name.c_str(),
                                r.stage_views[i], r.stage_rms[i]);
            for (const auto &x : r.stage_rejected)
                std::printf("  left out: %s: %s\n", x.first.c_str(), x.second.c_str());
        }
    }
    if (cmd.axis.size() == 2) { // the axis frame: the cameras' poses from it, beside those from camera 0
        json ja = {{"frames", cmd.axis},
                   {"origin_mm", {ax.origin(0), ax.origin(1), ax.origin(2)}},
                   {"cameras", json::array()}};
        json Rm = json::array();
        for (int a = 0; a < 3; a++) Rm.push_back({ax.R(a, 0), ax.R(a, 1), ax.R(a, 2)});
        ja["R_world_to_axis"] = Rm;
        for (size_t i = 0; i < r.cams.size(); i++) {
            json jc = {{"name", r.cams[i].name}, {"rvec", ax.rvec[i]}, {"tvec_mm", ax.tvec[i]}};
            if (out.on()) jc["pose"] = out.final_path(r.cams[i].name + ".axis.pose.yaml");
            ja["cameras"].push_back(jc);
        }
        jr["axis"] = ja;
        if (!cmd.json_out)
            std::printf("axis frame (frames %d, %d): origin %.2f %.2f %.2f mm in %s's frame%s\n", cmd.axis[0],
                        cmd.axis[1], ax.origin(0), ax.origin(1), ax.origin(2), r.cams[0].name.c_str(),
                        out.on() ? "; <camera>.axis.pose.yaml written" : "");
    }
    // rejected and corrected, by name; the worst views
    json rej = json::array(), notes = json::array();
    std::vector<const WandView *> used;
    for (const auto &v : r.views) {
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
    std::sort(used.begin(), used.end(),
              [](const WandView *a, const WandView *b) { return a->rms_px > b->rms_px; });
    json worst = json::array();
    for (size_t k = 0; k < used.size() && k < 10; k++)
        worst.push_back({{"image", used[k]->image}, {"rms_px", used[k]->rms_px}, {"balls", used[k]->balls}});
    jr["rejected"] = rej;
    jr["notes"] = notes;
    jr["worst_views"] = worst;
    // per frame: the bar's length from a free triangulation, used or left out and why
    json fl = json::array();
    for (const auto &f : r.frames)
        fl.push_back(
            {{"frame", f.id}, {"length_error_mm", f.length_error_mm}, {"used", !f.rejected}, {"why", f.why}});
    jr["frame_lengths"] = fl;
    if (!cmd.json_out) {
        std::printf("start: %s\n", r.start.c_str());
        std::printf(
            "frames: %d of %zu used; the bar triangulated freely: %.4f mm rms off its length; %d names "
            "corrected by projection\n",
            r.frames_used, s.frames.size(), r.length_rms_mm, r.renamed);
        for (const auto &x : rej)
            std::printf("  left out: %s (frame %d, %s): %s\n", x["image"].get<std::string>().c_str(),
                        x["frame"].get<int>(), x["camera"].get<std::string>().c_str(),
                        x["why"].get<std::string>().c_str());
        for (const auto &x : notes)
            std::printf("  note: %s (frame %d): %s\n", x["image"].get<std::string>().c_str(),
                        x["frame"].get<int>(), x["note"].get<std::string>().c_str());
        if (!worst.empty())
            std::printf("  worst view used: %s, %.4f px rms\n", worst[0]["image"].get<std::string>().c_str(),
                        worst[0]["rms_px"].get<double>());
    }
    // check frames: the bar measured in frames the solve did not see
    if (!s.check_frames.empty()) {
        ErrorStats e;
        json jf = json::array();
        for (const auto &f : chk) {
            jf.push_back({{"frame", f.id}, {"length_error_mm", f.length_error_mm}, {"why", f.why}});
            if (std::isfinite(f.length_error_mm)) e.add(std::fabs(f.length_error_mm));
        }
        const double L = L0.mm;
        jr["check_frames"] = {{"frames", chk.size()},       {"measured", e.n},
                              {"length_rms_mm", e.rms(0)},  {"length_rms_percent", 100 * e.rms(0) / L},
                              {"length_worst_mm", e.worst}, {"list", jf}};
        if (!cmd.json_out)
            std::printf("check frames: the bar's length in %d of %zu frames not in the solve: %.4f mm rms "
                        "(%.4f %% of %.6g mm), worst %.4f mm\n",
                        e.n, chk.size(), e.rms(0), 100 * e.rms(0) / L, L, e.worst);
    }
    // the anchor method on the same frames
    if (cmd.centres) {
        WandCalOptions co;
        co.centres_only = true;
        co.max_rms_px = 10;
        try {
            const WandCalResult a = calibrate_wand(s, obs, co);
            json ja = {
                {"method", "ellipse centres as the centres' images, the same start and length constraint"},
                {"cameras", json::array()}};
            for (size_t i = 0; i < a.cams.size(); i++)
                ja["cameras"].push_back({{"name", a.cams[i].name},
                                         {"fx", a.cams[i].cam.fx},
                                         {"cx", a.cams[i].cam.cx},
                                         {"cy", a.cams[i].cam.cy},
                                         {"rms_px", a.cams[i].rms}});
            if (!truth.is_null()) ja["truth"] = wand_scores(s, a, truth);
            jr["centres"] = ja;
            if (!cmd.json_out && !truth.is_null()) {
                std::printf("against the anchor method (ellipse centres), errors against truth, outlines / "
                            "centres:\n");
                for (size_t i = 0; i < a.cams.size(); i++) {
                    const json &o = scores[i], &c = ja["truth"][i];
                    std::printf(
                        "  %s: f %+.4f / %+.4f %%, cx %+.3f / %+.3f px, cy %+.3f / %+.3f px, held-out "
                        "%.4f / %.4f px",
                        a.cams[i].name.c_str(), o["f_error_percent"].get<double>(),
                        c["f_error_percent"].get<double>(), o["cx_error_px"].get<double>(),
                        c["cx_error_px"].get<double>(), o["cy_error_px"].get<double>(),
                        c["cy_error_px"].get<double>(), o["heldout_rms_px"].get<double>(),
                        c["heldout_rms_px"].get<double>());
                    if (i > 0)
                        std::printf(", rotation %.5f / %.5f deg, translation %.4f / %.4f %%",
                                    o["rotation_error_deg"].get<double>(),
                                    c["rotation_error_deg"].get<double>(),
                                    o["translation_error_percent"].get<double>(),
                                    c["translation_error_percent"].get<double>());
                    std::printf("\n");
                }
            }
        } catch (const std::runtime_error &e) {
            jr["centres"] = {{"error", e.what()}};
            if (!cmd.json_out) std::printf("the anchor method failed: %s\n", e.what());
        }
    }
    if (out.on()) { // every check passed: the files
        for (size_t i = 0; i < r.cams.size(); i++)
            write_camera_files(out, jr["cameras"][i], r.cams[i], r.cams[i].coverage.seen, "balls");
        write_stereo_files(out, jr["relative_poses"], r.cams);
        if (cmd.axis.size() == 2)
            for (size_t i = 0; i < r.cams.size(); i++)
                save_pose_yaml(out.stage(r.cams[i].name + ".axis.pose.yaml"), Pose{ax.rvec[i], ax.tvec[i]});
        std::ostringstream v;
        v << "frame,camera,image,balls,rms_px,status,why\n";
        for (const auto &x : r.views)
            v << s.frames[x.frame].id << "," << csv_field(s.cameras[x.cam].name) << "," << csv_field(x.image)
              << "," << x.balls << "," << x.rms_px << "," << (x.rejected ? "rejected" : "used") << ","
              << csv_field(x.why) << "\n";
        write_text_file(out.stage("views.csv"), v.str(), "views table");
        std::ostringstream fc;
        fc << "frame,length_error_mm,status,why\n";
        for (const auto &f : r.frames)
            fc << f.id << "," << f.length_error_mm << "," << (f.rejected ? "rejected" : "used") << ","
               << csv_field(f.why) << "\n";
        write_text_file(out.stage("frames.csv"), fc.str(), "frames table");
        write_text_file(out.stage("calibration.json"), jr.dump(1) + "\n", "calibration");
        out.commit();
    }
    if (cmd.json_out) std::cout << jr.dump() << "\n";
    return 0;
}

} // namespace ballcal::cli
