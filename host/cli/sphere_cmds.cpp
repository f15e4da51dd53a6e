// `ballcal sphere ...`: registration of the sphere tool's commands (detect, render, score, bench,
// studies, correction); calibrate-camera and the rig commands are added by camcal_cmds.cpp.
#include <filesystem>
#include <stdexcept>

#include "cli/sphere_cmds.h"
#include "common/camera.h"
#include "sphere/correction.h"
#include "studies/accuracy.h"
#include "studies/bench.h"
#include "studies/simulate.h"

namespace ballcal::cli
{

namespace
{
int run_accuracy(const AccuracyOpts &o)
{
    std::filesystem::create_directories(o.out);
    return cmd_accuracy(o);
}

// simulate's camera: a YAML file, or a pinhole from --fx --fy --cx --cy --width --height.
struct SimulateCmd {
    SimulateOpts so;
    std::string camera;
    double fx = 3600, fy = 0, cx = -1, cy = -1; // fy 0: fx; cx, cy < 0: the image centre
    int width = 1392, height = 1040;
};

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
    return cmd_simulate(so);
}

struct SensitivityCmd {
    SensitivityOpts so;
    double fx = 3600;
    int width = 1392, height = 1040;
};

int run_sensitivity(const SensitivityCmd &c)
{
    SensitivityOpts so = c.so;
    so.camera.width = c.width;
    so.camera.height = c.height;
    so.camera.fx = so.camera.fy = c.fx;
    so.camera.cx = (c.width - 1) / 2.0;
    so.camera.cy = (c.height - 1) / 2.0;
    std::filesystem::create_directories(so.out);
    return cmd_sensitivity(so);
}
// sphere detect
void add_detect(CLI::App *sphere, Run &run)
{
    auto *det = sphere->add_subcommand(
        "detect", "find spheres in images and report the image of each sphere centre to subpixel precision");
    auto &d = command<DetectOpts>(det, run, cmd_detect);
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

    auto *sco = sphere->add_subcommand("score", "score `sphere detect --json` output against ground truth");
    auto &sc = command<ScoreOpts>(sco, run, cmd_score);
    sco->add_option("DETECTIONS", sc.detections, "JSON Lines from `ballcal sphere detect --json`")
        ->required();
    sco->add_option("--truth", sc.truth, "truth JSON with spheres[].proj (from `sphere render --truth`)")
        ->required();
    sco->add_option("--match-px", sc.match_px, "largest distance to count as the same sphere, px");
    sco->add_flag("--json", sc.json_out, "JSON summary");

    auto *ben =
        sphere->add_subcommand("bench", "time the core beside the OpenCV pipeline on the same frames");
    auto &bo = command<BenchOpts>(ben, run, cmd_bench);
    ben->add_option("FRAME", bo.frames, "frames (PGM/PNG)")->required()->check(CLI::ExistingFile);
    ben->add_option("--truth", bo.truths, "truth JSON per frame, in order (accuracy of both)");
    ben->add_option("--camera", bo.cameras, "camera YAML per frame, in order (exact mode)");
    ben->add_option("--reps", bo.reps, "timed repetitions per frame (median reported)")
        ->check(CLI::PositiveNumber);
    ben->add_flag("--json", bo.json_out, "JSON summary line");

    auto *acc =
        sphere->add_subcommand("accuracy", "accuracy report on rendered frames: error against radius, noise, "
                                           "distortion and arc coverage (CSV + PNG)");
    auto &ao = command<AccuracyOpts>(acc, run, run_accuracy);
    acc->add_option("--out", ao.out, "output folder (created)");
    acc->add_option("--frames", ao.frames, "frames per sweep point")->check(CLI::PositiveNumber);
    acc->add_flag("--json", ao.json_out, "print the report as JSON");
}

// sphere simulate, sensitivity: Gu 2012's studies
void add_studies(CLI::App *sphere, Run &run)
{
    auto *sim = sphere->add_subcommand(
        "simulate",
        "Gu 2012's bias study with the exact conic (Fig. 2-5) and where its polynomial fails (CSV + PNG)");
    auto &sm = command<SimulateCmd>(sim, run, run_simulate);
    sim->add_option("--camera", sm.camera, "camera YAML (else --fx --fy --cx --cy --width --height)");
    sim->add_option("--fx", sm.fx, "focal length, px (default 3600, Gu 2012's camera)");
    sim->add_option("--fy", sm.fy, "focal length y, px (default fx)");
    sim->add_option("--cx", sm.cx, "principal point x (default image centre)");
    sim->add_option("--cy", sm.cy, "principal point y (default image centre)");
    sim->add_option("--width", sm.width, "image width, px");
    sim->add_option("--height", sm.height, "image height, px");
    sim->add_option("--sigma-min", sm.so.sigma_min, "smallest sigma = r / Z0");
    sim->add_option("--sigma-max", sm.so.sigma_max, "largest sigma = r / Z0");
    sim->add_option("--grid", sm.so.grid, "grid points per axis")->check(CLI::Range(5, 401));
    sim->add_option("--out", sm.so.out, "output folder (created)");
    sim->add_flag("--json", sm.so.json_out, "print the summary as JSON");

    auto *sen = sphere->add_subcommand(
        "sensitivity", "Monte Carlo (Gu 2012 §4.2): stage and radius errors against the polynomial, K error "
                       "against the exact model");
    auto &se = command<SensitivityCmd>(sen, run, run_sensitivity);
    sen->add_option("--fx", se.fx,
                    "focal length, px (default 3600); the image size and centre as for simulate");
    sen->add_option("--width", se.width, "image width, px");
    sen->add_option("--height", se.height, "image height, px");
    sen->add_option("--sigma", se.so.sigma, "sigma = r / Z0");
    sen->add_option("--position-mm", se.so.pos_mm, "stage position error, +- mm per axis (uniform)");
    sen->add_option("--radius-tol-mm", se.so.radius_tol_mm, "sphere radius tolerance, +- mm (uniform)");
    sen->add_option("--k-rel", se.so.k_rel, "1-sigma relative error of fx, fy for the exact model");
    sen->add_option("--k-px", se.so.k_px, "1-sigma error of cx, cy, px, for the exact model");
    sen->add_option("--trials", se.so.trials, "Monte Carlo trials")->check(CLI::Range(10, 100000));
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
    fit->add_option("--principal", fo.principal, "cx,cy of eq. 12 (the principal point)")->required();
    fit->add_option("-o,--out", fo.out, "board parameter file PARAMS.json to write")->required();
    fit->add_option("--base", fo.base, "PARAMS.json whose camera and settings to keep");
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
    ide->add_option("POSITIONS", io.positions, "CSV x_mm,y_mm,z_mm in the stage frame")->required();
    ide->add_option("--camera", io.camera, "camera YAML")->required();
    ide->add_option("--pose", io.pose, "YAML with rvec and tvec: stage to camera")->required();
    ide->add_option("-o,--out", io.out, "output CSV (default stdout)");
    ide->add_flag("--json", io.json_out, "JSON output");
}

} // namespace

void add_sphere_commands(CLI::App &app, Run &run)
{
    auto *sphere = app.add_subcommand("sphere", "sphere targets: detect, simulate, fit-correction, ideal, "
                                                "sensitivity, workflow-demo, render, score, bench, accuracy");
    sphere->require_subcommand(1);
    add_detect(sphere, run);
    add_files(sphere, run);
    add_studies(sphere, run);
    add_correction(sphere, run);
    add_camcal_commands(*sphere, run);
}

} // namespace ballcal::cli
