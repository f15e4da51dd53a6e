// Line-scan files (docs/formats.md): FRAMES.json and pattern.json in, MODEL.json out and in, the score
// against a truth, and calibrate's report (the --json content and the files it writes).
#include "linescan/linescan.h"
#include "common/input.h"
#include "common/output.h"
#include "common/plot.h"
#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <filesystem>

namespace ballcal
{

using nlohmann::json;

// ---- readers --------------------------------------------------------------------

Pattern parse_pattern_json(const std::string &text, const std::string &name)
{
    const json j = parse_json_input(text, name);
    if (!j.is_object()) input_error(name, "must be a JSON object");
    check_keys(j, {"height", "stripe_width", "stripes"}, name, "");
    Pattern p;
    p.height = json_number(j, "height", name, 1e-3, 1e5);
    p.stripe_width = json_number(j, "stripe_width", name, 1e-4, 1e4);
    if (!j.contains("stripes") || !j["stripes"].is_array()) input_error(name, "stripes must be an array");
    if (j["stripes"].size() < 4 || j["stripes"].size() > 4096) input_error(name, "needs 4..4096 stripes");
    for (const auto &s : j["stripes"]) {
        check_keys(s, {"x_bottom", "x_top"}, name, "stripes[].");
        p.stripes.push_back(
            {json_number(s, "x_bottom", name, -1e5, 1e5), json_number(s, "x_top", name, -1e5, 1e5)});
    }
    for (size_t i = 1; i < p.stripes.size(); i++)
        if (p.stripes[i][0] + p.stripes[i][1] < p.stripes[i - 1][0] + p.stripes[i - 1][1])
            input_error(name, "stripes must be listed left to right (stripe " + std::to_string(i) + ")");
    return p;
}

FrameSet parse_frames_json(const std::string &text, const std::string &path)
{
    const json j = parse_json_input(text, path);
    if (!j.is_object()) input_error(path, "must be a JSON object");
    check_keys(j, {"pattern", "frames"}, path, "");
    if (!j.contains("pattern") || !(j["pattern"].is_string() || j["pattern"].is_object()))
        input_error(path, "pattern must be a file name (or pattern.json's content, an object)");
    if (!j.contains("frames") || !j["frames"].is_array() || j["frames"].empty())
        input_error(path, "frames must be a non-empty array");
    if (j["frames"].size() > 10000) input_error(path, "more than 10000 frames");
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    FrameSet fs;
    fs.path = path;
    if (j["pattern"].is_object()) {
        fs.pattern = parse_pattern_json(j["pattern"].dump(), path + ": pattern");
    } else {
        const std::string pp = (dir / j["pattern"].get<std::string>()).string();
        fs.pattern = parse_pattern_json(read_input_file(pp), pp);
    }
    for (size_t i = 0; i < j["frames"].size(); i++) {
        const json &f = j["frames"][i];
        const std::string fn = path + ": frames[" + std::to_string(i) + "]";
        if (!f.is_object() || !f.contains("image") || !f["image"].is_string())
            input_error(fn, "needs an image file name");
        check_keys(f, {"image", "stage_mm"}, fn, "");
        if (!f.contains("stage_mm") || !f["stage_mm"].is_array() || f["stage_mm"].size() != 3)
            input_error(fn, "needs stage_mm [tx, ty, tz]");
        ScanFrame sf;
        sf.image = (dir / f["image"].get<std::string>()).string();
        for (size_t k = 0; k < 3; k++) {
            if (!f["stage_mm"][k].is_number()) input_error(fn, "stage_mm must be numbers");
            sf.stage_mm[k] = f["stage_mm"][k].get<double>();
            if (!std::isfinite(sf.stage_mm[k]) || std::fabs(sf.stage_mm[k]) > 1e5)
                input_error(fn, "stage_mm out of range");
        }
        // the same file twice is not a second observation: it would shrink every 1 sigma by sqrt(2)
        for (size_t k = 0; k < fs.frames.size(); k++)
            if (std::filesystem::path(fs.frames[k].image).lexically_normal() ==
                std::filesystem::path(sf.image).lexically_normal())
                input_error(fn, "the image " + f["image"].get<std::string>() + " is listed twice (frames[" +
                                    std::to_string(k) + "] too): a copy is not a new observation");
        fs.frames.push_back(sf);
    }
    return fs;
}

FrameSet load_frames_json(const std::string &path)
{
    return parse_frames_json(read_input_file(path), path);
}

// ---- files ----------------------------------------------------------------------------

json model_to_json(const CalibReport &report, const FrameSet &frame_set)
{
    const LineScanModel &m = report.model;
    json sigma = json::object();
    json sigma_res = json::object();
    for (size_t i = 0; i < report.names.size(); i++) {
        sigma[report.names[i]] = report.sigma[i];
        sigma_res[report.names[i]] = report.sigma_residual[i];
    }
    json frames = json::array();
    for (const auto &f : frame_set.frames) frames.push_back({{"image", f.image}, {"stage_mm", f.stage_mm}});
    json rejected = json::array();
    for (const auto &x : report.rejected)
        rejected.push_back({{"image", x.image}, {"rms_px", x.rms_px}, {"why", x.why}});
    json stripes = json::array();
    for (const auto &s : frame_set.pattern.stripes) stripes.push_back({{"x_bottom", s[0]}, {"x_top", s[1]}});
    return {{"model", "ballcal-linescan-v1"},
            {"width", m.width},
            {"f_px", m.f},
            {"u0_px", m.u0},
            {"R", {{m.R[0], m.R[1], m.R[2]}, {m.R[3], m.R[4], m.R[5]}, {m.R[6], m.R[7], m.R[8]}}},
            {"T_mm", m.T},
            {"distortion", m.distortion == "paper"
                               ? json{{"model", "paper"}, {"k0", m.k1}, {"k1", m.k2}, {"p", m.p2}}
                               : json{{"model", m.distortion}, {"k1", m.k1}, {"k2", m.k2}, {"p2", m.p2}}},
            {"rmse_px", report.rms},
            {"max_residual_px", report.worst},
            {"points", report.points},
            {"outliers", report.outliers},
            {"rejected_frames", rejected},
            {"sigma", sigma},
            {"sigma_basis", report.sigma_basis},
            {"sigma_residual", sigma_res},
            {"feature_noise_px", report.feature_noise_px},
            {"projection_uncertainty",
             {{"depth_mm", report.mean_depth_mm},
              {"u_px", report.uncertainty_u},
              {"sigma_px", report.uncertainty_sigma_px}}},
            {"inputs",
             {{"frames_json", frame_set.path},
              {"frames", frames},
              {"pattern",
               {{"height", frame_set.pattern.height},
                {"stripe_width", frame_set.pattern.stripe_width},
                {"stripes", stripes}}},
              {"features", report.features}}}};
}

LineScanModel model_from_json(const json &j, const std::string &name)
{
    if (!j.is_object() || !j.contains("model") || !j["model"].is_string() ||
        j["model"].get<std::string>() != "ballcal-linescan-v1")
        input_error(name, "not a ballcal line-scan model (\"model\": \"ballcal-linescan-v1\")");
    LineScanModel m;
    m.f = json_number(j, "f_px", name, 1, 1e7);
    m.u0 = json_number(j, "u0_px", name, -1e6, 1e6);
    m.width = int(json_number(j, "width", name, 1, 1e6));
    auto finite = [&](const json &v, const char *what) {
        if (!v.is_number() || !std::isfinite(v.get<double>()) || std::fabs(v.get<double>()) > 1e7)
            input_error(name, std::string(what) + " must hold finite numbers");
        return v.get<double>();
    };
    if (!j.contains("R") || !j["R"].is_array() || j["R"].size() != 3) input_error(name, "R must be 3x3");
    for (size_t i = 0; i < 3; i++) {
        if (!j["R"][i].is_array() || j["R"][i].size() != 3) input_error(name, "R must be 3x3");
        for (size_t k = 0; k < 3; k++) m.R[3 * i + k] = finite(j["R"][i][k], "R");
    }
    { // a rotation: R R^T = I
        double e = 0;
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                double d = 0;
                for (int q = 0; q < 3; q++) d += m.R[size_t(3 * i + q)] * m.R[size_t(3 * k + q)];
                e = std::max(e, std::fabs(d - (i == k ? 1.0 : 0.0)));
            }
        if (e > 1e-6)
            input_error(name, "R is not a rotation (R R^T differs from I by " + std::to_string(e) + ")");
    }
    if (!j.contains("T_mm") || !j["T_mm"].is_array() || j["T_mm"].size() != 3)
        input_error(name, "T_mm must be [x,y,z]");
    for (size_t k = 0; k < 3; k++) m.T[k] = finite(j["T_mm"][k], "T_mm");
    if (j.contains("distortion")) {
        const json &d = j["distortion"];
        if (!d.is_object()) input_error(name, "distortion must be an object");
        if (d.contains("model") && !d["model"].is_string())
            input_error(name, "distortion model must be a name");
        m.distortion = d.contains("model") ? d["model"].get<std::string>() : "none";
        if (m.distortion == "paper") {
            m.k1 = json_number(d, "k0", name, -1e3, 1e3);
            m.k2 = json_number(d, "k1", name, -1e3, 1e3);
            m.p2 = json_number(d, "p", name, -1e3, 1e3);
        } else if (m.distortion == "radial") {
            m.k1 = json_number(d, "k1", name, -1e3, 1e3);
            m.k2 = json_number(d, "k2", name, -1e3, 1e3);
            m.p2 = d.contains("p2") ? json_number(d, "p2", name, -1e3, 1e3) : 0.0;
        } else if (m.distortion != "none")
            input_error(name, "distortion model must be none, radial or paper");
    }
    return m;
}

