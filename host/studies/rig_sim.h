// The rig renderer and the calibrate-camera Monte Carlo (docs/camcal.md): studies on the camera
// calibration from spheres, with ground truth.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "bc_render.h"

#include "camcal/camcal.h"

namespace ballcal
{

// The rig renderer: N cameras at `sep_deg` apart on a circle around the stage volume, one sphere per
// frame at `positions` stage positions (plus `heldout` positions for checking), with truth.
struct RigSimSpec {
    int cameras = 1, positions = 36, heldout = 12, width = 1392, height = 1040, bits = 8;
    double f = 1200, k1 = -0.2, sep_deg = 60, radius_mm = 12, distance_mm = 800, noise_dn = 2, blur_px = 0.7;
    uint64_t seed = 1;
    bool unknown_positions = false; // write the CSVs without positions
};
nlohmann::json simulate_rig(const RigSimSpec &spec, const std::string &dir, bool progress);

// Camera i of the rig: its intrinsics (f, cx, cy and distortion vary a little from camera to camera) and its
// pose, stage -> camera, on the circle of radius distance_mm about the stage origin, looking at it.
struct SimCam {
    bcr_camera cam;
    Eigen::Matrix3d R; // stage -> camera
    Eigen::Vector3d t;
};
SimCam sim_camera(const RigSimSpec &spec, int i);
// Where a stage point's sphere of radius radius_mm images (u, v), and whether all of it, with the rays'
// margin, is in the frame.
bool sphere_visible(const SimCam &cam, const Eigen::Vector3d &P, double radius_mm, double *u, double *v);
// A camera's truth as truth.json holds it: name, fx, fy, cx, cy, dist, and the pose as rvec and tvec.
nlohmann::json sim_camera_truth(const SimCam &cam, const std::string &name);

// Monte Carlo: camera 0 of the rig rendered once without noise, then `trials` noise draws, each calibrated:
// the reported 1 sigma (RMS over trials) against the observed spread, for K and distortion and for the
// projection of two fixed points (image centre, near a corner).
struct CamMc {
    std::vector<std::string> names;
    std::vector<double> predicted, observed;
    std::array<double, 2> proj_predicted{}, proj_observed{};
    int trials = 0;
};
CamMc camcal_monte_carlo(const RigSimSpec &spec, int trials, bool progress);
struct RigSimOpts {
    RigSimSpec spec;
    std::string out; // rig-simulate's folder
    int trials = 30; // rig-study's noise draws
    bool json_out = false;
};

} // namespace ballcal
