// The bodies of the linescan commands: `linescan simulate`'s options that shape the render's spec after the
// parse; `calibrate`, `project` and `score`: the options, the library's calls, the text.
#include <algorithm>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "common/input.h"
#include "common/printable.h"

namespace ballcal::cli
{

int run_linescan_simulate(const LineSimCmd &o)
{
    LineSimOpts c = o.c;
    LineSimSpec &spec = c.spec;
    if (o.rot.size() == 3) spec.rot_deg = std::array<double, 3>{o.rot[0], o.rot[1], o.rot[2]};
    if (o.T.size() == 3) spec.T_mm = std::array<double, 3>{o.T[0], o.T[1], o.T[2]};
    if (o.aim) {
        const auto rot = spec.rot_deg;
        spec.rot_deg = LineSimSpec{}.rot_deg;
        spec.rotate_about_target(rot);
    }
    if (o.end_px != 0) spec.set_end_distortion(o.end_px);
    return cmd_linescan_simulate(c);
}

int cmd_linescan_calibrate(const LinescanCalibrateOpts &cmd)
{
    CalibOptions o = cmd.calib;
    o.progress = !cmd.json_out;
    const LinescanCalibration c = calibrate_linescan(cmd.frames, o);
    const CalibReport &r = c.report;
    for (const auto &x : r.rejected)
        std::fprintf(stderr, "ballcal: %s: left out of the solve: %s\n", printable(x.image).c_str(), x.why.c_str());
    const nlohmann::json j = report_linescan_calibration(c, cmd.out, cmd.plot);
    if (cmd.json_out) {
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf("linescan: %zu frames (%zu left out), %d crossings (features %s, distortion %s); rms %.4f px, "
                "worst %.4f px, %d outliers\n",
                c.frames.frames.size(), r.rejected.size(), r.points, r.features.c_str(), r.model.distortion.c_str(),
                r.rms, r.worst, r.outliers);
    for (size_t i = 0; i < r.names.size(); i++)
        std::printf("  %-8s %s  (residual-scaled 1 sigma %s)\n", r.names[i].c_str(),
                    value_pm(r.values[i], r.sigma[i]).c_str(), sig3(r.sigma_residual[i]).c_str());
    if (!r.uncertainty_u.empty()) {
        const auto mm = std::minmax_element(r.uncertainty_sigma_px.begin(), r.uncertainty_sigma_px.end());
        std::printf("  projection 1 sigma across the line at %.0f mm: %s..%s px (centre %s)\n", r.mean_depth_mm,
                    sig3(std::min(1e9, *mm.first)).c_str(), sig3(std::max(0.0, *mm.second)).c_str(),
                    sig3(r.uncertainty_sigma_px[r.uncertainty_sigma_px.size() / 2]).c_str());
    }
    std::printf("  scan line tilt on the pattern %.3f deg; Wang 2014's DLT rank %d of 7\n", r.scan_tilt_deg,
                r.dlt_rank);
    for (const auto &w : r.warnings) std::printf("warning: %s\n", w.c_str());
    return 0;
}

namespace
{

LineScanModel read_model(const std::string &path)
{
    return model_from_json(parse_json_input(read_input_file(path), path), path);
}

} // namespace

int cmd_linescan_score(const LinescanModelOpts &cmd)
{
    const LineScanModel m = read_model(cmd.model);
    const TruthScore r = score_linescan(m, parse_json_input(read_input_file(cmd.truth), cmd.truth), cmd.truth);
    if (cmd.json_out)
        std::cout << nlohmann::json({{"f_error_percent", r.f_error_percent},
                                     {"u0_error_px", r.u0_error_px},
                                     {"model_rms_px", r.rms_px},
                                     {"model_worst_px", r.worst_px},
                                     {"crossings", r.crossings}})
                         .dump()
                  << "\n";
    else
        std::printf("linescan: f error %.4f%%, u0 error %.3f px, model rms against truth %.4f px (worst %.4f, %d "
                    "true crossings)\n",
                    r.f_error_percent, r.u0_error_px, r.rms_px, r.worst_px, r.crossings);
    return 0;
}

int cmd_linescan_project(const LinescanModelOpts &cmd)
{
    const LineScanModel m = read_model(cmd.model);
    const LineProjection p = project_points(m, parse_json_input(read_input_file(cmd.points), cmd.points), cmd.points);
    if (cmd.json_out)
        std::cout << nlohmann::json({{"u", p.u}, {"plane_distance_mm", p.plane_distance_mm}}).dump() << "\n";
    else
        for (size_t i = 0; i < p.u.size(); i++)
            std::printf("u %12.4f  plane distance %10.4f mm\n", p.u[i], p.plane_distance_mm[i]);
    return 0;
}

} // namespace ballcal::cli
