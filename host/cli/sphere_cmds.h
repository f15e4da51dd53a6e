// The sphere tool's file commands, whose bodies live in the CLI (sphere_files.cpp): detect, render,
// score.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "cli/cli.h"

namespace ballcal::cli
{

struct DetectOpts {
    std::vector<std::string> images;
    std::string camera, params, correction, engine = "fixed", polarity = "auto";
    double radius_mm = 0;
    int bits = 0, min_contrast = -1;
    std::string refine = "none";
    bool json_out = false;
};
int cmd_detect(const DetectOpts &o);

struct RenderOpts {
    std::string scene, out, truth;
    int random = 0;
    double radius_mm = 15, z0 = 700, z1 = 1000, fx = 1500, noise = -1, blur = -1, k1 = 0;
    int width = 1392, height = 1040, bits = 0;
    uint64_t seed = 1;
    bool json_out = false;
};
int cmd_render(const RenderOpts &o);

struct ScoreOpts {
    std::string detections, truth;
    double match_px = 3;
    bool json_out = false;
};
// Scores `sphere detect --json` output against a ground-truth file; exit 1 when a trusted sphere
// matched no true one.
int cmd_score(const ScoreOpts &o);

} // namespace ballcal::cli
