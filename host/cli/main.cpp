// ballcal: host tool. `ballcal --help` lists the commands.
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>

#include <CLI/CLI.hpp>
#include <glog/logging.h>
#include <nlohmann/json.hpp>

#include "studies/accuracy.h"
#include "studies/bench.h"
#include "board/board.h"
#include "linescan/acquire.h"
#include "camcal/camcal.h"
#include "linescan/linescan.h"
#include "studies/linescan_sim.h"
#include "sphere/correction.h"
#include "studies/simulate.h"
#include "common/camera.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "sphere/photometric.h"
#include "sim/scene.h"

using namespace ballcal;
using nlohmann::json;

#ifndef BALLCAL_VERSION
#define BALLCAL_VERSION "0.1.0"
#endif

namespace
{

// Exit codes scripts can test.
enum Exit { EXIT_OK_ = 0, EXIT_USAGE = 2, EXIT_INPUT = 3, EXIT_CORE = 4, EXIT_LINK = 5, EXIT_REFUSED = 6 };

json sphere_json(const SphereOut &s)
{
    json j = {
        {"u", s.u},
        {"v", s.v},
        {"u_undistorted", s.u_und},
        {"v_undistorted", s.v_und},
        {"ellipse", {{"cx", s.ecx}, {"cy", s.ecy}, {"a", s.ea}, {"b", s.eb}, {"angle_deg", s.eangle}}},
        {"edge_points", s.edge_points},
        {"rays", s.rays},
        {"arc_coverage_deg", s.arc_deg},
        {"fit_rms_px", s.fit_rms},
        {"contrast", s.contrast},
        // the centre's pull from shading, 6.5 px per unit of the harmonic (4-9 measured, docs/accuracy.md)
        {"shade",
         {{"cos", s.shade[0]},
          {"sin", s.shade[1]},
          {"sigma", s.shade_noise},
          {"shift_px_estimate", 6.5 * std::hypot(s.shade[0], s.shade[1])}}},
        {"flags", flag_names(s.flags)}};
    if (s.has_3d) j["center_mm"] = s.center_mm;
    return j;
}

struct DetectOpts {
    std::vector<std::string> images;
    std::string camera, params, correction, engine = "fixed", polarity = "auto";
    double radius_mm = 0;
    int bits = 0, min_contrast = -1;
    std::string refine = "none";
    bool json_out = false;
};

// Why a frame gave no blobs at all: its two grey classes are too close.
std::string frame_flat_reason(const Image &img, const bc_params &bp)
{
    return "the frame's dark and bright classes differ by less than min_contrast " +
           std::to_string(bp.det.min_contrast) + " DN at 8-bit scale (the data is " +
           std::to_string(img.bits) + "-bit; set --bits or --min-contrast if that is wrong)";
}

int cmd_detect(const DetectOpts &o)
{
    Params dp;
    if (!o.params.empty()) dp = load_params_json(o.params);
    if (!o.camera.empty()) dp.camera = load_camera_yaml(o.camera);
    if (o.radius_mm > 0) dp.radius_mm = o.radius_mm;
    if (o.polarity != "auto") dp.polarity = o.polarity;
    if (o.min_contrast >= 0) dp.min_contrast = o.min_contrast;
    // Default correction: exact with --camera, poly with --params alone (the
    // file's own setting when it has no poly block), else none.
    if (!o.correction.empty())
        dp.correction = o.correction;
    else if (!o.camera.empty())
        dp.correction = "exact";
    else if (!o.params.empty())
        dp.correction = dp.poly ? "poly" : dp.correction;
    else
        dp.correction = "none";
    if (dp.correction == "exact" && !dp.camera) {
        std::cerr
            << "ballcal: --correction exact needs a camera (--camera CAM.yaml or a camera in --params)\n";
        return EXIT_USAGE;
    }
    if (o.refine == "photometric" && (dp.correction != "exact" || !dp.camera)) {
        std::cerr << "ballcal: --refine photometric needs --camera CAM.yaml and exact correction\n";
        return EXIT_USAGE;
    }
    if (dp.correction == "poly" && !dp.poly) {
        std::cerr << "ballcal: --correction poly needs --params with a poly block\n";
        return EXIT_USAGE;
    }
    const bc_params bp = to_fixed(dp, o.params.empty() ? "options" : o.params);
    const Params fixed_view = from_fixed(bp); // what the board would hold
    auto ws = std::make_unique<bc_workspace>();
    int rc = EXIT_OK_;
    for (const auto &path : o.images) {
        Image img;
        try {
            img = load_image(path);
            if (o.bits) set_bits(img, o.bits, path);
        } catch (const std::exception &e) {
            std::cerr << "ballcal: " << e.what() << "\n";
            rc = EXIT_INPUT;
            continue;
        }
        if (dp.camera && dp.camera->width && dp.camera->height &&
            (uint32_t(dp.camera->width) != img.width || uint32_t(dp.camera->height) != img.height)) {
            std::cerr << "ballcal: " << path << ": image is " << img.width << "x" << img.height
                      << " but the camera (" << (o.camera.empty() ? o.params : o.camera) << ") is "
                      << dp.camera->width << "x" << dp.camera->height << "\n";
            rc = EXIT_INPUT;
            continue;
        }
        FrameOut fo =
            o.engine == "float" ? detect_float(img, bp, fixed_view, *ws) : detect_fixed(img, bp, *ws);
        std::vector<PhotoFit> photo;
        if (o.refine == "photometric")
            for (auto &s : fo.spheres) {
                photo.push_back(refine_photometric(img, *dp.camera, s, *ws));
                apply_photometric(photo.back(), *dp.camera, dp.radius_mm, s);
            }
        if (o.json_out) {
            json j = {{"image", path},
                      {"width", img.width},
                      {"height", img.height},
                      {"engine", o.engine},
                      {"correction", dp.correction},
                      {"threshold", fo.threshold},
                      {"polarity", fo.polarity == BC_POL_DARK ? "dark" : "bright"}};
            j["spheres"] = json::array();
            j["rejected"] = json::array();
            for (size_t k = 0; k < fo.spheres.size(); k++) {
                json sj = sphere_json(fo.spheres[k]);
                if (k < photo.size()) sj["photometric"] = photometric_json(photo[k]);
                j["spheres"].push_back(sj);
                if (fo.spheres[k].flags & ~BC_FLAGS_INFO)
                    j["rejected"].push_back({{"sphere", k},
                                             {"u", fo.spheres[k].u},
                                             {"v", fo.spheres[k].v},
                                             {"reasons", flag_reasons(fo.spheres[k], bp.det.min_contrast)}});
            }
            if (fo.too_small)
                j["rejected"].push_back(
                    {{"blobs", fo.too_small},
                     {"reasons", {"smaller than min_radius_px " + std::to_string(bp.det.min_radius_px)}}});
            if (fo.too_large)
                j["rejected"].push_back(
                    {{"blobs", fo.too_large},
                     {"reasons", {"larger than max_radius_px " + std::to_string(bp.det.max_radius_px)}}});
            if (fo.dropped)
                j["rejected"].push_back(
                    {{"blobs", fo.dropped},
                     {"reasons",
                      {"beyond the " + std::to_string(BC_MAX_SPHERES) + " spheres a frame reports"}}});
            if (fo.flat)
                j["rejected"].push_back({{"frame", true}, {"reasons", {frame_flat_reason(img, bp)}}});
            j["bits"] = img.bits;
            std::cout << j.dump() << "\n";
        } else {
            std::printf("%s: %ux%u, %zu spheres (threshold %u, %s on %s, correction %s, engine %s)\n",
                        path.c_str(), img.width, img.height, fo.spheres.size(), fo.threshold,
                        fo.polarity == BC_POL_DARK ? "dark" : "bright",
                        fo.polarity == BC_POL_DARK ? "bright" : "dark", dp.correction.c_str(),
                        o.engine.c_str());
            std::printf("  %3s %11s %11s %8s %8s %6s %5s %8s  %s\n", "#", "u", "v", "a", "b", "pts", "arc",
                        "rms", "flags");
            int i = 0;
            for (const auto &s : fo.spheres) {
                std::string fl;
                for (const auto &n : flag_names(s.flags)) fl += (fl.empty() ? "" : ",") + n;
                std::printf("  %3d %11.4f %11.4f %8.3f %8.3f %6d %5d %8.4f  %s\n", i++, s.u, s.v, s.ea, s.eb,
                            s.edge_points, s.arc_deg, s.fit_rms, fl.empty() ? "ok" : fl.c_str());
            }
        }
        // never a silent empty result: say why nothing was trusted
        {
            size_t trusted = 0;
            for (const auto &s : fo.spheres) trusted += !(s.flags & ~BC_FLAGS_INFO);
            if (trusted == 0 && !o.json_out) {
                std::string why;
                if (fo.flat) why = frame_flat_reason(img, bp);
                std::map<std::string, int> n;
                for (const auto &s : fo.spheres)
                    for (const auto &r : flag_names(s.flags & ~BC_FLAGS_INFO)) n[r]++;
                for (const auto &kv : n)
                    why += (why.empty() ? "" : ", ") + std::to_string(kv.second) + " " + kv.first;
                if (fo.too_small)
                    why += (why.empty() ? "" : ", ") + std::to_string(fo.too_small) +
                           " blobs below min_radius_px";
                if (fo.too_large)
                    why += (why.empty() ? "" : ", ") + std::to_string(fo.too_large) +
                           " blobs above max_radius_px";
                if (why.empty()) why = "no blob of the expected polarity";
                std::fflush(stdout);
                std::fprintf(stderr, "ballcal: %s: no trusted sphere (%zu candidates: %s)\n", path.c_str(),
                             fo.spheres.size(), why.c_str());
            }
        }
    }
    return rc;
}

struct RenderOpts {
    std::string scene, out, truth;
    int random = 0;
    double radius_mm = 15, z0 = 700, z1 = 1000, fx = 1500, noise = -1, blur = -1, k1 = 0;
    int width = 1392, height = 1040, bits = 0;
    uint64_t seed = 1;
    bool json_out = false;
};

int cmd_render(const RenderOpts &o)
{
    bcr_scene s;
    if (!o.scene.empty()) {
        std::ifstream in(o.scene);
        if (!in) throw std::runtime_error(o.scene + ": cannot open scene file");
        json j;
        try {
            j = json::parse(in);
        } catch (const json::exception &e) {
            throw std::runtime_error(o.scene + ": not valid JSON: " + e.what());
        }
        s = scene_from_json(j, o.scene);
    } else {
        bcr_camera cam{};
        cam.width = o.width;
        cam.height = o.height;
        cam.fx = cam.fy = o.fx;
        cam.cx = (o.width - 1) / 2.0;
        cam.cy = (o.height - 1) / 2.0;
        cam.dist[0] = o.k1;
        s = random_scene(cam, o.random > 0 ? o.random : 12, o.radius_mm, o.z0, o.z1, o.seed);
    }
    if (o.noise >= 0) s.noise = o.noise;
    if (o.blur >= 0) s.blur = o.blur;
    if (o.bits) {
        const double k = std::ldexp(1.0, o.bits - s.bits);
        s.bg *= k;
        s.fg *= k;
        s.noise *= k;
        s.bits = o.bits;
    }
    const Image img = render_image(s);
    save_pgm(o.out, img);
    json t = scene_truth(s);
    if (!o.truth.empty()) {
        std::ofstream tf(o.truth);
        if (!tf) throw std::runtime_error(o.truth + ": cannot create truth file");
        tf << t.dump(1) << "\n";
        Camera c;
        c.width = s.cam.width;
        c.height = s.cam.height;
        c.fx = s.cam.fx;
        c.fy = s.cam.fy;
        c.cx = s.cam.cx;
        c.cy = s.cam.cy;
        for (size_t i = 0; i < 5; i++) c.dist[i] = s.cam.dist[i];
        std::string cam_path = o.truth;
        const auto dot = cam_path.rfind(".json");
        cam_path = (dot != std::string::npos ? cam_path.substr(0, dot) : cam_path) + ".camera.yaml";
        save_camera_yaml(cam_path, c);
    }
    if (o.json_out)
        std::cout << json({{"image", o.out}, {"spheres", s.nspheres}, {"truth", o.truth}}).dump() << "\n";
    else
        std::printf("%s: %dx%d, %d spheres, %d-bit%s%s\n", o.out.c_str(), s.cam.width, s.cam.height,
                    s.nspheres, s.bits, o.truth.empty() ? "" : ", truth in ", o.truth.c_str());
    return 0;
}

struct ScoreOpts {
    std::string detections, truth;
    double match_px = 3;
    bool json_out = false;
};

// Scores `sphere detect --json` output against a ground-truth file
// (`sphere render --truth`, or the POV-Ray truth): each trusted sphere (no flag but "occluded") is
// matched to the nearest true centre image within match_px.
int cmd_score(const ScoreOpts &o)
{
    std::ifstream tf(o.truth);
    if (!tf) throw std::runtime_error(o.truth + ": cannot open truth file");
    json truth;
    try {
        truth = json::parse(tf);
    } catch (const json::exception &e) {
        throw std::runtime_error(o.truth + ": not valid JSON: " + e.what());
    }
    if (!truth.contains("spheres") || !truth["spheres"].is_array())
        throw std::runtime_error(o.truth + ": no \"spheres\" array");
    std::ifstream df(o.detections);
    if (!df) throw std::runtime_error(o.detections + ": cannot open detections");
    std::string line;
    double s2 = 0, s2e = 0, worst = 0, s2f = 0, worst_f = 0;
    int n = 0, flagged = 0, unmatched = 0, frames = 0, nf = 0;
    json errors = json::array(), flagged_errors = json::array();
    while (std::getline(df, line)) {
        if (line.empty()) continue;
        json d = json::parse(line);
        frames++;
        for (const auto &s : d["spheres"]) {
            // "occluded" describes a trusted centre (fitted on the sphere's own arc); every
            // other flag means "do not trust"
            bool trusted = true, centre = true;
            for (const auto &f : s["flags"]) {
                if (f != "occluded") trusted = false;
                if (f == "no_center") centre = false;
            }
            double best = 1e30, ell = 0;
            for (const auto &t : truth["spheres"]) {
                const double du = t["proj"][0].get<double>() - s["u"].get<double>();
                const double dv = t["proj"][1].get<double>() - s["v"].get<double>();
                if (std::hypot(du, dv) < best) {
                    best = std::hypot(du, dv);
                    ell = std::hypot(t["proj"][0].get<double>() - s["ellipse"]["cx"].get<double>(),
                                     t["proj"][1].get<double>() - s["ellipse"]["cy"].get<double>());
                }
            }
            if (!trusted) {
                flagged++;
                if (centre && best <= o.match_px) {
                    s2f += best * best;
                    worst_f = std::max(worst_f, best);
                    nf++;
                    flagged_errors.push_back(best);
                }
                continue;
            }
            if (best > o.match_px) {
                unmatched++;
                continue;
            }
            s2 += best * best;
            s2e += ell * ell;
            worst = std::max(worst, best);
            errors.push_back(best);
            n++;
        }
    }
    const double rms = n ? std::sqrt(s2 / n) : 0, rmse = n ? std::sqrt(s2e / n) : 0;
    if (o.json_out) {
        std::cout << json({{"frames", frames},
                           {"matched", n},
                           {"flagged", flagged},
                           {"unmatched", unmatched},
                           {"truth_spheres", truth["spheres"].size()},
                           {"rms_px", rms},
                           {"worst_px", worst},
                           {"ellipse_center_rms_px", rmse},
                           {"errors_px", errors},
                           {"flagged_with_centre", nf},
                           {"flagged_rms_px", nf ? std::sqrt(s2f / nf) : 0.0},
                           {"flagged_worst_px", worst_f},
                           {"flagged_errors_px", flagged_errors}})
                         .dump()
                  << "\n";
    } else {
        std::printf(
            "score: %d of %zu true spheres matched (%d flagged, %d unmatched); centre rms %.4f px, worst "
            "%.4f px; uncorrected ellipse-centre rms %.4f px\n",
            n, truth["spheres"].size() * size_t(frames), flagged, unmatched, rms, worst, rmse);
    }
    return unmatched ? 1 : 0;
}

} // namespace

