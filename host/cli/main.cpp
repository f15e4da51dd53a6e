// ballcal: the host tool. main() and the options of every command, by group (sphere, its camera
// calibration, linescan, board); the bodies live in the domains and in host/cli's other files.
// One translation unit on purpose: CLI11 2.1 is header-only and costs about 20 s of compile per file
// that includes it (its validators and error classes are compiled in each), so only this file does.
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <iostream>

#include <malloc.h>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "board/board.h"
#include "board/link.h"
#include "cli/commands.h"
#include "common/ceres_log.h"
#include "common/input.h"
#include "common/printable.h"
#include "linescan/acquire.h"
#include "linescan/linescan.h"
#include "sphere/correction.h"
#include "studies/bench.h"
#include "studies/rig_sim.h"
#include "studies/wand_sim.h"
#include "studies/workflow.h"

#ifndef BALLCAL_VERSION
#define BALLCAL_VERSION "0.1.0"
#endif

namespace ballcal::cli
{

namespace
{

// The body of the command the parse selected; empty until a subcommand's callback sets it.
using Run = std::function<int()>;

// Gives subcommand `c` an options struct O, kept alive by its callback, and body `f(const O &)` run
// after the parse. Returns the struct for the options to bind to.
template <class O, class F> O &command(CLI::App *c, Run &run, F f)
{
    auto o = std::make_shared<O>();
    c->callback([o, f, &run] { run = [o, f] { return f(*o); }; });
    return *o;
}

// A finite number in [lo, hi], for every numeric option: CLI::Range lets NaN through (every comparison
// with it is false) and says nothing of infinities. A value outside is a usage error (exit 2) naming
// the option, the value and the range.
CLI::Validator in(double lo, double hi)
{
    auto num = [](double v) {
        std::string t = std::to_string(v);
        t.erase(t.find_last_not_of('0') + 1);
        if (!t.empty() && t.back() == '.') t.pop_back();
        return t;
    };
    const std::string range = "[" + num(lo) + ", " + num(hi) + "]";
    return CLI::Validator(
        [lo, hi, range](std::string &s) -> std::string {
            char *end = nullptr;
            const double v = std::strtod(s.c_str(), &end);
            if (end == s.c_str() || *end != '\0' || !std::isfinite(v))
                return "'" + s + "' is not a finite number";
            if (v < lo || v > hi) return s + " is outside " + range;
            return {};
        },
        range);
}

// A group's description names every command in it, from what was registered (so --help cannot omit one).
void list_commands(CLI::App *group, const std::string &what)
{
    std::string d = what + ": ";
    for (const CLI::App *c : group->get_subcommands([](CLI::App *c) { return !c->get_name().empty(); }))
        d += c->get_name() + ", ";
    d.resize(d.size() - 2);
    group->description(d);
}

// ---- sphere
// sphere detect
void add_detect(CLI::App *sphere, Run &run)
{
    auto *det = sphere->add_subcommand(
        "detect", "find spheres in images and report the image of each sphere centre to subpixel precision");
    auto &d = command<DetectOpts>(det, run, cmd_detect);
    det->add_option(
        "IMAGE", d.images,
        "PGM (P5, 8/16 bit), PNG or TIFF (8/16 bit; colour is converted to grey), or a directory: "
        "its .pgm/.png/.tif/.tiff files, sorted by name");
    det->add_option("--camera", d.s.camera,
                    "OpenCV FileStorage YAML: camera_matrix, distortion_coefficients");
    det->add_option("--params", d.s.params, "board parameter file PARAMS.json (poly coefficients, settings)");
    det->add_option(
           "--correction", d.s.correction,
           "exact (cone, needs a camera) | poly (Gu 2012 eq. 12) | none (ellipse centre); default: the one "
           "--params names (a file naming none: poly with a poly block, else exact with a camera, else "
           "none); "
           "without --params, exact with --camera, else none")
        ->check(CLI::IsMember({"exact", "poly", "none"}));
    det->add_option("--radius-mm", d.s.radius_mm,
                    "sphere radius in mm: also report the 3D centre (exact mode)")
        ->check(in(0, 1e4));
    det->add_option("--engine", d.s.engine,
                    "fixed (the board's fixed-point core, default) | float (double reference)")
        ->check(CLI::IsMember({"fixed", "float"}));
    det->add_option("--polarity", d.s.polarity, "auto | bright (spheres brighter) | dark")
        ->check(CLI::IsMember({"auto", "bright", "dark"}));
    det->add_option("--bits", d.s.bits,
                    "significant bits of 16-bit data (9..16; default: the bit length of the frame's largest "
                    "pixel, so 12-bit data in a 16-bit file is measured as 12-bit)")
        ->check(in(8, 16));
    det->add_option(
           "--min-contrast", d.s.min_contrast,
           "edge contrast below which a sphere is flagged low_contrast, DN at 8-bit scale (default 0: "
           "6 sigma of the frame's measured noise, or the --params file's); set, it also refuses a frame "
           "whose two grey classes are closer than it")
        ->check(in(0, 255));
    det->add_option(
           "--refine", d.s.refine,
           "auto (default): with --camera (exact correction), refit the centre of each sphere the core "
           "flags shaded, model_mismatch or imprecise to its pixels with a shaded-sphere model (lamp "
           "light, ambient, background plane, edge blur); without a camera, the core's answer, an "
           "imprecise centre's 1 sigma widened by the shading its test cannot exclude. "
           "photometric: refit every sphere (needs --camera). none: the core's answer. Each "
           "sphere's \"path\" says which its centre is")
        ->check(CLI::IsMember({"auto", "none", "photometric"}));
    det->add_option(
        "--wand", d.s.wand,
        "WAND.json (sphere wand-simulate, docs/camcal.md): name each frame's balls by their radii and "
        "the bar's lengths, give each its 3D centre, and report the lengths measured (needs --camera)");
    det->add_option(
           "-j,--jobs", d.jobs,
           "frames measured in parallel (default: the machine's cores); results are written in input "
           "order, identical to one job")
        ->check(in(1, 256));
    det->add_option(
        "--overlay", d.overlay,
        "write DIR/<image>.overlay.png per image: outline points used (green) and rejected (red), "
        "the ellipse, the ellipse centre (+), the sphere centre (x), index and flags");
    det->add_flag("-q,--quiet", d.quiet, "no progress bar (it is shown only on a terminal, on stderr)");
    auto *live = det->add_option_group("live camera", "measure frames from a camera as they arrive");
    live->add_option(
        "--device", d.device,
        "aravis:ID: an area-scan GigE Vision or USB3 Vision camera (`ballcal sphere cameras` lists "
        "them; aravis:Fake_1 is Aravis's fake camera); no IMAGE then");
    live->add_option("--frames", d.frames, "live: frames to measure (default 100)")->check(in(1, 1e9));
    live->add_option("--exposure-us", d.exposure_us, "live: exposure time, us (default: the camera's)")
        ->check(in(1, 1e8));
    live->add_option("--frame-rate", d.frame_rate_hz,
                     "live: AcquisitionFrameRate, Hz (default: the camera's)")
        ->check(in(0.01, 1e6));
    live->add_option("--pixel-format", d.pixel_format, "live: Mono8 | Mono10 | Mono12 | Mono16 (unpacked)")
        ->check(CLI::IsMember({"Mono8", "Mono10", "Mono12", "Mono16"}));
    live->add_option("--queue", d.queue,
                     "live: frames buffered between the camera and the measurement (default 8); a frame that "
                     "finds the queue full is dropped and counted")
        ->check(in(2, 1024));
    live->add_option("--timeout-ms", d.timeout_ms, "live: give up when no frame arrives for this long")
        ->check(in(1, 600000));
    live->add_option(
            "--inject", d.inject,
            "live, Aravis fake camera only: the image (or directory of images, in turn) the fake sensor "
            "shows")
        ->group("");
    det->add_flag("--json", d.json_out, "one JSON object per image per line");
    auto *cams =
        sphere->add_subcommand("cameras", "list the GigE Vision and USB3 Vision cameras Aravis sees");
    auto &cj = command<CamerasOpts>(cams, run, cmd_list_cameras);
    cams->add_flag("--fake", cj.fake, "also list Aravis's in-process fake camera (Fake_1), for tests");
    cams->add_flag("--json", cj.json_out, "one JSON object per camera per line");
}

// sphere render, score, bench, accuracy: frames with ground truth
void add_files(CLI::App *sphere, Run &run)
{
    auto *ren = sphere->add_subcommand("render",
                                       "render a ground-truth frame of spheres (tests, studies, benchmarks)");
    auto &r = command<RenderOpts>(ren, run, cmd_render);
    ren->add_option("-o,--out", r.out, "output PGM")->required();
    ren->add_option("--truth", r.truth, "write ground truth JSON here (and CAMERA .camera.yaml beside it)");
    ren->add_option("--scene", r.scene, "scene JSON (camera, spheres, occluders, levels, noise, blur, bits)");
    ren->add_option("--random", r.random, "random scene with N spheres (default 12)")->check(in(1, 10000));
    ren->add_option("--seed", r.seed, "random seed");
    ren->add_option("--radius-mm", r.radius_mm, "random scene: sphere radius, mm")->check(in(0.01, 1e4));
    ren->add_option("--z-min", r.z0, "random scene: nearest depth, mm")->check(in(1, 1e7));
    ren->add_option("--z-max", r.z1, "random scene: farthest depth, mm")->check(in(1, 1e7));
    ren->add_option("--fx", r.fx, "random scene: focal length, px")->check(in(10, 1e6));
    ren->add_option("--k1", r.k1, "random scene: radial distortion k1")->check(in(-1, 1));
    ren->add_option("--width", r.width, "random scene: width, px")->check(in(16, 65535));
    ren->add_option("--height", r.height, "random scene: height, px")->check(in(16, 65535));
    ren->add_option("--noise", r.noise, "override noise sigma, DN")->check(in(0, 1e4));
    ren->add_option("--blur", r.blur, "override blur sigma, px")->check(in(0, 20));
    ren->add_option("--bits", r.bits, "output bit depth 8..16 (levels scale with it)")->check(in(8, 16));
    ren->add_flag("--json", r.json_out, "JSON summary");

    auto *sco = sphere->add_subcommand("score", "score `sphere detect --json` output against ground truth");
    auto &sc = command<ScoreOpts>(sco, run, cmd_score);
    sco->add_option("DETECTIONS", sc.detections, "JSON Lines from `ballcal sphere detect --json`")
        ->required();
    sco->add_option("--truth", sc.truth, "truth JSON with spheres[].proj (from `sphere render --truth`)")
        ->required();
    sco->add_option("--match-px", sc.match_px, "largest distance to count as the same sphere, px")
        ->check(in(0, 1e4));
    sco->add_flag("--json", sc.json_out, "JSON summary");

    auto *ben =
        sphere->add_subcommand("bench", "time the core beside the OpenCV pipeline on the same frames");
    auto &bo = command<BenchOpts>(ben, run, cmd_bench);
    ben->add_option("FRAME", bo.frames, "frames (PGM/PNG)")->required();
    ben->add_option("--truth", bo.truths, "truth JSON per frame, in order (accuracy of both)");
    ben->add_option("--camera", bo.cameras, "camera YAML per frame, in order (exact mode)");
    ben->add_option("--reps", bo.reps, "timed repetitions per frame (median reported)")->check(in(1, 1e6));
    ben->add_flag("--json", bo.json_out, "JSON summary line");

    auto *acc =
        sphere->add_subcommand("accuracy", "accuracy report on rendered frames: error against radius, noise, "
                                           "distortion and arc coverage (CSV + PNG)");
    auto &ao = command<AccuracyOpts>(acc, run, run_accuracy);
    acc->add_option("--out", ao.out, "output folder (created)");
    acc->add_option("--frames", ao.frames, "frames per sweep point")->check(in(1, 1e5));
    acc->add_flag("--json", ao.json_out, "print the report as JSON");
    auto *bl = sphere->add_subcommand(
        "opencv-baseline",
        "the OpenCV ellipse pipeline on files, as make bench times it beside sphere detect");
    auto &bo2 = command<BaselineOpts>(bl, run, cmd_opencv_baseline);
    bl->add_option("IMAGE", bo2.images, "PGM, PNG or TIFF files (cv::imread)")->required();
    bl->add_flag("--fast", bo2.fast, "Sobel + Canny(dx, dy) instead of Canny(image): the same edges, faster");
    bl->add_flag("--json", bo2.json_out,
                 "one JSON object per image per line: the ellipses (uncorrected centres)");
}

// sphere simulate, sensitivity: Gu 2012's studies
void add_studies(CLI::App *sphere, Run &run)
{
    auto *sim = sphere->add_subcommand(
        "simulate",
        "Gu 2012's bias study with the exact conic (Fig. 2-5) and where its polynomial fails (CSV + PNG)");
    auto &sm = command<SimulateCmd>(sim, run, run_simulate);
    sim->add_option("--camera", sm.camera, "camera YAML (else --fx --fy --cx --cy --width --height)");
    sim->add_option("--fx", sm.fx, "focal length, px (default 3600, Gu 2012's camera)")->check(in(10, 1e6));
    sim->add_option("--fy", sm.fy, "focal length y, px (default fx)")->check(in(0, 1e6));
    sim->add_option("--cx", sm.cx, "principal point x (default image centre)")->check(in(-1, 1e5));
    sim->add_option("--cy", sm.cy, "principal point y (default image centre)")->check(in(-1, 1e5));
    sim->add_option("--width", sm.width, "image width, px")->check(in(16, 65535));
    sim->add_option("--height", sm.height, "image height, px")->check(in(16, 65535));
    sim->add_option("--sigma-min", sm.so.sigma_min, "smallest sigma = r / Z0")->check(in(0, 0.2));
    sim->add_option("--sigma-max", sm.so.sigma_max, "largest sigma = r / Z0")->check(in(0, 0.2));
    sim->add_option("--grid", sm.so.grid, "grid points per axis")->check(in(5, 401));
    sim->add_option("--out", sm.so.out, "output folder (created)");
    sim->add_flag("--json", sm.so.json_out, "print the summary as JSON");

    auto *sen = sphere->add_subcommand(
        "sensitivity", "Monte Carlo (Gu 2012 §4.2): stage and radius errors against the polynomial, K error "
                       "against the exact model");
    auto &se = command<SensitivityCmd>(sen, run, run_sensitivity);
    sen->add_option("--fx", se.fx,
                    "focal length, px (default 3600); the image size and centre as for simulate")
        ->check(in(10, 1e6));
    sen->add_option("--width", se.width, "image width, px")->check(in(16, 65535));
    sen->add_option("--height", se.height, "image height, px")->check(in(16, 65535));
    sen->add_option("--sigma", se.so.sigma, "sigma = r / Z0")->check(in(1e-4, 0.2));
    sen->add_option("--position-mm", se.so.pos_mm, "stage position error, +- mm per axis (uniform)")
        ->check(in(0, 100));
    sen->add_option("--radius-tol-mm", se.so.radius_tol_mm, "sphere radius tolerance, +- mm (uniform)")
        ->check(in(0, 100));
    sen->add_option("--k-rel", se.so.k_rel, "1-sigma relative error of fx, fy for the exact model")
        ->check(in(0, 0.5));
    sen->add_option("--k-px", se.so.k_px, "1-sigma error of cx, cy, px, for the exact model")
        ->check(in(0, 1000));
    sen->add_option("--trials", se.so.trials, "Monte Carlo trials")->check(in(10, 100000));
    sen->add_option("--seed", se.so.seed, "random seed");
    sen->add_option("--out", se.so.out, "output folder (created)");
    sen->add_flag("--json", se.so.json_out, "JSON summary");
}

// sphere fit-correction, workflow-demo, ideal: the correction workflow
void add_correction(CLI::App *sphere, Run &run)
{
    auto *fit =
        sphere->add_subcommand("fit-correction", "fit Gu 2012's eq. 13 correction from ideal/measured pairs");
    auto &fo = command<FitCorrectionOpts>(fit, run, cmd_fit_correction);
    fit->add_option("PAIRS", fo.pairs, "CSV with header u_ideal,v_ideal,u_measured,v_measured")->required();
    fit->add_option("--principal", fo.principal,
                    "cx,cy of eq. 12 (the principal point; default: the --camera's cx,cy)")
        ->delimiter(',')
        ->expected(2)
        ->check(in(-1e5, 1e5));
    fit->add_option("-o,--out", fo.out, "board parameter file PARAMS.json to write")->required();
    fit->add_option("--base", fo.base, "PARAMS.json whose camera and settings to keep");
    fit->add_option("--camera", fo.camera,
                    "CAM.yaml (OpenCV FileStorage): its K, distortion and image size go into PARAMS.json, "
                    "so that the board can check it and apply the exact correction too");
    fit->add_option(
        "--report", fo.report,
        "FIT.json: the fit's report (residuals, leave-one-out, rejected pairs); PARAMS.json holds "
        "the board's parameters only");
    fit->add_option("--max-offset-px", fo.limits.max_offset_px,
                    "a pair whose measured and ideal centres are farther apart is left out and named (no "
                    "sphere-centre bias is that large)")
        ->check(in(0.01, 1e4))
        ->capture_default_str();
    fit->add_option(
           "--max-rejected", fo.limits.max_rejected_share,
           "the largest share of pairs the robust fit may leave out (each is named); more is refused "
           "(exit 3)")
        ->check(in(0, 0.5))
        ->capture_default_str();
    fit->add_option(
           "--max-loo-px", fo.limits.max_loo_rms_px,
           "the largest leave-one-out rms accepted: a fit that predicts its own pairs worse is refused "
           "(exit 3, nothing written)")
        ->check(in(0.001, 1e3))
        ->capture_default_str();
    fit->add_flag("--json", fo.json_out, "JSON report");

    auto *wfd = sphere->add_subcommand("workflow-demo",
                                       "Gu 2012's whole workflow on rendered stage frames, files kept "
                                       "for rerunning each step (docs/correction.md)");
    auto &wf = command<WorkflowOpts>(wfd, run, cmd_workflow_demo);
    wfd->add_option("--out", wf.dir, "output folder (created)");
    wfd->add_flag("--json", wf.json_out, "JSON summary");

    auto *ide = sphere->add_subcommand(
        "ideal", "ideal centre images of stage positions (Gu 2012 §4.1 step 2), OpenCV model");
    auto &io = command<IdealOpts>(ide, run, cmd_ideal);
    ide->add_option(
           "POSITIONS", io.positions,
           "CSV x_mm,y_mm,z_mm (one sphere per stage position) or position,x_mm,y_mm,z_mm (several), "
           "sphere centres in the stage frame")
        ->required();
    ide->add_option("--camera", io.camera, "camera YAML")->required();
    ide->add_option("--pose", io.pose, "YAML with rvec and tvec: stage to camera")->required();
    ide->add_option("-o,--out", io.out, "output CSV (default stdout)");
    ide->add_flag("--json", io.json_out, "JSON output");
}

// The options of a wand session's renderer, shared by wand-simulate and wand-study.
// (Defaults: the caller's, set before.)
void add_wand_spec(CLI::App *app, WandSimSpec &ws)
{
    app->add_option("--cameras", ws.rig.cameras, "cameras on a circle around the volume")
        ->check(in(2, 8))
        ->capture_default_str();
    app->add_option("--separation-deg", ws.rig.sep_deg, "angle between neighbouring cameras")
        ->check(in(0, 120))
        ->capture_default_str();
    app->add_option("--frames", ws.frames, "synchronised frames rendered")
        ->check(in(1, 100000))
        ->capture_default_str();
    app->add_option("--heldout", ws.heldout,
                    "further frames rendered for checking: listed as check_frames in wand.json, which "
                    "calibrate-wand measures after the solve")
        ->check(in(0, 100000))
        ->capture_default_str();
    app->add_option("--radius-a-mm", ws.radius_a_mm, "radius of ball A")
        ->check(in(0.1, 1000))
        ->capture_default_str();
    app->add_option("--radius-b-mm", ws.radius_b_mm,
                    "radius of ball B (A's too: a symmetric bar, its ends told apart across the cameras)")
        ->check(in(0.1, 1000))
        ->capture_default_str();
    app->add_option("--length-mm", ws.length_mm, "centre-to-centre length of the bar")
        ->check(in(1, 1e5))
        ->capture_default_str();
    app->add_option("--length-sigma-mm", ws.length_sigma_mm,
                    "the length's stated 1 sigma (written to wand.json)")
        ->check(in(0, 100))
        ->capture_default_str();
    app->add_option("--f", ws.rig.f, "focal length of the first camera, px")
        ->check(in(50, 1e5))
        ->capture_default_str();
    app->add_option("--k1", ws.rig.k1, "radial k1 of the first camera")
        ->check(in(-1, 1))
        ->capture_default_str();
    app->add_option("--width", ws.rig.width, "image width, px")->check(in(64, 8192))->capture_default_str();
    app->add_option("--height", ws.rig.height, "image height, px")
        ->check(in(64, 8192))
        ->capture_default_str();
    app->add_option("--distance-mm", ws.rig.distance_mm, "camera distance from the volume's centre")
        ->check(in(10, 1e6))
        ->capture_default_str();
    app->add_option("--noise", ws.rig.noise_dn, "Gaussian noise, DN")
        ->check(in(0, 100))
        ->capture_default_str();
    app->add_option("--blur", ws.rig.blur_px, "Gaussian blur, px")->check(in(0, 20))->capture_default_str();
    app->add_option("--seed", ws.rig.seed, "seed")->capture_default_str();
}

// sphere calibrate-camera, rig-simulate, rig-study: cameras from spheres (docs/camcal.md)
void add_camcal(CLI::App &app, Run &run)
{
    CLI::App *sphere = &app;
    auto *ccal = sphere->add_subcommand(
        "calibrate-camera",
        "calibrate cameras from spheres at stage-known positions, or unknown ones (experimental; "
        "docs/camcal.md): DLT start, then a bundle "
        "adjustment of K, distortion and each camera's pose on the outline points; 1 sigma, projection "
        "uncertainty, relative poses");
    auto &cc = command<CalibrateCameraOpts>(ccal, run, cmd_calibrate_camera);
    ccal->add_option("RIG", cc.cal.rig, "RIG.json: {radius_mm, cameras: [{name, positions CSV, width, height}]}")
        ->required();
    ccal->add_option("-o,--out", cc.out,
                     "folder for <camera>.yaml (OpenCV FileStorage), <camera>.pose.yaml (the stage to the "
                     "camera), <cam0>-<camK>.stereo.yaml (R, T), calibration.json, the views and the maps "
                     "(PNG); written only once every check passed");
    ccal->add_option("--truth", cc.cal.truth, "truth.json from sphere rig-simulate: score against it");
    ccal->add_flag("--compare-opencv", cc.cal.opencv,
                   "with --truth: also OpenCV calibrateCamera on the ellipse centres, scored the same way");
    ccal->add_option(
            "--max-rms-px", cc.cal.max_rms_px,
            "refuse (exit 3) a camera whose outline points are left at more rms than this, or with over "
            "10 % of them outliers; the message names the radius the outlines fit")
        ->check(in(1e-3, 1e3))
        ->capture_default_str();
    ccal->add_flag("--json", cc.json_out, "JSON output");
    auto *rsim =
        sphere->add_subcommand("rig-simulate", "render a sphere calibration session for 1..8 cameras "
                                               "with ground truth (rig.json, <camera>.csv, truth.json)");
    auto &rso = command<RigSimOpts>(rsim, run, cmd_rig_simulate);
    RigSimSpec &rs = rso.spec;
    rsim->add_option("-o,--out", rso.out, "folder to write")->required();
    rsim->add_option("--cameras", rs.cameras, "cameras on a circle around the stage volume")
        ->check(in(1, 8))
        ->capture_default_str();
    rsim->add_option("--separation-deg", rs.sep_deg, "angle between neighbouring cameras")
        ->check(in(0, 120))
        ->capture_default_str();
    rsim->add_option("--positions", rs.positions, "stage positions rendered")
        ->check(in(6, 10000))
        ->capture_default_str();
    rsim->add_option("--heldout", rs.heldout, "further positions kept for checking (truth only)")
        ->check(in(0, 10000))
        ->capture_default_str();
    rsim->add_option("--f", rs.f, "focal length of the first camera, px")
        ->check(in(50, 1e5))
        ->capture_default_str();
    rsim->add_option("--k1", rs.k1, "radial k1 of the first camera")->check(in(-1, 1))->capture_default_str();
    rsim->add_option("--radius-mm", rs.radius_mm, "sphere radius")
        ->check(in(0.1, 1000))
        ->capture_default_str();
    rsim->add_option("--distance-mm", rs.distance_mm, "camera distance from the stage centre")
        ->check(in(10, 1e6))
        ->capture_default_str();
    rsim->add_option("--noise", rs.noise_dn, "Gaussian noise, DN")->check(in(0, 100))->capture_default_str();
    rsim->add_option("--blur", rs.blur_px, "Gaussian blur, px")->check(in(0, 20))->capture_default_str();
    rsim->add_option("--seed", rs.seed, "seed")->capture_default_str();
    rsim->add_flag("--unknown-positions", rs.unknown_positions,
                   "write the CSVs with image names only: calibrate-camera then solves the positions too "
                   "(needs --cameras 2 "
                   "or more)");
    rsim->add_flag("--json", rso.json_out, "JSON output");
    auto *wsim = sphere->add_subcommand(
        "wand-simulate",
        "render a wand session: a bar of two balls waved through the volume of 2..8 cameras, "
        "with ground truth (wand.json, camK/fNNNN.pgm, truth.json)");
    auto &wso = command<WandSimOpts>(wsim, run, cmd_wand_simulate);
    wsim->add_option("-o,--out", wso.out, "folder to write")->required();
    wso.spec.rig.cameras = 2;
    wso.spec.rig.distance_mm = 1000;
    add_wand_spec(wsim, wso.spec);
    wsim->add_flag("--json", wso.json_out, "JSON output");
    auto *wcal = sphere->add_subcommand(
        "calibrate-wand",
        "calibrate 1..8 synchronised cameras from a wand waved through their volume (WAND.json, "
        "docs/camcal.md): no focal length needed; a bundle adjustment of every camera's K, distortion and "
        "pose and every frame's bar pose on the outline points, the bar's lengths held exactly; frames "
        "that disagree are left out by name");
    auto &wc = command<CalibrateWandOpts>(wcal, run, cmd_calibrate_wand);
    wcal->add_option(
            "WAND", wc.cal.wand,
            "WAND.json: {format \"ballcal-wand\", version 1, wand: {balls, lengths}, cameras, frames, "
            "check_frames}")
        ->required();
    wcal->add_option("-o,--out", wc.out,
                     "folder for <camera>.yaml, <camera>.pose.yaml (world = the first camera), "
                     "<cam0>-<camK>.stereo.yaml (R, T), calibration.json, views.csv and the plots; written "
                     "only once every check passed");
    wcal->add_option("--truth", wc.cal.truth, "truth.json from sphere wand-simulate: score against it");
    wcal->add_option("--stage", wc.cal.stage,
                     "RIG.json of stage-known positions (calibrate-camera's input, cameras named as in "
                     "WAND.json): solved together with the wand's frames, the stage's pose in the world with "
                     "the rest (a mixed rig)");
    wcal->add_option("--axis", wc.cal.axis,
                     "F1,F2: an axis frame from the bar laid on the floor twice: in frame F1 ball A is the "
                     "origin and ball B on +x, in frame F2 ball A is on the floor (+y side), z up; writes "
                     "<camera>.axis.pose.yaml beside the poses from the first camera")
        ->expected(2)
        ->delimiter(',');
    wcal->add_flag("--compare-centres", wc.cal.centres,
                   "also the anchor method (the ellipse centres as the centres' images, as easyWand fits), "
                   "with --truth scored beside the outlines' solve");
    wcal->add_option("--max-rms-px", wc.cal.max_rms_px,
                     "refuse (exit 3) a camera whose outline points are left at more rms than this")
        ->check(in(1e-3, 1e3))
        ->capture_default_str();
    wcal->add_flag("--json", wc.json_out, "JSON output");
    auto *wstudy = sphere->add_subcommand(
        "wand-study",
        "Monte Carlo check of calibrate-wand's 1 sigma: a wand-simulate session (same options) calibrated "
        "over fresh noise draws, the reported 1 sigma against the observed spread");
    auto &wst = command<WandSimOpts>(wstudy, run, cmd_wand_study);
    wst.spec.rig.cameras = 2;
    wst.spec.rig.distance_mm = 1000;
    wst.spec.rig.width = 640;
    wst.spec.rig.height = 480;
    wst.spec.rig.f = 700;
    wst.spec.frames = 60;
    wst.spec.heldout = 0;
    add_wand_spec(wstudy, wst.spec);
    wstudy->add_option("--trials", wst.trials, "noise draws")->check(in(2, 1e5))->capture_default_str();
    wstudy->add_flag("--json", wst.json_out, "JSON output");
    auto *rstudy = sphere->add_subcommand(
        "rig-study",
        "Monte Carlo check of calibrate-camera's 1 sigma on the first camera of a rig-simulate rig "
        "(same options): reported against observed spread");
    auto &rst = command<RigSimOpts>(rstudy, run, cmd_rig_study);
    rstudy->add_option("--trials", rst.trials, "noise draws")->check(in(2, 1e5))->capture_default_str();
    rstudy->add_option("--f", rst.spec.f, "focal length, px")->check(in(50, 1e5))->capture_default_str();
    rstudy->add_option("--k1", rst.spec.k1, "radial k1")->check(in(-1, 1))->capture_default_str();
    rstudy->add_option("--positions", rst.spec.positions, "stage positions")
        ->check(in(6, 10000))
        ->capture_default_str();
    rstudy->add_option("--noise", rst.spec.noise_dn, "Gaussian noise, DN")
        ->check(in(0, 100))
        ->capture_default_str();
    rstudy->add_option("--radius-mm", rst.spec.radius_mm, "sphere radius")
        ->check(in(0.1, 1000))
        ->capture_default_str();
    rstudy->add_flag("--json", rst.json_out, "JSON output");
}

void add_sphere_commands(CLI::App &app, Run &run)
{
    auto *sphere = app.add_subcommand("sphere");
    sphere->require_subcommand(1);
    add_detect(sphere, run);
    add_files(sphere, run);
    add_studies(sphere, run);
    add_correction(sphere, run);
    add_camcal(*sphere, run);
    list_commands(sphere, "sphere targets");
}

// ---- linescan (docs/linescan.md)
// linescan calibrate
void add_calibrate(CLI::App *ls, Run &run)
{
    auto *ls_cal = ls->add_subcommand(
        "calibrate",
        "calibrate from FRAMES.json (docs/linescan.md): exact cross-ratio features, the well-posed "
        "view-plane solve, refinement on the stripe positions, 1-sigma per parameter");
    auto &cal = command<LinescanCalibrateOpts>(ls_cal, run, cmd_linescan_calibrate);
    ls_cal->add_option("FRAMES", cal.frames, "FRAMES.json: {pattern, frames: [{image, stage_mm}]}")
        ->required();
    ls_cal->add_option("-o,--out", cal.out, "MODEL.json to write");
    ls_cal
        ->add_option(
            "--distortion", cal.calib.distortion,
            "radial (k1, k2 of OpenCV's model on the line, refined jointly; p2 stays 0, since a line "
            "camera cannot tell it from a rotation and a shift of u0), paper (Wang 2014's eq. 11 k0, "
            "k1, p by its Fig. 3 iteration) or none")
        ->check(CLI::IsMember({"none", "radial", "paper"}))
        ->capture_default_str();
    ls_cal
        ->add_option("--features", cal.calib.features,
                     "exact (cross-ratios, scan line fitted; refinement on the stripe lines) or paper ("
                     "Wang 2014's eq. 3 ratios and Table 1; refinement on those points, eq. 25)")
        ->check(CLI::IsMember({"exact", "paper"}))
        ->capture_default_str();
    ls_cal->add_option("--plot", cal.plot, "PNG: the projection uncertainty across the line");
    ls_cal
        ->add_option("--max-rms-px", cal.calib.max_rms_px,
                     "refuse (exit 3, no model written) a solve that leaves more residual rms than this")
        ->check(in(1e-4, 1e3))
        ->capture_default_str();
    ls_cal
        ->add_option("--max-rejected", cal.calib.max_rejected_share,
                     "the largest share of frames the robust solve may leave out (each is named); more is "
                     "refused (exit 3)")
        ->check(in(0, 0.5))
        ->capture_default_str();
    ls_cal->add_flag("--json", cal.json_out, "JSON output (the model, warnings, DLT rank)");
}

// linescan project
void add_project(CLI::App *ls, Run &run)
{
    auto *ls_proj = ls->add_subcommand("project", "project world points with a line-scan model");
    auto &proj = command<LinescanModelOpts>(ls_proj, run, cmd_linescan_project);
    ls_proj->add_option("--camera", proj.model, "MODEL.json from linescan calibrate")->required();
    ls_proj->add_option("POINTS", proj.points, "POINTS.json: {points_mm: [[X,Y,Z], ...]}")->required();
    ls_proj->add_flag("--json", proj.json_out, "JSON output: {u: [...], plane_distance_mm: [...]}");
}

// linescan simulate
void add_simulate(CLI::App *ls, Run &run)
{
    auto *ls_sim = ls->add_subcommand(
        "simulate", "render line-scan frames of the stripe pattern on a stage grid, with ground truth "
                    "(frames.json, pattern.json, truth.json; docs/linescan.md)");
    auto &sim = command<LineSimCmd>(ls_sim, run, run_linescan_simulate);
    LineSimSpec &sim_spec = sim.c.spec;
    ls_sim->add_option("-o,--out", sim.c.dir, "directory to write")->required();
    ls_sim->add_option("--width", sim_spec.width, "pixels on the line")
        ->check(in(64, 65536))
        ->capture_default_str();
    ls_sim->add_option("--lines", sim_spec.lines, "lines per frame (the same scan, fresh noise)")
        ->check(in(1, 4096))
        ->capture_default_str();
    ls_sim->add_option("--bits", sim_spec.bits, "8 or 16")
        ->check(CLI::IsMember({8, 16}))
        ->capture_default_str();
    ls_sim->add_option("--f", sim_spec.f, "focal length, px")->check(in(10, 1e6))->capture_default_str();
    ls_sim->add_option("--u0", sim_spec.u0, "principal point, px")
        ->check(in(-1e5, 1e5))
        ->capture_default_str();
    ls_sim
        ->add_option("--rot-deg", sim.rot,
                     "camera rotation rx ry rz, deg (R = Rz Ry Rx; ry tilts the pattern against the line); "
                     "default 1 -0.5 0.7")
        ->expected(3)
        ->check(in(-90, 90));
    ls_sim->add_option("--T-mm", sim.T, "camera translation, mm (Xc = R Xw + T); default -100 -45 1100")
        ->expected(3)
        ->check(in(-1e6, 1e6));
    ls_sim->add_flag("--aim", sim.aim,
                     "change T so that the default target stays centred under --rot-deg (tilt studies)");
    ls_sim->add_option("--k1", sim_spec.k1, "radial k1 on the normalised coordinate")
        ->check(in(-10, 10))
        ->capture_default_str();
    ls_sim->add_option("--k2", sim_spec.k2, "radial k2")->check(in(-100, 100))->capture_default_str();
    ls_sim
        ->add_option("--end-distortion-px", sim.end_px,
                     "set k1 so that the line's farther end moves by this many px (overrides --k1/--k2)")
        ->check(in(-1000, 1000));
    ls_sim->add_option("--noise", sim_spec.noise_dn, "Gaussian noise per pixel, DN")
        ->check(in(0, 1000))
        ->capture_default_str();
    ls_sim->add_option("--blur", sim_spec.blur_px, "Gaussian blur sigma, px")
        ->check(in(0, 20))
        ->capture_default_str();
    ls_sim->add_option("--vignetting", sim_spec.vignetting, "relative illumination fall-off at the ends")
        ->check(in(0, 0.95))
        ->capture_default_str();
    ls_sim->add_option("--seed", sim_spec.seed, "noise seed")->capture_default_str();
    ls_sim->add_flag("--json", sim.c.json_out, "JSON output");
}

// linescan study
void add_study(CLI::App *ls, Run &run)
{
    auto *ls_study = ls->add_subcommand(
        "study",
        "studies on the project's renders: montecarlo (reported 1 sigma against the observed spread), "
        "tilt (Wang 2014's eq. 3 features against the exact ones), parallelism (Wang 2014's eq. 20-24 "
        "against direct projection)");
    auto &study = command<LineStudyOpts>(ls_study, run, cmd_linescan_study);
    ls_study->add_option("STUDY", study.which, "montecarlo | tilt | parallelism")
        ->required()
        ->check(CLI::IsMember({"montecarlo", "tilt", "parallelism"}));
    ls_study->add_option("--trials", study.trials, "renders (montecarlo; tilt uses trials/20 per tilt)")
        ->check(in(1, 1e6))
        ->capture_default_str();
    ls_study->add_option("--plot", study.plot, "PNG to write");
    ls_study->add_flag("--json", study.json_out, "JSON output");
}

// linescan acquire
void add_acquire(CLI::App *ls, Run &run)
{
    auto *ls_acq = ls->add_subcommand(
        "acquire",
        "grab one line-scan frame (W x N lines) through Aravis: GigE Vision, USB3 Vision, or Aravis's "
        "fake camera (Fake_1); exit 5 when the camera is missing, refuses a setting or times out");
    auto &ac = command<AcquireCmdOpts>(ls_acq, run, cmd_linescan_acquire);
    AcquireOptions &acq = ac.acquire;
    ls_acq
        ->add_option("--device", acq.device,
                     "Aravis device id (arv-tool-0.8 lists them), e.g. Fake_1 or an IP")
        ->required();
    ls_acq->add_option("--lines", acq.lines, "lines in the frame")
        ->check(in(1, 65536))
        ->capture_default_str();
    ls_acq->add_option("--width", acq.width, "pixels (0: the sensor's width)")
        ->check(in(0, 65536))
        ->capture_default_str();
    ls_acq->add_option("--x-offset", acq.x_offset, "first pixel")->check(in(0, 65535))->capture_default_str();
    ls_acq->add_option("--pixel-format", acq.pixel_format, "Mono8 or Mono16")
        ->check(CLI::IsMember({"Mono8", "Mono16"}))
        ->capture_default_str();
    ls_acq->add_option("--exposure-us", acq.exposure_us, "exposure time, us (0: leave the camera's)")
        ->check(in(0, 1e8));
    ls_acq
        ->add_option("--line-rate-hz", acq.line_rate_hz,
                     "line rate (AcquisitionLineRate; on area-mode cameras the frame rate = rate / lines)")
        ->check(in(0, 1e7));
    ls_acq
        ->add_option("--trigger", acq.trigger,
                     "none (free run), software, or a trigger source such as Line0/Line1 (the stage encoder)")
        ->capture_default_str();
    ls_acq->add_option("--timeout-ms", acq.timeout_ms, "give up after this long without a frame")
        ->check(in(1, 3.6e6))
        ->capture_default_str();
    ls_acq->add_option("--inject", acq.inject,
                       "fake cameras only: a PGM/PNG the fake sensor shows (tests, make run); the frame that "
                       "arrives is compared with it pixel for pixel");
    ls_acq->add_option("-o,--out", ac.out, "FRAME.pgm to write")->required();
    ls_acq->add_flag("--json", ac.json_out, "JSON output");
}

// linescan score
void add_score(CLI::App *ls, Run &run)
{
    auto *ls_score =
        ls->add_subcommand("score", "a line-scan model against ground truth: f and u0 errors, and the "
                                    "model's projection of the true crossings against their images");
    auto &score = command<LinescanModelOpts>(ls_score, run, cmd_linescan_score);
    ls_score->add_option("MODEL", score.model, "MODEL.json")->required();
    ls_score->add_option("--truth", score.truth, "truth.json (f_px, u0, frames of {world_mm, u})")
        ->required();
    ls_score->add_flag("--json", score.json_out, "JSON output");
}

void add_linescan_commands(CLI::App &app, Run &run)
{
    auto *ls = app.add_subcommand("linescan");
    ls->require_subcommand(1);
    add_calibrate(ls, run);
    add_project(ls, run);
    add_simulate(ls, run);
    add_study(ls, run);
    add_acquire(ls, run);
    add_score(ls, run);
    list_commands(ls, "line-scan cameras");
}

// ---- board (docs/SPEC-link.md, docs/workflows.md)
// A board subcommand: its own BoardOpts with the options every board command takes.
BoardOpts &board_command(CLI::App *c, Run &run, int (*body)(const BoardOpts &))
{
    BoardOpts &o = command<BoardOpts>(c, run, body);
    c->add_option(
         "--device", o.device,
         "usb[:VID:PID[:SERIAL]] (the capture board; hex, default ids 1d6b:0104) or unix:PATH (the sim "
         "board's socket, as given to ballcal-fw --link)")
        ->capture_default_str();
    c->add_flag("--json", o.json_out, "JSON output");
    return o;
}

void add_board_commands(CLI::App &app, Run &run)
{
    auto *board = app.add_subcommand("board");
    board->require_subcommand(1);
    board_command(
        board->add_subcommand("info", "firmware version, board, sensor format, parameter set in force"), run,
        cmd_board_info);
    board_command(
        board->add_subcommand(
            "stats",
            "counters: frames, overruns, trigger bounces, missed triggers, CRC errors, duplicates, timing"),
        run, cmd_board_stats);
    auto *rd = board->add_subcommand(
        "read", "read the board's parameters; --json prints PARAMS.json itself, so it can be flashed again");
    rd->add_option("-o,--out", board_command(rd, run, cmd_board_read).out, "also write PARAMS.json here");
    auto *fl = board->add_subcommand(
        "flash", "write PARAMS.json to the board's flash (chunked, committed to the inactive "
                 "slot), then read it back and compare; fails unless identical");
    fl->add_option("PARAMS", board_command(fl, run, cmd_board_flash).params,
                   "board parameter file (docs/formats.md)")
        ->required();
    board_command(
        board->add_subcommand("reset", "soft reset: reload the parameters from flash, clear counters"), run,
        cmd_board_reset);
    auto *tr = board->add_subcommand("trigger", "software trigger: capture, measure and print the result");
    tr->add_option("-n,--count", board_command(tr, run, cmd_board_trigger).count,
                   "number of triggers (default 1)")
        ->check(in(1, 1e6));
    auto *st = board->add_subcommand(
        "stream", "stream results: JSON Lines (--json) or a live table with rates; Ctrl-C stops");
    BoardOpts &so = board_command(st, run, cmd_board_stream);
    st->add_option("-n,--count", so.count, "stop after N frames (0 = until Ctrl-C)")->check(in(0, 1e9));
    st->add_option("--seconds", so.seconds, "stop after S seconds (0 = no limit)")->check(in(0, 1e7));
    st->add_option("--period-us", so.period_us,
                   "expected trigger period, for overrun and missed-trigger accounting (0 = unknown)")
        ->check(in(0, 1e9));
    st->add_option("--debounce-us", so.debounce_us, "trigger edges closer than this are bounces")
        ->check(in(0, 1e7))
        ->capture_default_str();
    st->add_option(
          "--trigger-delay-us", so.trigger_delay_us,
          "a trigger at e takes the first frame that started in [e + D, e + D + W] (docs/timing.md); "
          "default: the board's")
        ->check(in(0, 1e7));
    st->add_option("--match-window-us", so.match_window_us,
                   "W of that window: the exposure plus latency for a triggered camera, a frame period plus "
                   "twice the stamp jitter for a free-running one; default: the board's")
        ->check(in(1, 1e7));
    auto *se = board->add_subcommand(
        "session",
        "Gu 2012's sphere calibration session on any board (docs/workflows.md): measure every stage "
        "position, pair each sphere with its ideal point, fit the polynomial and flash it with K, then "
        "measure again (poly, then exact) and score the held-out positions against their ideal points");
    BoardOpts &sess = board_command(se, run, cmd_board_session);
    se->add_option("--positions", sess.positions,
                   "CSV position,x_mm,y_mm,z_mm: each sphere's centre in the stage frame at each stage "
                   "position, in the stage's order (or x_mm,y_mm,z_mm: one sphere per position)")
        ->required();
    se->add_option("--camera", sess.camera, "camera YAML (OpenCV FileStorage), e.g. from calibrate-camera")
        ->required();
    se->add_option("--pose", sess.pose,
                   "stage-to-camera pose: calibrate-camera's DIR/<camera>.pose.yaml (or its calibration.json "
                   "of one camera), or a YAML/JSON with rvec and tvec (docs/formats.md)")
        ->required();
    se->add_option("--radius-mm", sess.radius_mm, "the spheres' radius")->required()->check(in(0.01, 1e4));
    se->add_option("--trigger", sess.trigger,
                   "host: the host triggers each position (after --move); stage: the stage triggers the "
                   "board once per position, in the CSV's order")
        ->check(CLI::IsMember({"host", "stage"}))
        ->capture_default_str();
    se->add_option("--move", sess.move,
                   "with --trigger host: a shell command that moves the stage to position $BALLCAL_POSITION "
                   "(0, 1, ...) and returns once it is there; without it the board's stage is assumed to "
                   "step by itself (the sim board's does)");
    se->add_option("--seconds", sess.seconds, "with --trigger stage: how long a pass may take")
        ->check(in(1, 1e6))
        ->default_val(120);
    se->add_flag("--cycle", sess.cycle,
                 "with --trigger stage: the stage repeats its positions with no start the host can see (the "
                 "sim board's free-running stage): the first frame that clearly matches one position fixes "
                 "the order, and a failed frame waits for the next round; without it the first frame "
                 "streamed is position 0 and frames past the last position are counted as extra");
    se->add_option("--gate-px", sess.gate_px,
                   "a measured sphere pairs with the nearest ideal point within this distance (from where "
                   "its ellipse centre should be)")
        ->check(in(0.1, 100))
        ->capture_default_str();
    se->add_option("--test-every", sess.test_every, "hold out every Nth stage position for testing")
        ->check(in(2, 1000))
        ->capture_default_str();
    se->add_option("--out", sess.out, "folder for session.json and the flashed PARAMS files");
    auto *sr = board->add_subcommand(
        "sim-rig", "write a sim-board stage scene's rig files (positions.csv, camera.yaml, pose.yaml): what "
                   "a real rig has from its stage and calibrate-camera, for `board session` on the sim");
    BoardOpts &sro = command<BoardOpts>(sr, run, cmd_board_sim_rig);
    sr->add_flag("--json", sro.json_out, "JSON output");
    sr->add_option("SCENE", sro.scene, "the stage scene the sim board runs (ballcal-fw --scene)")->required();
    sr->add_option("-o,--out", sro.out, "folder to write")->required();
    list_commands(board, "a capture board over its link (docs/SPEC-link.md)");
}

// A mistyped command (`sphere detek`): CLI11 takes the word for a positional and says only "A
// subcommand is required". Names the word, the group and the nearest command instead; false when the
// command words are all known.
bool unknown_command(CLI::App &app, int argc, char **argv)
{
    CLI::App *group = &app;
    std::string path = "ballcal";
    for (int i = 1; i < argc && group; i++) {
        const std::string w = argv[i];
        if (w.empty() || w[0] == '-') return false;
        // option groups are nameless subcommands to CLI11: not commands
        const auto subs = group->get_subcommands([](CLI::App *c) { return !c->get_name().empty(); });
        if (subs.empty()) return false;
        std::vector<std::string> names;
        CLI::App *next = nullptr;
        for (CLI::App *c : subs) {
            names.push_back(c->get_name());
            if (c->get_name() == w) next = c;
        }
        if (!next) {
            std::string all;
            for (const auto &n : names) all += (all.empty() ? "" : ", ") + n;
            std::cerr << path << ": no command '" << printable(w) << "' (did you mean '"
                      << nearest_name(w, names) << "'? the commands: " << all << ")\n";
            return true;
        }
        path += " " + w;
        group = next;
    }
    return false;
}

// A mistyped option (`sphere detect --treshold 5`): CLI11 says "The following arguments were not expected".
// Names the command, the word and the command's nearest option instead; false when no word starts with '-'.
bool unknown_option(CLI::App &app)
{
    CLI::App *cur = &app;
    std::string path = "ballcal";
    std::string cmd; // the command's words, for "ballcal sphere detect: ..."
    for (;;) {
        const auto subs = cur->get_subcommands();
        if (subs.empty()) break;
        cur = subs[0];
        if (!cur->get_name().empty()) cmd += " " + cur->get_name();
    }
    path += cmd;
    std::vector<std::string> names; // long names, without their dashes
    for (const CLI::Option *op : cur->get_options())
        for (const auto &l : op->get_lnames()) names.push_back(l);
    for (const std::string &w : cur->remaining()) {
        if (w.size() < 2 || w[0] != '-') continue;
        const std::string key = w.substr(0, w.find('='));
        const std::string bare = key.substr(key.find_first_not_of('-'));
        size_t d = 0;
        const std::string near = nearest_name(bare, names, &d);
        // a suggestion only when it is near (an edit for each 3 letters): `--treshold` is no `--help`
        const bool close = !near.empty() && d <= std::max<size_t>(2, bare.size() / 3);
        std::cerr << path << ": no option '" << printable(key) << "' ("
                  << (close ? "did you mean '--" + near + "'? " : std::string()) << path
                  << " --help lists them)\n";
        return true;
    }
    return false;
}

} // namespace

} // namespace ballcal::cli

