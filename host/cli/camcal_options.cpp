// The sphere group's camera calibrations as the command line takes them: calibrate-camera, rig-simulate,
// rig-study, wand-simulate, calibrate-wand and wand-study (docs/camcal.md).
#include "cli/options.h"
#include "studies/rig_sim.h"
#include "studies/wand_sim.h"

namespace ballcal::cli
{

namespace
{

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

} // namespace

// sphere calibrate-camera, rig-simulate, rig-study: cameras from spheres (docs/camcal.md)
// A table, over 80 lines by design: one statement per option of six commands, in --help's order.
void add_camcal_commands(CLI::App *sphere, Run &run)
{
    auto *ccal = sphere->add_subcommand(
        "calibrate-camera",
        "calibrate cameras from spheres at stage-known positions, or unknown ones (experimental; "
        "docs/camcal.md): DLT start, then a bundle "
        "adjustment of K, distortion and each camera's pose on the outline points; 1 sigma, projection "
        "uncertainty, relative poses");
    auto &cc = command<CalibrateCameraOpts>(ccal, run, cmd_calibrate_camera);
    ccal->add_option("RIG", cc.cal.rig,
                     "RIG.json: {radius_mm, cameras: [{name, positions CSV, width, height}]}")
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

} // namespace ballcal::cli
