// A wand (issue 19): a rigid bar of balls of known radii at known centre-to-centre lengths. Its file,
// WAND.json (format "ballcal-wand", docs/camcal.md "Wand sessions"), and the identity of the balls in one
// calibrated camera's frame: each sphere's 3D centre from its cone and a ball's radius, the assignment of
// balls to spheres whose lengths best match the bar's.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sphere/engine.h"

namespace ballcal
{

struct Wand {
    struct Ball {
        std::string name;
        double radius_mm = 0;
    };
    struct Length {
        size_t a = 0, b = 0; // ball indices
        double mm = 0, sigma_mm = 0;
    };
    std::vector<Ball> balls; // 2 or 3; a three-ball wand's radii distinct
    std::vector<Length> lengths;
    // two balls of one radius: the bar is symmetric, its ends told apart by geometry alone (across cameras)
    bool symmetric() const { return balls.size() == 2 && balls[0].radius_mm == balls[1].radius_mm; }
};

// Reads the "wand" block of WAND.json (the rest, the frames, is the calibration's); throws naming the file
// and the field. Bounded (the shared JSON reader), two balls (of one radius or two) or three of distinct
// radii, each length between two named balls and longer than their radii.
Wand parse_wand(const nlohmann::json &j, const std::string &name);
Wand load_wand(const std::string &path);

// The balls found in one frame. `spheres` were measured with the exact correction for a unit radius
// (center_mm is then the centre's direction over sin of the cone's half-angle: a ball of radius R is at R
// times it). Among the trusted spheres, every assignment of distinct spheres to the balls is scored by the
// RMS of its lengths against the bar's; the best is kept. `ambiguous` when the second best is within 3 times
// the best's error plus 1 mm (then the balls are not told apart by this frame alone).
struct WandMatch {
    bool found = false, ambiguous = false;
    std::vector<int> sphere;       // per ball: its sphere index
    std::vector<double> length_mm; // per wand length: measured
    double rms_error_mm = 0, second_rms_error_mm = 0;
    int candidates = 0; // trusted spheres with a centre
};
WandMatch match_wand(const Wand &wand, const std::vector<SphereOut> &spheres);

// WAND.json as a session: the wand, its cameras, its synchronised frames and, optionally, check frames
// (measured after the solve only: the bar's length in frames the solve did not see). Paths are relative
// to WAND.json.
struct WandSession {
    std::string path;
    Wand wand;
    struct Cam {
        std::string name;
        int width = 0, height = 0;
        double f_guess = 0; // 0: none given
    };
    std::vector<Cam> cameras;
    struct Frame {
        int id = 0;
        std::vector<std::string> images; // per camera; empty: that camera has no image of the frame
    };
    std::vector<Frame> frames, check_frames;
};
// Bounded (the shared JSON reader; at most 8 cameras and 100000 frames); throws naming the file and field.
WandSession parse_wand_session(const std::string &text, const std::string &path);
WandSession load_wand_session(const std::string &path);

} // namespace ballcal