int main(int argc, char **argv)
{
    using namespace ballcal;
    using namespace ballcal::cli;
    quiet_ceres_logging();
    // Frames are megabytes each: glibc would map each buffer afresh (above its mmap threshold) and hand
    // it back at free, so every frame of a batch paid its page faults again (half of `sphere detect`'s
    // time on 1392 x 1040 frames, perf). Kept in the heap and reused instead.
    mallopt(M_MMAP_THRESHOLD, 256 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    CLI::App app{"ballcal: calibration-grade sphere-centre and line-scan measurement (host tool)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("ballcal ") + BALLCAL_VERSION);
    Run run;
    add_sphere_commands(app, run);
    add_linescan_commands(app, run);
    add_board_commands(app, run);
    if (unknown_command(app, argc, argv)) return EXIT_USAGE;
    try {
        app.parse(argc, argv);
    } catch (const CLI::ExtrasError &e) {
        if (unknown_option(app)) return EXIT_USAGE;
        return app.exit(e) == 0 ? EXIT_OK_ : EXIT_USAGE;
    } catch (const CLI::ParseError &e) {
        // --help and --version exit 0; every parse error (CLI11's own codes are 100-114) exits 2. CLI11's
        // message quotes the arguments it did not expect: printed line by line through printable().
        std::ostringstream err;
        const int code = app.exit(e, std::cout, err);
        std::istringstream lines(err.str());
        for (std::string line; std::getline(lines, line);) std::cerr << printable(line, false) << "\n";
        return code == 0 ? EXIT_OK_ : EXIT_USAGE;
    }
    if (!run) return EXIT_OK_; // unreachable: every group requires a subcommand with a body
    // A message can hold a file name or a board's text: printed through printable() (names already
    // escaped where the message was made are left as they are), so it cannot drive the terminal.
    try {
        return run();
    } catch (const ballcal::UsageError &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_USAGE;
    } catch (const ballcal::LinkError &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_LINK;
    } catch (const ballcal::BoardError &e) {
        std::cerr << "ballcal: the board refused: " << printable(e.what(), false) << "\n";
        return EXIT_REFUSED;
    } catch (const std::exception &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_INPUT;
    }
}
