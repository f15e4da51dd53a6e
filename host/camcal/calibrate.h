// The camera calibrations as library calls (issue 37): each takes its input file and options, measures,
// solves and scores against a truth, and returns a result object; its report (calibrate_report.cpp) turns
// that into calibration.json's content and, with an output folder, writes the files. `ballcal sphere
// calibrate-camera` and `calibrate-wand` are one call of each and their printing (cli/camcal_cmds.cpp);
// libballcal (host/api) and the Python module make the same two calls, so their JSON is the CLI's byte for
// byte. Every refusal throws as the lower layers do (input_error: exit 3, naming the file and what is wrong).
#pragma once
#include <array>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "camcal/camcal.h"
#include "camcal/wand_cal.h"
#include "common/output.h"
#include "sphere/wand.h"

namespace ballcal
{

// A truth file's [x, y, z] (rvec, tvec, centre_mm: read after the truth's own checks), as numbers.
std::array<double, 3> json_vec3(const nlohmann::json &v);

// ---- calibrate-camera: cameras from spheres at stage positions (docs/camcal.md) ------------------------

struct CameraCalibrationOptions {
    std::string rig;          // RIG.json; with `text`, the name its messages and the report give it
    std::string text;         // RIG.json's content in memory ("": read the file `rig`)
    const ImageSource *images = nullptr; // the frames in memory by the names RIG.json gives (nullptr: files)
    std::string truth;        // rig-simulate's truth.json to score against ("": none)
    bool opencv = false;      // with a truth: OpenCV's calibrateCamera on the ellipse centres beside it
    double max_rms_px = 0.5;  // a camera whose outlines are left at more is refused
    bool progress = false;    // a line on stderr per camera while its frames are measured
};

struct CameraCalibration {
    CameraCalibrationOptions options;
    Rig rig;
    nlohmann::json truth;                          // null without one
    bool positions_known = true;                   // stage-known (each camera alone) or unknown (together)
    std::vector<std::vector<SphereView>> views;    // per camera, every image measured
    std::vector<CamCalResult> cams;                // per camera
};

// Measures every camera of RIG.json and calibrates: known positions each camera on its own, unknown ones all
// together (the scale from the radius). Refuses a camera left over max_rms_px.
CameraCalibration calibrate_camera(const CameraCalibrationOptions &opts);

// calibration.json's content: per camera K, distortion, pose, 1 sigma, coverage, worst images, warnings and
// the score against the truth; each pair's relative pose. With `out` on, writes every file into it first
// (<camera>.yaml, .pose.yaml, _views.csv, _residuals.png, _uncertainty.png, <cam0>-<camK>.stereo.yaml,
// calibration.json) and commits the folder; the JSON names them.
nlohmann::json report_camera_calibration(const CameraCalibration &cal, OutDir &out);

// ---- calibrate-wand: a rig from a wand waved by hand (docs/camcal.md, "Wand sessions") ------------------

struct WandCalibrationOptions {
    std::string wand;         // WAND.json; with `text`, the name its messages give it
    std::string text;         // WAND.json's content in memory ("": read the file `wand`)
    const ImageSource *images = nullptr; // the frames in memory by the names WAND.json gives (nullptr: files)
    std::string truth;        // wand-simulate's truth.json ("": none)
    std::string stage;        // RIG.json of stage-known positions in the same solve (a mixed rig; "": none)
    std::vector<int> axis;    // two frame ids: the axis frame (wand_axis), or empty
    std::string axis_name = "--axis"; // what its refusals call it (the C API and Python: "axis")
    bool centres = false;     // the anchor method (ellipse centres) beside it, on the same frames
    double max_rms_px = 0.5;
    bool progress = false;    // the measuring's progress line on stderr
};

struct WandCalibration {
    WandCalibrationOptions options;
    WandSession session;
    nlohmann::json truth;                 // null without one
    WandStage stage;                      // the mixed rig's stage spheres (radius 0: none)
    WandCalResult result;
    WandAxis axis;                        // when options.axis names two frames
    std::vector<WandFrame> check_frames;  // the bar measured in the frames the solve did not see
    nlohmann::json scores;                // per camera, against the truth (null without one)
    bool centres_run = false;             // options.centres: the anchor method was tried
    WandCalResult centres;                // its result, when centres_error is empty
    std::string centres_error;            // why the anchor method failed
    nlohmann::json centres_scores;        // its scores against the truth (null without one)
};

// Checks --axis against WAND.json's frames and the stage rig's cameras against WAND.json's before anything
// is measured; measures every image (check frames and the stage's too: one picture under two names is
// refused), calibrates, and computes everything the report holds (the axis frame, the check frames, the
// scores, the anchor method).
WandCalibration calibrate_wand(const WandCalibrationOptions &opts);

// calibration.json's content (docs/formats.md); with `out` on, writes <camera>.yaml, .pose.yaml, the plots,
// the stereo pairs, the axis poses, views.csv, frames.csv and calibration.json, and commits the folder.
nlohmann::json report_wand_calibration(const WandCalibration &cal, OutDir &out);

} // namespace ballcal
