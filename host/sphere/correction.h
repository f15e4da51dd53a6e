#pragma once
#include <array>
#include <string>
#include <vector>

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
int cmd_fit_correction(const FitCorrectionOpts &o);

struct IdealOpts {
    std::string positions, camera, pose, out;
    bool json_out = false;
};
int cmd_ideal(const IdealOpts &o);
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
