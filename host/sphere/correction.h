// Gu 2012's correction workflow (docs/correction.md): the fit of eq. 13 from ideal/measured pairs, and the
// stage positions of a session through a pose into the camera.
#pragma once
#include <array>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sphere/bias.h"

namespace ballcal
{
struct FitCorrectionOpts {
    std::string pairs, out, base;
    std::string
        camera; // CAM.yaml: its K, distortion and size go into PARAMS.json; its (cx, cy) is the principal
    std::string report; // the fit's report (JSON) beside PARAMS.json; empty: none (--json prints it)
    std::vector<double> principal; // cx, cy
    PolyFitLimits limits;
    bool json_out = false;
};
// `sphere fit-correction` as a call: every input read and checked, the robust fit of eq. 13 (Gu 2012)
// about the principal point, the parameter set range-checked as the board will take it. Nothing written.
struct CorrectionFit {
    Params params;                    // PARAMS.json's content: --base's, --camera's, the fitted poly
    PolyFitReport fit;                // residuals, leave-one-out, rejected pairs, warnings
    double u0 = 0, v0 = 0;            // the centre eq. 12 was fitted about
    nlohmann::json report;            // FIT.json's content (--report; --json prints it)
    std::vector<std::string> notices; // for stderr: --principal far from the camera's, each pair left out
};
CorrectionFit fit_correction(const FitCorrectionOpts &opts);
// PARAMS.json (-o) and, with --report, FIT.json.
void write_correction(const CorrectionFit &f, const FitCorrectionOpts &opts);

struct IdealOpts {
    std::string positions, camera, pose, out;
    bool json_out = false;
};
// The stage positions of a CSV (load_session_positions) through a pose file into the camera: per stage
// position, per sphere, the centre in the camera frame (mm) and its ideal image (px, OpenCV's model with
// the camera's distortion). A point less than min_depth_mm in front of the camera is refused by its CSV line.
struct StagePoints {
    std::vector<std::vector<std::array<double, 3>>> camera_mm;
    std::vector<std::vector<std::array<double, 2>>> ideal_px;
    bool grouped = false; // some position has more than one sphere (the position,x_mm,... form)
};
StagePoints project_stage_positions(const std::string &positions, const Camera &cam,
                                    const std::string &pose_file, double min_depth_mm);
// The stage positions of `sphere ideal` and `board session`: CSV position,x_mm,y_mm,z_mm (each sphere's
// centre in the stage frame at each stage position, positions 0, 1, ... in the stage's order) or x_mm,y_mm,
// z_mm (one sphere per position). Exit 3 naming the file and line. lines: each sphere's CSV line.
std::vector<std::vector<std::array<double, 3>>>
load_session_positions(const std::string &path, std::vector<std::vector<int>> *lines = nullptr);
} // namespace ballcal
