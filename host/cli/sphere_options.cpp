// The sphere group's commands as the command line takes them: detect and cameras, the frames with ground
// truth (render, score, bench, accuracy, opencv-baseline), Gu 2012's studies and the correction workflow.
// The camera calibrations, in the same group, register in camcal_options.cpp.
#include "cli/options.h"
#include "sphere/correction.h"
#include "studies/bench.h"
#include "studies/workflow.h"

namespace ballcal::cli
{

namespace
{

// sphere detect
// A table, over 80 lines by design: one statement per option, in --help's order.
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
           "the ellipse, the ellipse centre (+), the sphere centre (x), index and flags")
        ->check(CLI::Validator(
            [](std::string &dir) {
                return dir.empty() ? std::string("an empty directory name: give one, or leave --overlay out")
                                   : std::string();
            },
            "DIR"));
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
    auto &ao = command<AccuracyOpts>(acc, run, cmd_accuracy);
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

} // namespace

void add_sphere_commands(CLI::App *sphere, Run &run)
{
    add_detect(sphere, run);
    add_files(sphere, run);
    add_studies(sphere, run);
    add_correction(sphere, run);
}

} // namespace ballcal::cli
