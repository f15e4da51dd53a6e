// `sphere wand-simulate`: a wand (a rigid bar of two balls of different radii at a known centre-to-centre
// length) waved by hand through the volume of the rig renderer's cameras, with ground truth: the input of
// a wand calibration (issue 19), and its check.
#pragma once
#include <string>

#include <nlohmann/json.hpp>

#include "studies/rig_sim.h"

namespace ballcal
{

struct WandSimSpec {
    RigSimSpec rig;                 // cameras, image size, f, k1, separation, distance, noise, blur, seed
    int frames = 200, heldout = 20; // synchronised frames, and further ones rendered as check frames
    double radius_a_mm = 10, radius_b_mm = 14, length_mm = 250, length_sigma_mm = 0.002;
};

// Writes DIR/wand.json (the bar and the synchronised frames, per camera), DIR/camK/fNNNN.pgm,
// DIR/truth.json (every camera's K, distortion and pose; every frame's ball centres and their images)
// and DIR/camK.truth.yaml (the true cameras as OpenCV YAML, for checks). Returns a summary.
nlohmann::json simulate_wand(const WandSimSpec &s, const std::string &dir, bool progress);

struct WandSimOpts {
    WandSimSpec spec;
    std::string out;
    bool json_out = false;
};
int cmd_wand_simulate(const WandSimOpts &o);

} // namespace ballcal
