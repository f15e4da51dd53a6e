// The studies' commands (host/studies/): the options the parse gave turned into the studies' own, one call,
// and the text. sphere simulate, sensitivity, accuracy, workflow-demo, bench, opencv-baseline, rig-study,
// rig-simulate, wand-simulate, wand-study; linescan simulate and study.
#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "cli/commands.h"
#include "common/cv_codecs.h"
#include "common/printable.h"
#include "studies/bench.h"
#include "studies/rig_sim.h"
#include "studies/wand_sim.h"
#include "studies/workflow.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{
// A study's summary: its JSON on one line with --json, else where its files went.
int print_summary(const json &summary, bool json_out, const std::string &what, const std::string &dir)
{
    if (json_out)
        std::cout << summary.dump() << "\n";
    else
        std::printf("%s written to %s\n", what.c_str(), dir.c_str());
    return 0;
}
} // namespace

int cmd_accuracy(const AccuracyOpts &opts)
{
    std::filesystem::create_directories(opts.out);
    return print_summary(accuracy_study(opts), opts.json_out, "accuracy: CSV, PNG and accuracy.json",
                         opts.out);
}

int run_simulate(const SimulateCmd &c)
{
    SimulateOpts so = c.so;
    if (!c.camera.empty())
        so.camera = load_camera_yaml(c.camera);
    else {
        so.camera.width = c.width;
        so.camera.height = c.height;
        so.camera.fx = c.fx;
        so.camera.fy = c.fy > 0 ? c.fy : c.fx;
        so.camera.cx = c.cx >= 0 ? c.cx : (c.width - 1) / 2.0;
        so.camera.cy = c.cy >= 0 ? c.cy : (c.height - 1) / 2.0;
    }
    if (so.camera.width < 16 || so.camera.height < 16)
        throw std::runtime_error("simulate: the camera needs image_width and image_height");
    if (!(so.sigma_min > 0 && so.sigma_max > so.sigma_min && so.sigma_max < 0.2))
        throw std::runtime_error("simulate: need 0 < sigma-min < sigma-max < 0.2");
    std::filesystem::create_directories(so.out);
    return print_summary(simulate_study(so), so.json_out, "simulate: figures, CSV and summary.json", so.out);
}

int run_sensitivity(const SensitivityCmd &c)
{
    SensitivityOpts so = c.so;
    so.camera.width = c.width;
    so.camera.height = c.height;
    so.camera.fx = so.camera.fy = c.fx;
    so.camera.cx = (c.width - 1) / 2.0;
    so.camera.cy = (c.height - 1) / 2.0;
    std::filesystem::create_directories(so.out);
    const SensitivityOpts &o = so;
    const nlohmann::json j = sensitivity_report(o);
    const nlohmann::json &ep = j["poly_corrected_error_px"], &ee = j["exact_error_px"],
                         &ek = j["exact_with_k_error_px"];
    const std::array<double, 6> ma = j["poly_coefficients_a"]["mean"], sa = j["poly_coefficients_a"]["std"];
    if (o.json_out)
        std::cout << j.dump() << "\n";
    else {
        std::printf(
            "sensitivity (%d trials, sigma %.3f, stage +-%.2f mm, radius +-%.2f mm, K %.2g%% / %.2g px):\n",
            o.trials, o.sigma, o.pos_mm, o.radius_tol_mm, 100 * o.k_rel, o.k_px);
        std::printf("  poly: corrected centres rms %.4f px, 95%% %.4f px, max %.4f px\n",
                    ep["rms"].get<double>(), ep["p95"].get<double>(), ep["max"].get<double>());
        std::printf("  poly coefficients a: mean [%.3g %.3g %.3g %.3g %.3g %.3g]\n", ma[0], ma[1], ma[2],
                    ma[3], ma[4], ma[5]);
        std::printf("                       std  [%.2g %.2g %.2g %.2g %.2g %.2g]\n", sa[0], sa[1], sa[2],
                    sa[3], sa[4], sa[5]);
        std::printf("  exact, K known: rms %.2g px; exact with K error: rms %.4f px, 95%% %.4f px\n",
                    ee["rms"].get<double>(), ek["rms"].get<double>(), ek["p95"].get<double>());
        std::printf("  written %s/sensitivity.json and sensitivity.png\n", o.out.c_str());
    }
    return 0;
    return 0;
}

