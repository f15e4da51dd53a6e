// Camera models (OpenCV FileStorage YAML) and the board parameter file
// (PARAMS.json, docs/formats.md), with the one shared conversion to the
// core's fixed-point bc_params.
#pragma once
#include <array>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "ballcal/bc_core.h"

namespace ballcal
{

struct Camera {
    int width = 0, height = 0; // 0 = unknown
    double fx = 0, fy = 0, cx = 0, cy = 0;
    std::array<double, 5> dist{}; // k1 k2 p1 p2 k3
};

// Reads camera_matrix, distortion_coefficients (4, 5 or more; only the
// first 5 are used, extra non-zero terms are refused), image_width/height.
Camera load_camera_yaml(const std::string &path);
// The same from the file's text (bounded: the reader refuses files over 1 MiB); name is for messages.
Camera parse_camera_yaml(const std::string &text, const std::string &name);
// A pose, stage (or world) to camera: the Rodrigues vector and the translation, mm.
struct Pose {
    std::array<double, 3> rvec{}, tvec{};
};
// From a FileStorage YAML with rvec and tvec (read through the same checks as a camera file), JSON
// {"rvec": [3], "tvec": [3]}, or calibrate-camera's calibration.json of one camera. Exit 3 naming the
// file otherwise.
Pose load_pose_file(const std::string &path);
// Two cameras and the second's pose in the first's frame (X2 = R X1 + T, R from rvec) as OpenCV's
// stereoCalibrate names them: FileStorage camera1, camera2, image_width, image_height, K1, D1, K2, D2, R (3 x
// 3), T (3 x 1, mm).
void save_stereo_yaml(const std::string &path, const std::string &name1, const Camera &c1,
                      const std::string &name2, const Camera &c2, const std::array<double, 3> &rvec,
                      const std::array<double, 3> &tvec);
// Writes a pose as FileStorage YAML (rvec, tvec: 3 x 1), which load_pose_file reads.
void save_pose_yaml(const std::string &path, const Pose &p);

void save_camera_yaml(const std::string &path, const Camera &cam);

struct Poly {
    double u0 = 0, v0 = 0;
    std::array<double, 6> a{}, b{}; // eq. 12, pixel units (Gu 2012's Table 2 convention)
};

struct Params {
    int version = 1;
    std::string correction = "none"; // none | poly | exact
    // a loaded file's correction (named, or by the rule for a file that names none: poly with a poly block,
    // else exact with a camera, else none); sphere detect --params and board flash both obey it
    bool correction_stated = false;
    std::optional<Poly> poly;
    std::optional<Camera> camera;
    double radius_mm = 0;
    std::string polarity = "auto"; // auto | bright | dark
    int threshold = 0;             // 0 = automatic
    int min_contrast = 0;          // DN at 8-bit scale; 0: automatic (6 sigma of the frame's noise)
    int min_radius_px = BC_MIN_RADIUS_PX, max_radius_px = BC_MAX_RADIUS_PX;
};

// PARAMS.json reader: throws std::runtime_error naming the file and field.
Params parse_params_json(const std::string &text, const std::string &name);
Params load_params_json(const std::string &path);
nlohmann::json params_to_json(const Params &params);

// The one conversion to the board's fixed-point form; throws on values out
// of the Q ranges. from_fixed is its inverse (to within Q resolution).
bc_params to_fixed(const Params &params, const std::string &name = "params");
Params from_fixed(const bc_params &b);
bc_camera camera_to_fixed(const Camera &cam);

} // namespace ballcal