int main(int argc, char **argv)
{
    // Ceres logs through glog; its findings (a rank-deficient covariance) are reported by the commands
    FLAGS_minloglevel = google::GLOG_FATAL;
    CLI::App app{"ballcal: calibration-grade sphere-centre and line-scan measurement (host tool)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("ballcal ") + BALLCAL_VERSION);

    auto *sphere = app.add_subcommand("sphere", "sphere targets: detect, simulate, fit-correction, ideal, "
                                                "sensitivity, workflow-demo, render, score, bench, accuracy");
    sphere->require_subcommand(1);

    DetectOpts d;
    auto *det = sphere->add_subcommand(
        "detect", "find spheres in images and report the image of each sphere centre to subpixel precision");
    det->add_option("IMAGE", d.images, "PGM (P5, 8/16 bit) or PNG (8/16 bit; colour is converted to grey)")
        ->required()
        ->check(CLI::ExistingFile);
    det->add_option("--camera", d.camera, "OpenCV FileStorage YAML: camera_matrix, distortion_coefficients");
    det->add_option("--params", d.params, "board parameter file PARAMS.json (poly coefficients, settings)");
    det->add_option(
           "--correction", d.correction,
           "exact (cone, needs a camera) | poly (Gu 2012 eq. 12) | none (ellipse centre); default: exact "
           "with --camera, poly with --params only, else none")
        ->check(CLI::IsMember({"exact", "poly", "none"}));
    det->add_option("--radius-mm", d.radius_mm, "sphere radius in mm: also report the 3D centre (exact mode)")
        ->check(CLI::NonNegativeNumber);
    det->add_option("--engine", d.engine,
                    "fixed (the board's fixed-point core, default) | float (double reference)")
        ->check(CLI::IsMember({"fixed", "float"}));
    det->add_option("--polarity", d.polarity, "auto | bright (spheres brighter) | dark")
        ->check(CLI::IsMember({"auto", "bright", "dark"}));
    det->add_option("--bits", d.bits,
                    "significant bits of 16-bit data (9..16; default: the bit length of the frame's largest "
                    "pixel, so 12-bit data in a 16-bit file is measured as 12-bit)")
        ->check(CLI::Range(8, 16));
    det->add_option(
           "--min-contrast", d.min_contrast,
           "edge contrast below which a sphere is flagged low_contrast, DN at 8-bit scale (default 20, "
           "or the --params file's)")
        ->check(CLI::Range(0, 255));
    det->add_option("--refine", d.refine,
                    "photometric: refit each sphere's centre to its pixels with a shaded-sphere model (lamp "
                    "light, ambient, background plane, edge blur; needs --camera); none (default)")
        ->check(CLI::IsMember({"none", "photometric"}));
    det->add_flag("--json", d.json_out, "one JSON object per image per line");

    RenderOpts r;
    auto *ren = sphere->add_subcommand("render",
                                       "render a ground-truth frame of spheres (tests, studies, benchmarks)");
    ren->add_option("-o,--out", r.out, "output PGM")->required();
    ren->add_option("--truth", r.truth, "write ground truth JSON here (and CAMERA .camera.yaml beside it)");
    ren->add_option("--scene", r.scene, "scene JSON (camera, spheres, occluders, levels, noise, blur, bits)");
    ren->add_option("--random", r.random, "random scene with N spheres (default 12)");
    ren->add_option("--seed", r.seed, "random seed");
    ren->add_option("--radius-mm", r.radius_mm, "random scene: sphere radius, mm");
    ren->add_option("--z-min", r.z0, "random scene: nearest depth, mm");
    ren->add_option("--z-max", r.z1, "random scene: farthest depth, mm");
    ren->add_option("--fx", r.fx, "random scene: focal length, px");
    ren->add_option("--k1", r.k1, "random scene: radial distortion k1");
    ren->add_option("--width", r.width, "random scene: width, px");
    ren->add_option("--height", r.height, "random scene: height, px");
    ren->add_option("--noise", r.noise, "override noise sigma, DN");
    ren->add_option("--blur", r.blur, "override blur sigma, px");
    ren->add_option("--bits", r.bits, "output bit depth 8..16 (levels scale with it)")
        ->check(CLI::Range(8, 16));
    ren->add_flag("--json", r.json_out, "JSON summary");

    ScoreOpts sc;
    auto *sco = sphere->add_subcommand("score", "score `sphere detect --json` output against ground truth");
    sco->add_option("DETECTIONS", sc.detections, "JSON Lines from `ballcal sphere detect --json`")
        ->required();
    sco->add_option("--truth", sc.truth, "truth JSON with spheres[].proj (from `sphere render --truth`)")
        ->required();
    sco->add_option("--match-px", sc.match_px, "largest distance to count as the same sphere, px");
    sco->add_flag("--json", sc.json_out, "JSON summary");

    BenchOpts bo;
    auto *ben =
        sphere->add_subcommand("bench", "time the core beside the OpenCV pipeline on the same frames");
    ben->add_option("FRAME", bo.frames, "frames (PGM/PNG)")->required()->check(CLI::ExistingFile);
    ben->add_option("--truth", bo.truths, "truth JSON per frame, in order (accuracy of both)");
    ben->add_option("--camera", bo.cameras, "camera YAML per frame, in order (exact mode)");
    ben->add_option("--reps", bo.reps, "timed repetitions per frame (median reported)")
        ->check(CLI::PositiveNumber);
    ben->add_flag("--json", bo.json_out, "JSON summary line");

    AccuracyOpts ao;
    auto *acc =
        sphere->add_subcommand("accuracy", "accuracy report on rendered frames: error against radius, noise, "
                                           "distortion and arc coverage (CSV + PNG)");
    acc->add_option("--out", ao.out, "output folder (created)");
    acc->add_option("--frames", ao.frames, "frames per sweep point")->check(CLI::PositiveNumber);
    acc->add_flag("--json", ao.json_out, "print the report as JSON");

    SimulateOpts so;
    std::string sim_cam;
    double sfx = 3600, sfy = 0, scx = -1, scy = -1;
    int sw = 1392, sh = 1040;
    auto *sim = sphere->add_subcommand(
        "simulate",
        "Gu 2012's bias study with the exact conic (Fig. 2-5) and where its polynomial fails (CSV + PNG)");
    sim->add_option("--camera", sim_cam, "camera YAML (else --fx --fy --cx --cy --width --height)");
    sim->add_option("--fx", sfx, "focal length, px (default 3600, Gu 2012's camera)");
    sim->add_option("--fy", sfy, "focal length y, px (default fx)");
    sim->add_option("--cx", scx, "principal point x (default image centre)");
    sim->add_option("--cy", scy, "principal point y (default image centre)");
    sim->add_option("--width", sw, "image width, px");
    sim->add_option("--height", sh, "image height, px");
    sim->add_option("--sigma-min", so.sigma_min, "smallest sigma = r / Z0");
    sim->add_option("--sigma-max", so.sigma_max, "largest sigma = r / Z0");
    sim->add_option("--grid", so.grid, "grid points per axis")->check(CLI::Range(5, 401));
    sim->add_option("--out", so.out, "output folder (created)");
    sim->add_flag("--json", so.json_out, "print the summary as JSON");

    SensitivityOpts seo;
    auto *sen = sphere->add_subcommand(
        "sensitivity", "Monte Carlo (Gu 2012 §4.2): stage and radius errors against the polynomial, K error "
                       "against the exact model");
    sen->add_option("--fx", sfx,
                    "focal length, px (default 3600); the image size and centre as for simulate");
    sen->add_option("--width", sw, "image width, px");
    sen->add_option("--height", sh, "image height, px");
    sen->add_option("--sigma", seo.sigma, "sigma = r / Z0");
    sen->add_option("--position-mm", seo.pos_mm, "stage position error, +- mm per axis (uniform)");
    sen->add_option("--radius-tol-mm", seo.radius_tol_mm, "sphere radius tolerance, +- mm (uniform)");
    sen->add_option("--k-rel", seo.k_rel, "1-sigma relative error of fx, fy for the exact model");
    sen->add_option("--k-px", seo.k_px, "1-sigma error of cx, cy, px, for the exact model");
    sen->add_option("--trials", seo.trials, "Monte Carlo trials")->check(CLI::Range(10, 100000));
    sen->add_option("--seed", seo.seed, "random seed");
    sen->add_option("--out", seo.out, "output folder (created)");
    sen->add_flag("--json", seo.json_out, "JSON summary");

    FitCorrectionOpts fo;
    auto *fit =
        sphere->add_subcommand("fit-correction", "fit Gu 2012's eq. 13 correction from ideal/measured pairs");
    fit->add_option("PAIRS", fo.pairs, "CSV with header u_ideal,v_ideal,u_measured,v_measured")->required();
    fit->add_option("--principal", fo.principal, "cx,cy of eq. 12 (the principal point)")->required();
    fit->add_option("-o,--out", fo.out, "board parameter file PARAMS.json to write")->required();
    fit->add_option("--base", fo.base, "PARAMS.json whose camera and settings to keep");
    fit->add_flag("--json", fo.json_out, "JSON report");

    std::string wf_dir = "build/workflow";
    bool wf_json = false;
    auto *wfd = sphere->add_subcommand("workflow-demo",
                                       "Gu 2012's whole workflow on rendered stage frames, files kept "
                                       "for rerunning each step (docs/correction.md)");
    wfd->add_option("--out", wf_dir, "output folder (created)");
    wfd->add_flag("--json", wf_json, "JSON summary");

    IdealOpts io;
    auto *ide = sphere->add_subcommand(
        "ideal", "ideal centre images of stage positions (Gu 2012 §4.1 step 2), OpenCV model");
    ide->add_option("POSITIONS", io.positions, "CSV x_mm,y_mm,z_mm in the stage frame")->required();
    ide->add_option("--camera", io.camera, "camera YAML")->required();
    ide->add_option("--pose", io.pose, "YAML with rvec and tvec: stage to camera")->required();
    ide->add_option("-o,--out", io.out, "output CSV (default stdout)");
    ide->add_flag("--json", io.json_out, "JSON output");

    std::string cc_rig, cc_out, cc_truth;
    bool cc_opencv = false, cc_json = false;
    auto *ccal = sphere->add_subcommand(
        "calibrate-camera",
        "calibrate cameras from spheres at stage-known positions, or unknown ones (experimental; "
        "docs/camcal.md): DLT start, then a bundle "
        "adjustment of K, distortion and each camera's pose on the outline points; 1 sigma, projection "
        "uncertainty, relative poses");
    ccal->add_option("RIG", cc_rig, "RIG.json: {radius_mm, cameras: [{name, positions CSV, width, height}]}")
        ->required();
    ccal->add_option("-o,--out", cc_out,
                     "folder for <camera>.yaml (OpenCV FileStorage), calibration.json and the "
                     "uncertainty maps (PNG)");
    ccal->add_option("--truth", cc_truth, "truth.json from sphere rig-simulate: score against it");
    ccal->add_flag("--compare-opencv", cc_opencv,
                   "with --truth: also OpenCV calibrateCamera on the ellipse centres, scored the same way");
    ccal->add_flag("--json", cc_json, "JSON output");
    RigSimSpec rs;
    std::string rs_out;
    auto *rsim =
        sphere->add_subcommand("rig-simulate", "render a sphere calibration session for 1..8 cameras "
                                               "with ground truth (rig.json, <camera>.csv, truth.json)");
    rsim->add_option("-o,--out", rs_out, "folder to write")->required();
    rsim->add_option("--cameras", rs.cameras, "cameras on a circle around the stage volume")
        ->capture_default_str();
    rsim->add_option("--separation-deg", rs.sep_deg, "angle between neighbouring cameras")
        ->capture_default_str();
    rsim->add_option("--positions", rs.positions, "stage positions rendered")->capture_default_str();
    rsim->add_option("--heldout", rs.heldout, "further positions kept for checking (truth only)")
        ->capture_default_str();
    rsim->add_option("--f", rs.f, "focal length of the first camera, px")->capture_default_str();
    rsim->add_option("--k1", rs.k1, "radial k1 of the first camera")->capture_default_str();
    rsim->add_option("--radius-mm", rs.radius_mm, "sphere radius")->capture_default_str();
    rsim->add_option("--distance-mm", rs.distance_mm, "camera distance from the stage centre")
        ->capture_default_str();
    rsim->add_option("--noise", rs.noise_dn, "Gaussian noise, DN")->capture_default_str();
    rsim->add_option("--blur", rs.blur_px, "Gaussian blur, px")->capture_default_str();
    rsim->add_option("--seed", rs.seed, "seed")->capture_default_str();
    rsim->add_flag("--unknown-positions", rs.unknown_positions,
                   "write the CSVs with image names only: calibrate-camera then solves the positions too");
    rsim->add_flag("--json", cc_json, "JSON output");
    int rs_trials = 30;
    auto *rstudy = sphere->add_subcommand(
        "rig-study",
        "Monte Carlo check of calibrate-camera's 1 sigma on the first camera of a rig-simulate rig "
        "(same options): reported against observed spread");
    rstudy->add_option("--trials", rs_trials, "noise draws")->capture_default_str();
    rstudy->add_option("--f", rs.f, "focal length, px")->capture_default_str();
    rstudy->add_option("--k1", rs.k1, "radial k1")->capture_default_str();
    rstudy->add_option("--positions", rs.positions, "stage positions")->capture_default_str();
    rstudy->add_option("--noise", rs.noise_dn, "Gaussian noise, DN")->capture_default_str();
    rstudy->add_option("--radius-mm", rs.radius_mm, "sphere radius")->capture_default_str();
    rstudy->add_flag("--json", cc_json, "JSON output");

    std::string ls_frames, ls_out, ls_model, ls_points, ls_plot;
    CalibOptions ls_opt;
    bool ls_json = false;
    auto *ls = app.add_subcommand("linescan",
                                  "line-scan cameras: calibrate from a stripe pattern on a stage, project");
    ls->require_subcommand(1);
    auto *ls_cal = ls->add_subcommand(
        "calibrate",
        "calibrate from FRAMES.json (docs/linescan.md): exact cross-ratio features, the well-posed "
        "view-plane solve, refinement on the stripe positions, 1-sigma per parameter");
    ls_cal->add_option("FRAMES", ls_frames, "FRAMES.json: {pattern, frames: [{image, stage_mm}]}")
        ->required();
    ls_cal->add_option("-o,--out", ls_out, "MODEL.json to write");
    ls_cal
        ->add_option("--distortion", ls_opt.distortion,
                     "radial (k1, k2, p2: OpenCV's radial-tangential model on the line, refined jointly), "
                     "paper (Wang 2014's eq. 11 k0, k1, p by its Fig. 3 iteration) or none")
        ->check(CLI::IsMember({"none", "radial", "paper"}))
        ->capture_default_str();
    ls_cal
        ->add_option("--features", ls_opt.features,
                     "exact (cross-ratios, scan line fitted; refinement on the stripe lines) or paper ("
                     "Wang 2014's eq. 3 ratios and Table 1; refinement on those points, eq. 25)")
        ->check(CLI::IsMember({"exact", "paper"}))
        ->capture_default_str();
    ls_cal->add_option("--plot", ls_plot, "PNG: the projection uncertainty across the line");
    ls_cal->add_flag("--json", ls_json, "JSON output (the model, warnings, DLT rank)");
    auto *ls_proj = ls->add_subcommand("project", "project world points with a line-scan model");
    ls_proj->add_option("--camera", ls_model, "MODEL.json from linescan calibrate")->required();
    ls_proj->add_option("POINTS", ls_points, "POINTS.json: {points_mm: [[X,Y,Z], ...]}")->required();
    ls_proj->add_flag("--json", ls_json, "JSON output: {u: [...], plane_distance_mm: [...]}");

    LineSimSpec sim_spec;
    std::string sim_dir;
    double sim_end_px = 0;
    auto *ls_sim = ls->add_subcommand(
        "simulate", "render line-scan frames of the stripe pattern on a stage grid, with ground truth "
                    "(frames.json, pattern.json, truth.json; docs/linescan.md)");
    ls_sim->add_option("-o,--out", sim_dir, "directory to write")->required();
    ls_sim->add_option("--width", sim_spec.width, "pixels on the line")->capture_default_str();
    ls_sim->add_option("--lines", sim_spec.lines, "lines per frame (the same scan, fresh noise)")
        ->capture_default_str();
    ls_sim->add_option("--bits", sim_spec.bits, "8 or 16")
        ->check(CLI::IsMember({8, 16}))
        ->capture_default_str();
    ls_sim->add_option("--f", sim_spec.f, "focal length, px")->capture_default_str();
    ls_sim->add_option("--u0", sim_spec.u0, "principal point, px")->capture_default_str();
    std::vector<double> sim_rot, sim_T;
    ls_sim
        ->add_option("--rot-deg", sim_rot,
                     "camera rotation rx ry rz, deg (R = Rz Ry Rx; ry tilts the pattern against the line); "
                     "default 1 -0.5 0.7")
        ->expected(3);
    ls_sim->add_option("--T-mm", sim_T, "camera translation, mm (Xc = R Xw + T); default -100 -45 1100")
        ->expected(3);
    bool sim_aim = false;
    ls_sim->add_flag("--aim", sim_aim,
                     "change T so that the default target stays centred under --rot-deg (tilt studies)");
    ls_sim->add_option("--k1", sim_spec.k1, "radial k1 on the normalised coordinate")->capture_default_str();
    ls_sim->add_option("--k2", sim_spec.k2, "radial k2")->capture_default_str();
    ls_sim->add_option("--end-distortion-px", sim_end_px,
                       "set k1 so that the line's farther end moves by this many px (overrides --k1/--k2)");
    ls_sim->add_option("--noise", sim_spec.noise_dn, "Gaussian noise per pixel, DN")->capture_default_str();
    ls_sim->add_option("--blur", sim_spec.blur_px, "Gaussian blur sigma, px")->capture_default_str();
    ls_sim->add_option("--vignetting", sim_spec.vignetting, "relative illumination fall-off at the ends")
        ->capture_default_str();
    ls_sim->add_option("--seed", sim_spec.seed, "noise seed")->capture_default_str();
    ls_sim->add_flag("--json", ls_json, "JSON output");
    std::string study_which, study_plot;
    int study_trials = 100;
    auto *ls_study = ls->add_subcommand(
        "study",
        "studies on the project's renders: montecarlo (reported 1 sigma against the observed spread), "
        "tilt (Wang 2014's eq. 3 features against the exact ones), parallelism (Wang 2014's eq. 20-24 "
        "against direct projection)");
    ls_study->add_option("STUDY", study_which, "montecarlo | tilt | parallelism")
        ->required()
        ->check(CLI::IsMember({"montecarlo", "tilt", "parallelism"}));
    ls_study->add_option("--trials", study_trials, "renders (montecarlo; tilt uses trials/20 per tilt)")
        ->capture_default_str();
    ls_study->add_option("--plot", study_plot, "PNG to write");
    ls_study->add_flag("--json", ls_json, "JSON output");

    AcquireOptions acq;
    std::string acq_out;
    auto *ls_acq = ls->add_subcommand(
        "acquire",
        "grab one line-scan frame (W x N lines) through Aravis: GigE Vision, USB3 Vision, or Aravis's "
        "fake camera (Fake_1); exit 5 when the camera is missing, refuses a setting or times out");
    ls_acq
        ->add_option("--device", acq.device,
                     "Aravis device id (arv-tool-0.8 lists them), e.g. Fake_1 or an IP")
        ->required();
    ls_acq->add_option("--lines", acq.lines, "lines in the frame")->capture_default_str();
    ls_acq->add_option("--width", acq.width, "pixels (0: the sensor's width)")->capture_default_str();
    ls_acq->add_option("--x-offset", acq.x_offset, "first pixel")->capture_default_str();
    ls_acq->add_option("--pixel-format", acq.pixel_format, "Mono8 or Mono16")
        ->check(CLI::IsMember({"Mono8", "Mono16"}))
        ->capture_default_str();
    ls_acq->add_option("--exposure-us", acq.exposure_us, "exposure time, us (0: leave the camera's)");
    ls_acq->add_option("--line-rate-hz", acq.line_rate_hz,
                       "line rate (AcquisitionLineRate; on area-mode cameras the frame rate = rate / lines)");
    ls_acq
        ->add_option("--trigger", acq.trigger,
                     "none (free run), software, or a trigger source such as Line0/Line1 (the stage encoder)")
        ->capture_default_str();
    ls_acq->add_option("--timeout-ms", acq.timeout_ms, "give up after this long without a frame")
        ->capture_default_str();
    ls_acq->add_option("--inject", acq.inject,
                       "fake cameras only: a PGM/PNG the fake sensor shows (tests, make run); the frame that "
                       "arrives is compared with it pixel for pixel");
    ls_acq->add_option("-o,--out", acq_out, "FRAME.pgm to write")->required();
    ls_acq->add_flag("--json", ls_json, "JSON output");

    std::string ls_truth;
    auto *ls_score =
        ls->add_subcommand("score", "a line-scan model against ground truth: f and u0 errors, and the "
                                    "model's projection of the true crossings against their images");
    ls_score->add_option("MODEL", ls_model, "MODEL.json")->required();
    ls_score->add_option("--truth", ls_truth, "truth.json (f_px, u0, frames of {world_mm, u})")->required();
    ls_score->add_flag("--json", ls_json, "JSON output");

    BoardOpts bo_;
    auto *board =
        app.add_subcommand("board", "talk to a capture board over its link: info, flash, read, stream, "
                                    "trigger, stats, reset, session (docs/SPEC-link.md)");
    board->require_subcommand(1);
    auto dev = [&](CLI::App *c) {
        c->add_option("--device", bo_.device,
                      "unix:PATH (the sim board's socket) or usb[:VID:PID[:SERIAL]] (hex; default 1d6b:0104)")
            ->capture_default_str();
        c->add_flag("--json", bo_.json_out, "JSON output");
        return c;
    };
    auto *b_info =
        dev(board->add_subcommand("info", "firmware version, board, sensor format, parameter set in force"));
    auto *b_stats = dev(board->add_subcommand(
        "stats",
        "counters: frames, overruns, trigger bounces, missed triggers, CRC errors, duplicates, timing"));
    auto *b_read = dev(board->add_subcommand(
        "read", "read the board's parameters; --json prints PARAMS.json itself, so it can be flashed again"));
    b_read->add_option("-o,--out", bo_.out, "also write PARAMS.json here");
    auto *b_flash = dev(board->add_subcommand(
        "flash",
        "write PARAMS.json to the board's flash (chunked, committed to the inactive slot), then read "
        "it back and compare; fails unless identical"));
    b_flash->add_option("PARAMS", bo_.params, "board parameter file (docs/formats.md)")->required();
    auto *b_reset =
        dev(board->add_subcommand("reset", "soft reset: reload the parameters from flash, clear counters"));
    auto *b_trig =
        dev(board->add_subcommand("trigger", "software trigger: capture, measure and print the result"));
    b_trig->add_option("-n,--count", bo_.count, "number of triggers (default 1)");
    auto *b_stream = dev(board->add_subcommand(
        "stream", "stream results: JSON Lines (--json) or a live table with rates; Ctrl-C stops"));
    b_stream->add_option("-n,--count", bo_.count, "stop after N frames (0 = until Ctrl-C)");
    b_stream->add_option("--seconds", bo_.seconds, "stop after S seconds");
    b_stream->add_option("--period-us", bo_.period_us,
                         "expected trigger period, for overrun and missed-trigger accounting (0 = unknown)");
    b_stream->add_option("--debounce-us", bo_.debounce_us, "trigger edges closer than this are bounces")
        ->capture_default_str();
    auto *b_sess = dev(board->add_subcommand(
        "session",
        "sphere calibration session on the sim board: measure every stage position, fit Gu 2012's "
        "polynomial, flash it with K, measure again (poly, then exact), score against ground truth"));
    b_sess->add_option("--scene", bo_.scene, "the stage scene the sim board runs (ballcal-fw --scene)")
        ->required();
    b_sess->add_option("--test-every", bo_.test_every, "hold out every Nth stage position for testing")
        ->capture_default_str();
    b_sess->add_option("--out", bo_.out, "folder for session.json and the flashed PARAMS files");

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError &e) {
        return app.exit(e);
    }
    try {
        try {
            if (b_info->parsed()) return cmd_board_info(bo_);
            if (b_stats->parsed()) return cmd_board_stats(bo_);
            if (b_read->parsed()) return cmd_board_read(bo_);
            if (b_flash->parsed()) return cmd_board_flash(bo_);
            if (b_reset->parsed()) return cmd_board_reset(bo_);
            if (b_trig->parsed()) return cmd_board_trigger(bo_);
            if (b_stream->parsed()) return cmd_board_stream(bo_);
            if (b_sess->parsed()) return cmd_board_session(bo_);
            if (ls_acq->parsed()) return cmd_linescan_acquire(acq, acq_out, ls_json);
        } catch (const LinkError &e) {
            std::cerr << "ballcal: " << e.what() << "\n";
            return EXIT_LINK;
        } catch (const BoardError &e) {
            std::cerr << "ballcal: the board refused: " << e.what() << "\n";
            return EXIT_REFUSED;
        }
        if (ls_cal->parsed()) return cmd_linescan_calibrate(ls_frames, ls_out, ls_opt, ls_plot, ls_json);
        if (ls_proj->parsed()) return cmd_linescan_project(ls_model, ls_points, ls_json);
        if (ls_sim->parsed()) {
            if (sim_rot.size() == 3)
                sim_spec.rot_deg = std::array<double, 3>{sim_rot[0], sim_rot[1], sim_rot[2]};
            if (sim_T.size() == 3) sim_spec.T_mm = std::array<double, 3>{sim_T[0], sim_T[1], sim_T[2]};
            if (sim_aim) {
                const auto rot = sim_spec.rot_deg;
                sim_spec.rot_deg = LineSimSpec{}.rot_deg;
                sim_spec.rotate_about_target(rot);
            }
            if (sim_end_px != 0) sim_spec.set_end_distortion(sim_end_px);
            return cmd_linescan_simulate(sim_spec, sim_dir, ls_json);
        }
        if (ls_study->parsed()) return cmd_linescan_study(study_which, study_trials, study_plot, ls_json);
        if (ls_score->parsed()) return cmd_linescan_score(ls_model, ls_truth, ls_json);
        if (ccal->parsed()) return cmd_calibrate_camera(cc_rig, cc_out, cc_truth, cc_opencv, cc_json);
        if (rsim->parsed()) return cmd_rig_simulate(rs, rs_out, cc_json);
        if (rstudy->parsed()) return cmd_rig_study(rs, rs_trials, cc_json);
        if (det->parsed()) return cmd_detect(d);
        if (ren->parsed()) return cmd_render(r);
        if (sco->parsed()) return cmd_score(sc);
        if (ben->parsed()) return cmd_bench(bo);
        if (sim->parsed()) {
            if (!sim_cam.empty())
                so.camera = load_camera_yaml(sim_cam);
            else {
                so.camera.width = sw;
                so.camera.height = sh;
                so.camera.fx = sfx;
                so.camera.fy = sfy > 0 ? sfy : sfx;
                so.camera.cx = scx >= 0 ? scx : (sw - 1) / 2.0;
                so.camera.cy = scy >= 0 ? scy : (sh - 1) / 2.0;
            }
            if (so.camera.width < 16 || so.camera.height < 16)
                throw std::runtime_error("simulate: the camera needs image_width and image_height");
            if (!(so.sigma_min > 0 && so.sigma_max > so.sigma_min && so.sigma_max < 0.2))
                throw std::runtime_error("simulate: need 0 < sigma-min < sigma-max < 0.2");
            std::filesystem::create_directories(so.out);
            return cmd_simulate(so);
        }
        if (sen->parsed()) {
            seo.camera.width = sw;
            seo.camera.height = sh;
            seo.camera.fx = seo.camera.fy = sfx;
            seo.camera.cx = (sw - 1) / 2.0;
            seo.camera.cy = (sh - 1) / 2.0;
            std::filesystem::create_directories(seo.out);
            return cmd_sensitivity(seo);
        }
        if (fit->parsed()) return cmd_fit_correction(fo);
        if (ide->parsed()) return cmd_ideal(io);
        if (wfd->parsed()) return cmd_workflow_demo(wf_dir, wf_json);
        if (acc->parsed()) {
            std::filesystem::create_directories(ao.out);
            return cmd_accuracy(ao);
        }
    } catch (const std::exception &e) {
        std::cerr << "ballcal: " << e.what() << "\n";
        return EXIT_INPUT;
    }
    return 0;
}