int cmd_workflow_demo(const WorkflowOpts &cmd)
{
    const std::string &dir = cmd.dir;
    const WorkflowReport r = workflow_demo(dir);
    if (cmd.json_out)
        std::cout << nlohmann::json({{"calibration_positions", r.calibration_positions},
                                     {"test_positions", r.test_positions},
                                     {"fit_rms_u_px", r.fit.rms_u},
                                     {"fit_rms_v_px", r.fit.rms_v},
                                     {"loo_rms_px", r.fit.loo_rms},
                                     {"uncorrected_rms_px", r.uncorrected_rms_px},
                                     {"poly_rms_px", r.poly_rms_px},
                                     {"exact_rms_px", r.exact_rms_px},
                                     {"dir", dir}})
                         .dump()
                  << "\n";
    else
        std::printf(
            "workflow: %zu stage positions fitted (fit rms u %.4f v %.4f px, leave-one-out %.4f px); on %zu "
            "new "
            "positions: uncorrected rms %.4f px, poly rms %.4f px, exact rms %.4f px\n  files in %s\n",
            r.calibration_positions, r.fit.rms_u, r.fit.rms_v, r.fit.loo_rms, r.test_positions,
            r.uncorrected_rms_px, r.poly_rms_px, r.exact_rms_px, dir.c_str());
    return 0;
}

