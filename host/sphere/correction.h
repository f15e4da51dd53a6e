#pragma once
#include <array>
#include <string>
#include <vector>

#include "sphere/bias.h"

namespace ballcal
{
struct FitCorrectionOpts {
    std::string pairs, out, base;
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
// The stage positions of `sphere ideal` and `board session`: CSV position,x_mm,y_mm,z_mm (each sphere's
// centre in the stage frame at each stage position, positions 0, 1, ... in the stage's order) or x_mm,y_mm,
// z_mm (one sphere per position). Exit 3 naming the file and line. lines: each sphere's CSV line.
std::vector<std::vector<std::array<double, 3>>>
load_session_positions(const std::string &path, std::vector<std::vector<int>> *lines = nullptr);
} // namespace ballcal
