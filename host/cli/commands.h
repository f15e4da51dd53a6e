// Every command's body, by group (cli/*_cmds.cpp, cli/sphere_files.cpp, cli/sphere_live.cpp), and the
// command line's own option structs. No CLI11 here: the options are registered by cli/*_options.cpp.
// A command whose options are a library call's own takes that call's struct (board/board.h, the studies).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "common/exit_codes.h"
#include "board/board.h"
#include "camcal/calibrate.h"
#include "common/camera.h"
#include "linescan/acquire.h"
#include "linescan/linescan.h"
#include "sphere/correction.h"
#include "sphere/detector.h"
#include "studies/accuracy.h"
#include "studies/bench.h"
#include "studies/linescan_sim.h"
#include "studies/rig_sim.h"
#include "studies/simulate.h"
#include "studies/wand_sim.h"
#include "studies/workflow.h"

namespace ballcal::cli
{
struct DetectOpts {
    DetectSettings s;
    std::vector<std::string> images; // files and directories
    int jobs = 0;                    // 0: the machine's cores
    std::string overlay;             // DIR: a PNG per image of what was measured
    bool json_out = false, quiet = false;
    // live: --device aravis:ID
    std::string device, inject;
    int frames = 100, queue = 8, timeout_ms = 3000;
    double exposure_us = 0, frame_rate_hz = 0;
    std::string pixel_format = "Mono8";
};
// sphere detect: files and directories (sphere_files.cpp), or a live camera (sphere_live.cpp).
int cmd_detect(const DetectOpts &opts);
int cmd_detect_live(const DetectOpts &opts);
// sphere cameras: the Aravis cameras this machine sees (with fake: Aravis's in-process fake too).
struct CamerasOpts {
    bool json_out = false, fake = false;
};
int cmd_list_cameras(const CamerasOpts &opts);

struct RenderOpts {
    std::string scene, out, truth;
    int random = 0;
    double radius_mm = 15, z0 = 700, z1 = 1000, fx = 1500, noise = -1, blur = -1, k1 = 0;
    int width = 1392, height = 1040, bits = 0;
    uint64_t seed = 1;
    bool json_out = false;
};
int cmd_render(const RenderOpts &opts);

struct ScoreOpts {
    std::string detections, truth;
    double match_px = 3;
    bool json_out = false;
};
// Scores `sphere detect --json` output against a ground-truth file; exit 4 (no result) when a trusted
// detection matched no true sphere.
int cmd_score(const ScoreOpts &opts);

struct CalibrateCameraOpts {
    CameraCalibrationOptions cal; // RIG.json, the truth, --compare-opencv, --max-rms-px (camcal/calibrate.h)
    std::string out;              // the output folder
    bool json_out = false;
};
// calibrate-camera: measures every camera of RIG.json, calibrates, writes <camera>.yaml,
// calibration.json and the uncertainty maps, and with --truth scores the result (camcal_cmds.cpp).
int cmd_calibrate_camera(const CalibrateCameraOpts &cmd);

struct CalibrateWandOpts {
    WandCalibrationOptions cal; // WAND.json, the truth, --stage, --axis, --compare-centres, --max-rms-px
    std::string out;            // the output folder
    bool json_out = false;
};
// calibrate-wand: measures every frame of WAND.json, calibrates the rig from the wand (camcal/wand_cal.h),
// writes each camera's YAML and pose, the stereo pairs, calibration.json, views.csv and the plots; with
// --truth scores it, and with --compare-centres the anchor method beside it (camcal_cmds.cpp).
int cmd_calibrate_wand(const CalibrateWandOpts &cmd);

struct LinescanCalibrateOpts {
    std::string frames, out, plot; // FRAMES.json, MODEL.json to write, the uncertainty PNG
    CalibOptions calib;
    bool json_out = false;
};
// linescan calibrate: one call for the solve and one for the report (linescan/linescan.h), then the text
// (linescan_cmds.cpp).
int cmd_linescan_calibrate(const LinescanCalibrateOpts &c);
struct LinescanModelOpts {
    std::string model, points, truth; // MODEL.json; POINTS.json (project); truth.json (score)
    bool json_out = false;
};
// linescan acquire: one frame from an Aravis camera to FRAME.pgm; with --inject, compared with what the
// fake sensor showed (exit 4 when it differs).
struct AcquireCmdOpts {
    AcquireOptions acquire;
    std::string out; // FRAME.pgm
    bool json_out = false;
};
int cmd_linescan_acquire(const AcquireCmdOpts &c);
// linescan project: u and the view-plane distance of each point; linescan score: a model against a truth.
int cmd_linescan_project(const LinescanModelOpts &c);
int cmd_linescan_score(const LinescanModelOpts &c);

// simulate's camera: a YAML file, or a pinhole from --fx --fy --cx --cy --width --height.
struct SimulateCmd {
    SimulateOpts so;
    std::string camera;
    double fx = 3600, fy = 0, cx = -1, cy = -1; // fy 0: fx; cx, cy < 0: the image centre
    int width = 1392, height = 1040;
};
int run_simulate(const SimulateCmd &c);

struct SensitivityCmd {
    SensitivityOpts so;
    double fx = 3600;
    int width = 1392, height = 1040;
};
int run_sensitivity(const SensitivityCmd &c);

// sphere accuracy: the report in a folder it creates (study_cmds.cpp)
int cmd_accuracy(const AccuracyOpts &opts);

// linescan simulate's options that shape the spec after the parse.
struct LineSimCmd {
    LineSimOpts c;
    std::vector<double> rot, T; // --rot-deg, --T-mm (3 each, or empty for the defaults)
    bool aim = false;
    double end_px = 0;
};
int run_linescan_simulate(const LineSimCmd &o);

// board info, stats, read, flash, reset, trigger, stream, session, sim-rig (board_cmds.cpp): each connects
// (sim-rig: reads the scene), makes the board library's calls and prints.
int cmd_board_info(const BoardOpts &opts);
int cmd_board_stats(const BoardOpts &opts);
int cmd_board_read(const BoardOpts &opts);
int cmd_board_flash(const BoardOpts &opts);
int cmd_board_reset(const BoardOpts &opts);
int cmd_board_trigger(const BoardOpts &opts);
int cmd_board_stream(const BoardOpts &opts);
int cmd_board_session(const BoardOpts &opts);
int cmd_board_sim_rig(const BoardOpts &opts);

// sphere fit-correction and ideal (correction_cmds.cpp)
int cmd_fit_correction(const FitCorrectionOpts &opts);
int cmd_ideal(const IdealOpts &opts);

// The studies' other commands (study_cmds.cpp): one call to host/studies/ each, then the text.
int cmd_workflow_demo(const WorkflowOpts &c);
int cmd_bench(const BenchOpts &opts);
int cmd_opencv_baseline(const BaselineOpts &opts);
int cmd_rig_study(const RigSimOpts &c);
int cmd_rig_simulate(const RigSimOpts &c);
int cmd_wand_simulate(const WandSimOpts &opts);
int cmd_wand_study(const WandSimOpts &opts);
int cmd_linescan_simulate(const LineSimOpts &c);
int cmd_linescan_study(const LineStudyOpts &c);

} // namespace ballcal::cli
