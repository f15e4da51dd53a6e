#pragma once
// `ballcal sphere workflow-demo`: Gu 2012's workflow (§4.1) end to end on rendered frames
// (docs/correction.md).
#include <cstddef>
#include <string>

#include "sphere/bias.h"

namespace ballcal
{
struct WorkflowOpts {
    std::string dir = "build/workflow";
    bool json_out = false;
};
// What the demo measured on its test positions, against the ideal points of the known pose.
struct WorkflowReport {
    size_t calibration_positions = 0, test_positions = 0;
    PolyFitReport fit; // the polynomial fitted on the calibration pairs
    double uncorrected_rms_px = 0, poly_rms_px = 0, exact_rms_px = 0; // on the test positions
};
// Writes camera.yaml, pose.yaml, the positions, frames/, pairs.csv, PARAMS.json and summary.json into dir.
WorkflowReport workflow_demo(const std::string &dir);
} // namespace ballcal