TruthScore score_linescan(const LineScanModel &model, const json &t, const std::string &truth)
{
    if (!t.is_object() || !t.contains("frames") || !t["frames"].is_array())
        input_error(truth, "needs frames[] of crossings");
    TruthScore r;
    const double f = json_number(t, "f_px", truth, 1, 1e7);
    r.f_error_percent = 100 * (model.f - f) / f;
    r.u0_error_px = model.u0 - json_number(t, "u0", truth, -1e6, 1e6);
    ErrorStats e;
    for (const auto &fr : t["frames"]) {
        if (!fr.is_array()) input_error(truth, "each frame must be an array of crossings");
        for (const auto &c : fr) {
            if (!c.is_object() || !c.contains("world_mm") || !c["world_mm"].is_array() ||
                c["world_mm"].size() != 3 || !c.contains("u") || !c["u"].is_number() ||
                !c["world_mm"][0].is_number() || !c["world_mm"][1].is_number() ||
                !c["world_mm"][2].is_number())
                input_error(truth, "each crossing needs world_mm [X,Y,Z] and u, numbers");
            const std::array<double, 3> X = {c["world_mm"][0].get<double>(), c["world_mm"][1].get<double>(),
                                             c["world_mm"][2].get<double>()};
            e.add(std::fabs(model.project(X) - c["u"].get<double>()));
        }
    }
    if (!e.n) input_error(truth, "no crossings");
    r.crossings = e.n;
    r.worst_px = e.worst;
    r.rms_px = e.rms();
    return r;
}

