#pragma once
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
} // namespace ballcal
