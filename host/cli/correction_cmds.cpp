// The correction workflow's commands (docs/correction.md): `sphere fit-correction`, one call for the fit
// and one for its files (sphere/correction.h), then the text; `sphere ideal`, the stage positions'
// ideal images as CSV or JSON.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "cli/commands.h"
#include "sphere/correction.h"

namespace ballcal::cli
{

int cmd_fit_correction(const FitCorrectionOpts &opts)
{
    const CorrectionFit f = fit_correction(opts);
    for (const auto &n : f.notices) std::fprintf(stderr, "ballcal: %s\n", n.c_str());
    write_correction(f, opts);
    const PolyFitReport &rep = f.fit;
    const double u0 = f.u0, v0 = f.v0;
    const nlohmann::json &r = f.report;
    if (opts.json_out) {
        std::cout << r.dump() << "\n";
    } else {
        std::printf("fit-correction: %d pairs (%zu left out), principal (%.2f, %.2f)\n", rep.points,
                    rep.rejected.size(), u0, v0);
        std::printf("  residual rms u %.4f px, v %.4f px; worst u %.4f px, v %.4f px\n", rep.rms_u, rep.rms_v,
                    rep.worst_u, rep.worst_v);
        std::printf("  leave-one-out rms %.4f px, worst %.4f px; condition number %.3g\n", rep.loo_rms,
                    rep.loo_worst, rep.condition);
        std::printf("  a = [%.4g %.4g %.4g %.4g %.4g %.4g]\n", rep.poly.a[0], rep.poly.a[1], rep.poly.a[2],
                    rep.poly.a[3], rep.poly.a[4], rep.poly.a[5]);
        std::printf("  b = [%.4g %.4g %.4g %.4g %.4g %.4g]\n", rep.poly.b[0], rep.poly.b[1], rep.poly.b[2],
                    rep.poly.b[3], rep.poly.b[4], rep.poly.b[5]);
        for (const auto &w : rep.warnings) std::printf("  warning: %s\n", w.c_str());
        std::printf("  written %s%s%s\n", opts.out.c_str(), opts.report.empty() ? "" : ", report ",
                    opts.report.c_str());
    }
    return 0;
}

int cmd_ideal(const IdealOpts &opts)
{
    const Camera cam = load_camera_yaml(opts.camera);
    const StagePoints sp = project_stage_positions(opts.positions, cam, opts.pose, 1e-3);
    std::vector<cv::Point2d> img;
    std::vector<size_t> of; // each point's stage position
    for (size_t k = 0; k < sp.ideal_px.size(); k++)
        for (const auto &q : sp.ideal_px[k]) {
            img.push_back({q[0], q[1]});
            of.push_back(k);
        }
    const bool grouped = sp.grouped;
    std::ostream *os = &std::cout;
    std::ofstream f;
    if (!opts.out.empty()) {
        f.open(opts.out);
        if (!f) throw std::runtime_error(opts.out + ": cannot create file");
        os = &f;
    }
    if (opts.json_out) {
        nlohmann::json j = nlohmann::json::array();
        nlohmann::json k = nlohmann::json::array();
        for (size_t i = 0; i < img.size(); i++) {
            j.push_back({img[i].x, img[i].y});
            k.push_back(of[i]);
        }
        *os << nlohmann::json({{"ideal_px", j}, {"stage_position", k}}).dump() << "\n";
    } else {
        *os << (grouped ? "position,u_ideal,v_ideal\n" : "u_ideal,v_ideal\n");
        char b[80];
        for (size_t i = 0; i < img.size(); i++) {
            if (grouped)
                std::snprintf(b, sizeof b, "%zu,%.6f,%.6f\n", of[i], img[i].x, img[i].y);
            else
                std::snprintf(b, sizeof b, "%.6f,%.6f\n", img[i].x, img[i].y);
            *os << b;
        }
    }
    return 0;
}

} // namespace ballcal::cli
