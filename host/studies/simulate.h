#pragma once
#include <cstdint>
#include <string>

#include "common/camera.h"

namespace ballcal
{
struct SimulateOpts {
    Camera camera;
    double sigma_min = 0.005, sigma_max = 0.02;
    int grid = 41;
    std::string out = "build/simulate";
    bool json_out = false;
};
int cmd_simulate(const SimulateOpts &o);
} // namespace ballcal

namespace ballcal
{
struct SensitivityOpts {
    Camera camera;
    double sigma = 0.02, pos_mm = 0.1, radius_tol_mm = 0.05, k_rel = 0.001, k_px = 0.5;
    int trials = 300;
    uint64_t seed = 1;
    std::string out = "build/sensitivity";
    bool json_out = false;
};
int cmd_sensitivity(const SensitivityOpts &o);
} // namespace ballcal