int cmd_opencv_baseline(const BaselineOpts &opts)
{
    cv::setNumThreads(1);
    CvBuffers w;
    int rc = 0;
    for (const auto &path : opts.images) {
        cv::Mat m;
        try {
            m = cvcodecs::imread(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
        } catch (const std::runtime_error &e) { // the codecs could not be loaded: no file can be read
            std::cerr << "ballcal: " << printable(path) << ": " << e.what() << "\n";
            return 3;
        }
        if (m.empty()) {
            std::cerr << "ballcal: " << printable(path) << ": OpenCV cannot read the image\n";
            rc = 3;
            continue;
        }
        const auto el = opencv_ellipses(m, opts.fast, w);
        if (opts.json_out) {
            nlohmann::json j = {{"image", path},
                                {"width", m.cols},
                                {"height", m.rows},
                                {"ellipses", nlohmann::json::array()}};
            for (const auto &r : el)
                j["ellipses"].push_back({{"cx", r.center.x},
                                         {"cy", r.center.y},
                                         {"a", r.size.width / 2},
                                         {"b", r.size.height / 2},
                                         {"angle_deg", r.angle}});
            std::cout << j.dump() << "\n";
        } else {
            std::printf("%s: %dx%d, %zu ellipses\n", printable(path).c_str(), m.cols, m.rows, el.size());
            for (const auto &r : el)
                std::printf("  %11.4f %11.4f %8.3f %8.3f %8.2f\n", r.center.x, r.center.y, r.size.width / 2,
                            r.size.height / 2, r.angle);
        }
    }
    return rc;
}

int cmd_bench(const BenchOpts &opts)
{
    cv::setNumThreads(1);
    auto ws = std::make_unique<bc_workspace>();
    double t_core = 0, t_cv = 0, t_cvf = 0;
    ErrorStats all_core, all_cv;
    int frames = 0, spheres = 0;
    FILE *tab = opts.json_out ? stderr : stdout; // with --json, stdout is the JSON line alone
    // the 1-minute load average before the first timing
    double load = -1;
    if (getloadavg(&load, 1) != 1) load = -1;
    std::fprintf(tab, "%-30s %9s %7s %9s %7s %7s %9s %7s %11s %11s\n", "frame", "ballcal", "spread", "OpenCV",
                 "spread", "ratio", "OpenCV*", "ratio*", "ballcal rms", "OpenCV rms");
    double worst_spread = 0;
    for (size_t i = 0; i < opts.frames.size(); i++) {
        const BenchRow row = bench_frame(opts, i, *ws);
        const double mc = row.core_ms, mv = row.cv_ms, mf = row.cv_fast_ms;
        t_core += mc;
        t_cv += mv;
        t_cvf += mf;
        frames++;
        spheres += row.spheres;
        std::string rc = "-", rv = "-";
        if (row.scored) {
            all_core.add(row.core_err);
            all_cv.add(row.cv_err);
            char buf[64];
            std::snprintf(buf, sizeof buf, "%.4f", row.core_err.rms(0));
            rc = row.core_err.n ? buf : "0 unflagged"; // every sphere flagged: no error to show, not 0.0000
            std::snprintf(buf, sizeof buf, "%.4f", row.cv_err.rms(0));
            rv = buf;
        }
        std::string name = opts.frames[i];
        if (name.size() > 30) name = "..." + name.substr(name.size() - 27);
        std::fprintf(tab, "%-30s %7.3fms %6.0f%% %7.3fms %6.0f%% %6.1fx %7.3fms %6.1fx %11s %11s\n",
                     name.c_str(), mc, row.core_spread * 100, mv, row.cv_spread * 100, mv / mc, mf, mf / mc,
                     rc.c_str(), rv.c_str());
        worst_spread = std::max({worst_spread, row.core_spread, row.cv_spread, row.cv_fast_spread});
    }
    if (!frames) return 0;
    std::fprintf(
        tab,
        "\nmean over %d frames (%d spheres): ballcal %.3f ms/frame; OpenCV %.3f ms/frame (%.1fx); OpenCV* "
        "(Sobel + Canny(dx, dy)) %.3f ms/frame (%.1fx)\n",
        frames, spheres, t_core / frames, t_cv / frames, t_cv / t_core, t_cvf / frames, t_cvf / t_core);
    if (all_core.n)
        std::fprintf(tab,
                     "accuracy against truth: ballcal exact rms %.4f px (worst %.4f, n=%d); OpenCV ellipse "
                     "centres rms "
                     "%.4f px (worst %.4f, n=%d)\n",
                     all_core.rms(), all_core.worst, all_core.n, all_cv.rms(0), all_cv.worst, all_cv.n);
    // A busy machine: slower and wider timings, not to be compared with a quiet run's
    const unsigned cpus = std::max(1u, std::thread::hardware_concurrency());
    const bool busy = load > 0.25 * cpus, wide = worst_spread > 0.2;
    if (busy || wide) {
        std::string why;
        if (busy) {
            char buf[96];
            std::snprintf(buf, sizeof buf, "load average %.2f on %u CPUs before the first run", load, cpus);
            why = buf;
        }
        if (wide)
            why += (busy ? "; a spread of " : "a spread of ") +
                   std::to_string(int(worst_spread * 100 + 0.5)) + " % over one frame's runs (above 20 %)";
        std::fprintf(tab, "WARNING: %s: these timings are slower and wider than on a quiet machine\n",
                     why.c_str());
    }
    if (opts.json_out)
        std::cout << nlohmann::json({{"frames", frames},
                                     {"load_average", load},
                                     {"worst_spread", worst_spread},
                                     {"busy", busy || wide},
                                     {"ballcal_ms", t_core / frames},
                                     {"opencv_ms", t_cv / frames},
                                     {"opencv_fast_ms", t_cvf / frames},
                                     {"ratio", t_cv / t_core},
                                     {"ballcal_rms_px", all_core.rms(0)},
                                     {"opencv_rms_px", all_cv.rms(0)}})
                         .dump()
                  << "\n";
    return 0;
}

int cmd_rig_study(const RigSimOpts &cmd)
{
    const RigSimSpec &s = cmd.spec;
    const int trials = cmd.trials;
    const bool json_out = cmd.json_out;
    const CamMc r = camcal_monte_carlo(s, trials, !json_out);
    json rows = json::array();
    for (size_t i = 0; i < r.names.size(); i++)
        rows.push_back(
            {{"param", r.names[i]}, {"predicted_sigma", r.predicted[i]}, {"observed_sigma", r.observed[i]}});
    const json j = {
        {"trials", trials},
        {"rows", rows},
        {"projection_centre", {{"predicted_px", r.proj_predicted[0]}, {"observed_px", r.proj_observed[0]}}},
        {"projection_corner", {{"predicted_px", r.proj_predicted[1]}, {"observed_px", r.proj_observed[1]}}}};
    if (json_out) {
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf("calibrate-camera monte carlo: %d renders of camera 0 (f %.0f, k1 %.2f, %d positions, %.1f "
                "DN noise)\n"
                "  %-6s %12s %12s %7s\n",
                trials, s.f, s.k1, s.positions, s.noise_dn, "param", "predicted", "observed", "ratio");
    for (size_t i = 0; i < r.names.size(); i++)
        std::printf("  %-6s %12.4g %12.4g %7.3f\n", r.names[i].c_str(), r.predicted[i], r.observed[i],
                    r.predicted[i] / r.observed[i]);
    const char *lab[2] = {"centre", "corner"};
    for (int q = 0; q < 2; q++)
        std::printf(
            "  projection of a fixed point at the %s: predicted %.5f px, observed %.5f px (ratio %.3f)\n",
            lab[q], r.proj_predicted[size_t(q)], r.proj_observed[size_t(q)],
            r.proj_predicted[size_t(q)] / r.proj_observed[size_t(q)]);
    return 0;
}

int cmd_rig_simulate(const RigSimOpts &cmd)
{
    const RigSimSpec &s = cmd.spec;
    const std::string &dir = cmd.out;
    const bool json_out = cmd.json_out;
    if (s.unknown_positions && s.cameras < 2)
        throw UsageError("rig-simulate: --unknown-positions needs --cameras 2 or more: with one camera, "
                         "calibrate-camera cannot separate the focal length from k1 (docs/camcal.md)");
    const json t = simulate_rig(s, dir, !json_out);
    if (json_out)
        std::cout << json({{"dir", dir},
                           {"rig", dir + "/rig.json"},
                           {"truth", dir + "/truth.json"},
                           {"cameras", s.cameras}})
                         .dump()
                  << "\n";
    else
        std::printf("rig-simulate: %d camera(s) %.0f deg apart, %d positions (+%d held out) of a %.1f mm "
                    "sphere in %s "
                    "(rig.json, truth.json)\n",
                    s.cameras, s.sep_deg, s.positions, s.heldout, s.radius_mm, dir.c_str());
    return 0;
}

int cmd_wand_simulate(const WandSimOpts &opts)
{
    const json j = simulate_wand(opts.spec, opts.out, !opts.json_out);
    if (opts.json_out)
        std::cout << j.dump() << "\n";
    else
        std::printf(
            "wand-simulate: %d cameras %.0f deg apart, %d frames (+%d held out) of a %.0f mm bar with "
            "balls of %.1f and %.1f mm in %s (wand.json, truth.json)\n",
            opts.spec.rig.cameras, opts.spec.rig.sep_deg, opts.spec.frames, opts.spec.heldout,
            opts.spec.length_mm, opts.spec.radius_a_mm, opts.spec.radius_b_mm, opts.out.c_str());
    return 0;
}

int cmd_wand_study(const WandSimOpts &opts)
{
    const WandMc r = wand_monte_carlo(opts.spec, opts.trials, !opts.json_out);
    json rows = json::array();
    for (const auto &x : r.rows)
        rows.push_back(
            {{"param", x.param}, {"predicted_sigma", x.predicted}, {"observed_sigma", x.observed}});
    if (opts.json_out) {
        std::cout << json({{"trials", r.trials}, {"failed", r.failed}, {"rows", rows}}).dump() << "\n";
        return 0;
    }
    std::printf(
        "calibrate-wand monte carlo: %d noise draws of a %d-camera session (%d frames, %dx%d, f %.0f, "
        "k1 %.2f, %.1f DN noise), no f given\n  %-12s %12s %12s %7s\n",
        r.trials, opts.spec.rig.cameras, opts.spec.frames, opts.spec.rig.width, opts.spec.rig.height,
        opts.spec.rig.f, opts.spec.rig.k1, opts.spec.rig.noise_dn, "param", "predicted", "observed", "ratio");
    for (const auto &x : r.rows)
        std::printf("  %-12s %12.4g %12.4g %7.3f\n", x.param.c_str(), x.predicted, x.observed,
                    x.predicted / x.observed);
    for (const auto &f : r.failed) std::printf("  failed: %s\n", f.c_str());
    return 0;
}

int cmd_linescan_simulate(const LineSimOpts &cmd)
{
    const LineSimSpec &s = cmd.spec;
    const std::string &dir = cmd.dir;
    const bool json_out = cmd.json_out;
    const json t = write_linescan_sim(s, dir, !json_out);
    double lo = 1e9, hi = -1e9;
    for (const auto &f : t["frames"])
        for (const auto &c : f) {
            lo = std::min(lo, c["u"].get<double>());
            hi = std::max(hi, c["u"].get<double>());
        }
    // distortion at the line's farther end, px
    const double xe = std::max(s.u0, s.width - 1 - s.u0) / s.f;
    const double dend = s.f * (xe * (s.k1 * xe * xe + s.k2 * xe * xe * xe * xe) + 3 * s.p2 * xe * xe);
    if (json_out)
        std::cout << json({{"dir", dir},
                           {"frames", t["frames"].size()},
                           {"crossings_u_range", {lo, hi}},
                           {"distortion_at_end_px", dend},
                           {"truth", dir + "/truth.json"}})
                         .dump()
                  << "\n";
    else
        std::printf(
            "linescan simulate: %zu frames x %zu stripes in %s (f %.1f, u0 %.1f, rot %.2f/%.2f/%.2f deg, "
            "distortion %.2f px at the end, noise %.2f DN, %d bit); crossings cover u %.0f..%.0f\n",
            t["frames"].size(), t["frames"][0].size(), dir.c_str(), s.f, s.u0, s.rot_deg[0], s.rot_deg[1],
            s.rot_deg[2], dend, s.noise_dn, s.bits, lo, hi);
    return 0;
}

int cmd_linescan_study(const LineStudyOpts &cmd)
{
    const json j = linescan_study(cmd.which, cmd.trials, cmd.plot, cmd.json_out);
    if (cmd.json_out) std::cout << j.dump() << "\n";
    return 0;
}

} // namespace ballcal::cli
