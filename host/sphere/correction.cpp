// `ballcal sphere fit-correction` and `ballcal sphere ideal`: Gu 2012's
// workflow (§4.1): ideal points from stage positions, the eq. 13 fit, and
// the board parameter file.
#include "sphere/correction.h"

#include "common/exit_codes.h"
#include "common/input.h"
#include "common/output.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "sphere/bias.h"
#include "common/printable.h"

namespace ballcal
{

CorrectionFit fit_correction(const FitCorrectionOpts &opts)
{
    CorrectionFit out;
    // Every input is read and checked before the fit, and nothing is written before the fit passed.
    Params p;
    if (!opts.base.empty()) p = load_params_json(opts.base);
    if (!opts.camera.empty()) p.camera = load_camera_yaml(opts.camera);
    if (opts.principal.empty() && !p.camera)
        throw UsageError(
            "--principal cx,cy is needed (or --camera CAM.yaml, whose principal point it takes)");
    if (!opts.principal.empty() && opts.principal.size() != 2) throw UsageError("--principal must be cx,cy");
    const double u0 = opts.principal.empty() ? p.camera->cx : opts.principal[0];
    const double v0 = opts.principal.empty() ? p.camera->cy : opts.principal[1];
    // eq. 12's centre may be the image's (the seed's way), but a user who gives both should hear they differ
    if (!opts.principal.empty() && p.camera && std::hypot(u0 - p.camera->cx, v0 - p.camera->cy) > 1) {
        char w[200];
        std::snprintf(w, sizeof w,
                      "warning: --principal (%.2f, %.2f) is %.1f px from the camera's principal point "
                      "(%.2f, %.2f): eq. 12 is fitted about --principal",
                      u0, v0, std::hypot(u0 - p.camera->cx, v0 - p.camera->cy), p.camera->cx, p.camera->cy);
        out.notices.push_back(w);
    }
    if (!opts.report.empty()) {
        std::error_code ec;
        if (opts.report == opts.out || std::filesystem::equivalent(opts.report, opts.out, ec))
            throw UsageError("--report and -o name the same file (" + opts.out +
                             "): PARAMS.json holds the board's parameters, the report goes beside it");
    }
    for (const std::string *f : {&opts.out, &opts.report}) {
        if (f->empty()) continue;
        const std::filesystem::path dir = std::filesystem::path(*f).parent_path();
        if (!dir.empty() && !std::filesystem::is_directory(dir))
            input_error(*f, "cannot be written: its folder " + dir.string() + " does not exist");
    }
    // The core applies eq. 12 where the pairs must be fitted: with a camera in the parameters, to the
    // undistorted ellipse centre (then distorts the result); without one, to the pixel as measured.
    const std::vector<Pair> pairs =
        p.camera ? undistort_pairs(load_pairs_csv(opts.pairs), *p.camera) : load_pairs_csv(opts.pairs);
    check_pair_roles(pairs, u0, v0, opts.pairs);
    PolyFitReport rep;
    try {
        rep = fit_poly(pairs, u0, v0, opts.limits);
    } catch (const std::runtime_error &e) {
        throw std::runtime_error(opts.pairs + ": " + e.what());
    }
    for (const auto &x : rep.rejected)
        out.notices.push_back(printable(opts.pairs) + ": line " + std::to_string(x.line) +
                              ": left out of the fit: " + x.why);
    p.poly = rep.poly;
    if (p.correction == "exact")
        rep.warnings.push_back("correction set to poly (" + opts.base +
                               " said exact): the file written applies the fit just made");
    p.correction = "poly";
    const bc_params fixedp = to_fixed(p, opts.out); // range check before writing anything
    (void)fixedp;
    // PARAMS.json is the board parameter file and nothing else: `sphere detect --params` and `board flash`
    // read it as written. The fit's figures go to --report (and to stdout with --json).
    nlohmann::json r = {
        {"points", rep.points},          {"rms_u_px", rep.rms_u},      {"rms_v_px", rep.rms_v},
        {"worst_u_px", rep.worst_u},     {"worst_v_px", rep.worst_v},  {"loo_rms_px", rep.loo_rms},
        {"loo_worst_px", rep.loo_worst}, {"condition", rep.condition}, {"inputs", opts.pairs}};
    nlohmann::json rej = nlohmann::json::array();
    for (const auto &x : rep.rejected)
        rej.push_back({{"line", x.line}, {"error_px", x.error_px}, {"why", x.why}});
    r["rejected"] = rej;
    r["params"] = opts.out;
    r["warnings"] = rep.warnings;
    r["a"] = rep.poly.a;
    r["b"] = rep.poly.b;
    out.params = p;
    out.fit = rep;
    out.u0 = u0;
    out.v0 = v0;
    out.report = std::move(r);
    return out;
}

void write_correction(const CorrectionFit &f, const FitCorrectionOpts &opts)
{
    if (!opts.report.empty()) write_text_file(opts.report, f.report.dump(1) + "\n", "fit report");
    write_text_file(opts.out, params_to_json(f.params).dump(1) + "\n", "parameter file");
}

std::vector<std::vector<std::array<double, 3>>> load_session_positions(const std::string &path,
                                                                       std::vector<std::vector<int>> *lines)
{
    const CsvTable t = parse_csv(read_input_file(path), path);
    const bool grouped = t.header == std::vector<std::string>{"position", "x_mm", "y_mm", "z_mm"};
    if (!grouped && t.header != std::vector<std::string>{"x_mm", "y_mm", "z_mm"})
        input_error(path, "header must be position,x_mm,y_mm,z_mm (several spheres per stage position) or "
                          "x_mm,y_mm,z_mm (one sphere per position), not " +
                              csv_header_text(t.header));
    std::vector<std::vector<std::array<double, 3>>> pos;
    for (const CsvRow &r : t.rows) {
        if (r.cells.size() != t.header.size())
            t.error(r, "expected " + std::to_string(t.header.size()) + " values");
        size_t k = pos.size();
        if (grouped) {
            const double p = t.number(r, 0, 0, 100000);
            if (p != std::floor(p)) t.error(r, "the position must be a whole number");
            k = size_t(p);
            if (k != pos.size() && k + 1 != pos.size())
                t.error(
                    r,
                    "position " + std::to_string(k) + " after position " + std::to_string(pos.size() - 1) +
                        ": positions must run 0, 1, 2, ... in the stage's order, each one's rows together");
        }
        if (k == pos.size()) pos.emplace_back();
        if (lines) {
            lines->resize(pos.size());
            (*lines)[k].push_back(r.line);
        }
        const size_t o = grouped ? 1 : 0;
        pos[k].push_back(
            {t.number(r, o, -1e6, 1e6), t.number(r, o + 1, -1e6, 1e6), t.number(r, o + 2, -1e6, 1e6)});
        if (pos[k].size() > 64)
            t.error(r, "more than 64 spheres at one position (a RESULT carries at most 64)");
    }
    if (pos.empty()) input_error(path, "no positions");
    return pos;
}

StagePoints project_stage_positions(const std::string &positions, const Camera &cam,
                                    const std::string &pose_file, double min_depth_mm)
{
    const Pose pose = load_pose_file(pose_file);
    std::vector<std::vector<int>> lines;
    const auto pos = load_session_positions(positions, &lines);
    const cv::Mat rvec = (cv::Mat_<double>(3, 1) << pose.rvec[0], pose.rvec[1], pose.rvec[2]);
    const cv::Mat tvec = (cv::Mat_<double>(3, 1) << pose.tvec[0], pose.tvec[1], pose.tvec[2]);
    cv::Mat R;
    cv::Rodrigues(rvec, R);
    const cv::Mat K = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    const cv::Mat D =
        (cv::Mat_<double>(1, 5) << cam.dist[0], cam.dist[1], cam.dist[2], cam.dist[3], cam.dist[4]);
    StagePoints out;
    out.grouped = false;
    for (size_t k = 0; k < pos.size(); k++) {
        std::vector<cv::Point3d> P;
        out.camera_mm.emplace_back();
        for (size_t i = 0; i < pos[k].size(); i++) {
            const auto &p = pos[k][i];
            P.push_back({p[0], p[1], p[2]});
            const cv::Mat x = R * (cv::Mat_<double>(3, 1) << p[0], p[1], p[2]) + tvec;
            out.camera_mm.back().push_back({x.at<double>(0), x.at<double>(1), x.at<double>(2)});
            // a point on or behind the camera's plane has no image (OpenCV would mirror it)
            if (!(x.at<double>(2) > min_depth_mm))
                input_error(positions, "line " + std::to_string(lines[k][i]) + ": the position is " +
                                           std::to_string(x.at<double>(2)) +
                                           " mm in front of the camera with the pose of " + pose_file +
                                           " (behind it or on its plane): check the pose and the units (mm)");
        }
        out.grouped = out.grouped || P.size() != 1;
        std::vector<cv::Point2d> img;
        cv::projectPoints(P, rvec, tvec, K, D, img);
        out.ideal_px.emplace_back();
        for (const auto &q : img) out.ideal_px.back().push_back({q.x, q.y});
    }
    return out;
}

} // namespace ballcal
