// `sphere wand-simulate`: a wand (a rigid bar of two balls of different radii at a known centre-to-centre
// length) waved by hand through the volume of the rig renderer's cameras, with ground truth: the input of
// a wand calibration (issue 19), and its check.
#pragma once
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "camcal/wand_cal.h"
#include "studies/rig_sim.h"

namespace ballcal
{

struct WandSimSpec {
    RigSimSpec rig;                 // cameras, image size, f, k1, separation, distance, noise, blur, seed
    int frames = 200, heldout = 20; // synchronised frames, and further ones rendered as check frames
    double radius_a_mm = 10, radius_b_mm = 14, length_mm = 250, length_sigma_mm = 0.002;
};

// The session's cameras (the rig renderer's) and the bar's poses along the hand's path that every camera sees
// with both balls whole and apart: frames, then held-out ones. Throws UsageError for a spec out of range.
struct WandLayout {
    std::vector<SimCam> cams;
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> poses; // ball A, ball B (stage frame, mm)
};
WandLayout wand_layout(const WandSimSpec &spec);
// Camera c's scene of one pose, its noise drawn from `seed`.
bcr_scene wand_scene(const WandSimSpec &spec, const SimCam &cam,
                     const std::pair<Eigen::Vector3d, Eigen::Vector3d> &p, uint64_t seed);

// Writes DIR/wand.json (the bar and the synchronised frames, per camera), DIR/camK/fNNNN.pgm,
// DIR/truth.json (every camera's K, distortion and pose; every frame's ball centres and their images)
// and DIR/camK.truth.yaml (the true cameras as OpenCV YAML, for checks). Returns a summary.
nlohmann::json simulate_wand(const WandSimSpec &spec, const std::string &dir, bool progress);

struct WandSimOpts {
    WandSimSpec spec;
    std::string out;
    int trials = 30; // wand-study's noise draws
    bool json_out = false;
};

// Monte Carlo of calibrate-wand's 1 sigma: the session's geometry fixed, `trials` fresh noise draws rendered
// and calibrated (no f given): per parameter (every camera's fx fy cx cy k1, and the pose of every camera
// but the first) the reported 1 sigma (RMS over the trials) against the observed spread. A trial that fails
// is listed, not counted.
struct WandMc {
    struct Row {
        std::string param;
        double predicted = 0, observed = 0;
    };
    std::vector<Row> rows;
    int trials = 0;
    std::vector<std::string> failed;
};
WandMc wand_monte_carlo(const WandSimSpec &spec, int trials, bool progress);

} // namespace ballcal