LinescanCalibration calibrate_linescan(const std::string &frames_json, const CalibOptions &opts)
{
    LinescanCalibration c;
    c.frames = opts.text.empty() ? load_frames_json(frames_json) : parse_frames_json(opts.text, frames_json);
    c.report = calibrate_linescan(c.frames, opts);
    return c;
}

namespace
{

// The projection uncertainty across the line, and on it where crossings were measured: the model is fitted
// there, extrapolated beyond.
void uncertainty_png(const std::string &path, const CalibReport &report)
{
    Series seen{"u of the " + std::to_string(report.crossing_u.size()) + " measured crossings", {}, {}, true};
    for (double u : report.crossing_u) {
        const auto &U = report.uncertainty_u;
        const size_t k = size_t(std::lower_bound(U.begin(), U.end(), u) - U.begin());
        const size_t a = k == 0 ? 0 : k - 1, b = std::min(k, U.size() - 1);
        const double w = U[b] > U[a] ? (u - U[a]) / (U[b] - U[a]) : 0;
        seen.x.push_back(u);
        seen.y.push_back(report.uncertainty_sigma_px[a] +
                         w * (report.uncertainty_sigma_px[b] - report.uncertainty_sigma_px[a]));
    }
    PlotSpec ps{"line-scan projection uncertainty at the target's mean depth (" +
                    std::to_string(int(std::lround(report.mean_depth_mm))) + " mm)",
                "u (px)", "1 sigma of u (px, log scale)"};
    ps.logy = true;
    ps.xmin = 0;
    ps.xmax = report.model.width - 1;
    plot_png(path, ps,
             {{"1 sigma from the covariance", report.uncertainty_u, report.uncertainty_sigma_px}, seen});
}

} // namespace

