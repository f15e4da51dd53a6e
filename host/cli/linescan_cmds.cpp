// The bodies of the linescan commands: `linescan simulate`'s options that shape the render's spec after the
// parse; `calibrate`, `project`, `score` and `acquire`: the options, the library's calls, the text.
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
        std::fprintf(stderr, "ballcal: %s: left out of the solve: %s\n", printable(x.image).c_str(),
                     x.why.c_str());
    const nlohmann::json j = report_linescan_calibration(c, cmd.out, cmd.plot);
    if (cmd.json_out) {
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf(
        "linescan: %zu frames (%zu left out), %d crossings (features %s, distortion %s); rms %.4f px, "
        "worst %.4f px, %d outliers\n",
        c.frames.frames.size(), r.rejected.size(), r.points, r.features.c_str(), r.model.distortion.c_str(),
        r.rms, r.worst, r.outliers);
    for (size_t i = 0; i < r.names.size(); i++)
        std::printf("  %-8s %s  (residual-scaled 1 sigma %s)\n", r.names[i].c_str(),
                    value_pm(r.values[i], r.sigma[i]).c_str(), sig3(r.sigma_residual[i]).c_str());
    if (!r.uncertainty_u.empty()) {
        const auto mm = std::minmax_element(r.uncertainty_sigma_px.begin(), r.uncertainty_sigma_px.end());
        std::printf("  projection 1 sigma across the line at %.0f mm: %s..%s px (centre %s)\n",
                    r.mean_depth_mm, sig3(std::min(1e9, *mm.first)).c_str(),
                    sig3(std::max(0.0, *mm.second)).c_str(),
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
    const TruthScore r =
        score_linescan(m, parse_json_input(read_input_file(cmd.truth), cmd.truth), cmd.truth);
    if (cmd.json_out)
        std::cout << nlohmann::json({{"f_error_percent", r.f_error_percent},
                                     {"u0_error_px", r.u0_error_px},
                                     {"model_rms_px", r.rms_px},
                                     {"model_worst_px", r.worst_px},
                                     {"crossings", r.crossings}})
                         .dump()
                  << "\n";
    else
        std::printf(
            "linescan: f error %.4f%%, u0 error %.3f px, model rms against truth %.4f px (worst %.4f, %d "
            "true crossings)\n",
            r.f_error_percent, r.u0_error_px, r.rms_px, r.worst_px, r.crossings);
    return 0;
}

int cmd_linescan_project(const LinescanModelOpts &cmd)
{
    const LineScanModel m = read_model(cmd.model);
    const LineProjection p =
        project_points(m, parse_json_input(read_input_file(cmd.points), cmd.points), cmd.points);
    if (cmd.json_out)
        std::cout << nlohmann::json({{"u", p.u}, {"plane_distance_mm", p.plane_distance_mm}}).dump() << "\n";
    else
        for (size_t i = 0; i < p.u.size(); i++)
            std::printf("u %12.4f  plane distance %10.4f mm\n", p.u[i], p.plane_distance_mm[i]);
    return 0;
}

int cmd_linescan_acquire(const AcquireCmdOpts &cmd)
{
    const AcquireOptions &o = cmd.acquire;
    const std::string &out = cmd.out;
    const bool json_out = cmd.json_out;
    const Acquired a = acquire_linescan(o);
    save_pgm(out, a.image);
    bool same = false;
    if (!o.inject.empty()) { // what the fake sensor showed, pixel for pixel
        const Image src = load_image(o.inject);
        same = src.width >= a.image.width && src.bits == a.image.bits;
        for (uint32_t y = 0; same && y < a.image.height; y++)
            for (uint32_t x = 0; same && x < a.image.width; x++)
                same = src.at(x + uint32_t(o.x_offset), y % src.height) == a.image.at(x, y);
    }
    if (json_out) {
        nlohmann::json j = {{"device", a.device},
                            {"protocol", a.protocol},
                            {"width", a.image.width},
                            {"lines", a.image.height},
                            {"pixel_format", a.pixel_format},
                            {"exposure_us", a.exposure_us},
                            {"line_rate_hz", a.line_rate_hz},
                            {"line_rate_feature", a.line_rate_feature},
                            {"incomplete_buffers", a.incomplete},
                            {"out", out}};
        if (!o.inject.empty()) j["identical_to_injected"] = same;
        std::cout << j.dump() << "\n";
    } else
        std::printf("acquire: %s (%s) %u x %u %s, exposure %.0f us, %.0f lines/s%s -> %s%s\n",
                    a.device.c_str(), a.protocol.c_str(), a.image.width, a.image.height,
                    a.pixel_format.c_str(), a.exposure_us, a.line_rate_hz,
                    a.incomplete ? (", " + std::to_string(a.incomplete) + " incomplete skipped").c_str() : "",
                    out.c_str(),
                    o.inject.empty() ? ""
                    : same           ? " (identical to the injected frame)"
                                     : " (DIFFERS from the injected frame)");
    return o.inject.empty() || same ? EXIT_OK_ : EXIT_NO_RESULT;
}

} // namespace ballcal::cli
