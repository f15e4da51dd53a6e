#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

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
// `sphere simulate`: Gu 2012's bias study with the exact conic (Fig. 2-5) and where its polynomial fails,
// CSV, PNG and summary.json in o.out (which must exist). Returns summary.json's content.
nlohmann::json simulate_study(const SimulateOpts &opts);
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
// The Monte Carlo's outcome: each test sphere's corrected-centre error against truth, per trial, and the
// spread of the fitted polynomial's u coefficients a1..a6 over the trials.
struct SensitivityReport {
    std::vector<double> err_poly;    // Gu 2012's polynomial fitted on the perturbed stage points, px
    std::vector<double> err_exact;   // the exact cone model with K known, px
    std::vector<double> err_exact_k; // the exact model with K off by k_rel, k_px (1 sigma), px
    std::array<double, 6> a_mean{}, a_std{};
};
SensitivityReport sensitivity_study(const SensitivityOpts &opts);
// sensitivity_study, then sensitivity.png and sensitivity.json in o.out (which must exist); returns the
// latter's content.
nlohmann::json sensitivity_report(const SensitivityOpts &opts);
} // namespace ballcal