json report_linescan_calibration(const LinescanCalibration &cal, const std::string &model_path,
                                 const std::string &plot_path)
{
    const CalibReport &r = cal.report;
    const json m = model_to_json(r, cal.frames);
    if (!model_path.empty()) write_text_file(model_path, m.dump(1) + "\n", "model");
    if (!plot_path.empty() && !r.uncertainty_u.empty()) uncertainty_png(plot_path, r);
    json j = m;
    j["warnings"] = r.warnings;
    j["dlt_rank"] = r.dlt_rank;
    j["dlt_singular_values"] = r.dlt_singular;
    j["scan_tilt_deg"] = r.scan_tilt_deg;
    j["stripe_sigma_px"] = r.stripe_sigma_px;
    if (r.paper_iterations) j["paper_iterations"] = r.paper_iterations;
    return j;
}

LineProjection project_points(const LineScanModel &model, const json &p, const std::string &name)
{
    if (!p.is_object() || !p.contains("points_mm") || !p["points_mm"].is_array())
        input_error(name, "needs points_mm [[X,Y,Z], ...]");
    check_keys(p, {"points_mm"}, name, "");
    LineProjection out;
    for (size_t i = 0; i < p["points_mm"].size(); i++) {
        const json &q = p["points_mm"][i];
        const std::string at = "points_mm[" + std::to_string(i) + "]";
        if (!q.is_array() || q.size() != 3 || !q[0].is_number() || !q[1].is_number() || !q[2].is_number())
            input_error(name, at + " must be [X, Y, Z], numbers");
        const std::array<double, 3> X = {q[0].get<double>(), q[1].get<double>(), q[2].get<double>()};
        for (double v : X)
            if (!std::isfinite(v) || std::fabs(v) > 1e7) input_error(name, at + " is not within +-1e7 mm");
        // a point on or behind the camera's plane has no image on the line (the formula would mirror it)
        const double zc = model.R[6] * X[0] + model.R[7] * X[1] + model.R[8] * X[2] + model.T[2];
        if (!(zc > 1e-3))
            input_error(name, at + " is " + std::to_string(zc) +
                                  " mm in front of the camera (behind it or on its plane): it has no image");
        out.u.push_back(model.project(X));
        out.plane_distance_mm.push_back(model.plane_distance(X));
    }
    return out;
}

} // namespace ballcal
