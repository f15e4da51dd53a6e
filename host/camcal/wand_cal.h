// Wand calibration (issue 19, docs/camcal.md "Wand sessions"): N synchronised cameras and a bar of two or
// three balls of known radii at known centre-to-centre lengths, waved by hand, every pose of the bar
// unknown. Starts with no focal length given, names the balls, and fits every camera's K, distortion and
// pose and every frame's bar pose in one bundle adjustment on the outline points (the exact sphere model),
// the bar's lengths holding as hard constraints.
#pragma once
#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "camcal/camcal.h"
#include "common/image_io.h"
#include "sphere/engine.h"
#include "sphere/wand.h"

namespace ballcal
{

// One sphere one camera saw in one frame: its outline (raw pixels) and ellipse centre.
struct WandObs {
    size_t frame = 0, cam = 0;
    int ball = -1; // the ball it is, -1: not named
    std::vector<std::array<double, 2>> edge;
    double ecx = 0, ecy = 0, radius_px = 0;
    double fit_rms = 0; // its ellipse fit's rms, px: the outline's own noise
};
// Every sphere of one image whose outline a calibration can fit, as observations of (frame, cam), into out.
void measure_wand_image(const Image &img, size_t frame, size_t cam, bc_workspace &ws,
                        std::vector<WandObs> &out);
// Every trusted sphere of every image of `frames` (the double engine, no lens model), in frame order. With
// `seen`, an image whose pixels an earlier measured one holds (a copied file) is refused, naming both. The
// images are read from `images` (nullptr: files).
std::vector<WandObs> measure_wand_frames(const WandSession &session,
                                         const std::vector<WandSession::Frame> &frames, bool progress,
                                         SeenImages *seen = nullptr, const ImageSource *images = nullptr);

// Stage-known positions in the same solve (a mixed rig): RIG.json's spheres, one per image, at positions in
// the stage's frame, whose pose in the world (camera 0's frame) is solved with the rest.
struct WandStage {
    double radius_mm = 0;
    std::vector<std::vector<SphereView>> views; // per WAND.json camera (empty: none)
};

struct WandCalOptions {
    double max_rms_px = 0.5;   // refuse a solve whose outlines are left over this
    bool centres_only = false; // the anchor method: ellipse centres as the centres' images (easyWand's)
    const WandStage *stage = nullptr; // stage-known positions too (ignored by the anchor method)
};

// One camera's view of one frame after the solve.
struct WandView {
    size_t frame = 0, cam = 0;
    std::string image;
    int balls = 0;         // balls named in it
    double rms_px = NAN;   // its outline points' rms distance to the predicted outlines (centres: px)
    bool rejected = false; // left out of the solve
    std::string why;       // why it was left out, or what was corrected
};
// One frame: the bar's length by a free triangulation (each ball from its cameras' centre rays alone).
struct WandFrame {
    int id = 0;
    double length_error_mm = NAN; // of the first length; NAN: a ball seen by fewer than two cameras
    bool rejected = false;
    std::string why;
};

struct WandCalResult {
    std::vector<CamCalResult>
        cams;          // rvec/tvec: camera 0's frame (the world) to camera i; coverage of the balls
    std::string start; // how the starting focal lengths were found
    std::vector<WandView> views;
    std::vector<WandFrame> frames;
    std::vector<std::array<double, 3>> bar_pos; // per frame: ball 0's centre (world, mm; NAN: not solved)
    std::vector<std::array<double, 3>> bar_dir; // per frame: the bar's direction (two or three collinear)
    double scale_sigma_rel = 0;                 // the scale's 1 sigma from the length's stated tolerance
    double length_rms_mm = NAN;                 // free-triangulation length error over the frames used
    int renamed = 0;                            // ball names corrected by the first solve's projections
    // with stage positions: the stage's pose in the world (stage -> camera 0), its 1 sigma (rad, mm), and
    // per camera the stage views used and their rms; the stage views left out, by image, with why
    bool has_stage = false;
    std::array<double, 3> stage_rvec{}, stage_tvec{}, stage_rvec_sigma{}, stage_tvec_sigma{};
    std::vector<int> stage_views;
    std::vector<double> stage_rms;
    std::vector<std::pair<std::string, std::string>> stage_rejected;
    int frames_used = 0;
    // the length against the radii: the first length as the outlines put it with the length free (mm, its
    // 1 sigma); that, the stated sigma_mm and the model's share combined (mm), and how many of them it is
    // from the wand's length; a warning (3 to 5 sigma) for the report and stderr
    double length_free_mm = NAN, length_free_sigma_mm = NAN, length_check_sigma_mm = NAN, length_sigmas = NAN;
    std::string length_warning;
    std::vector<std::string> start_tests; // check_wand_start's figures
};
// The check of the length against the radii (docs/camcal.md, "The length against the radii"): refused
// beyond 5 sigma, warned about beyond 3, the 1 sigma including 0.05 % of the length for the outline
// model's bias on the scale the radii set (measured on 16 renders: -0.001 to +0.105 %, rms 0.046 %).
constexpr double kLengthRefuseSigmas = 5, kLengthWarnSigmas = 3, kLengthModelSigma = 5e-4;

// Before the solve, the likely causes of a session that would not start, tested on each camera's frames
// that show two spheres (the bar's lengths through a camera of focal length f and k1, both searched):
// the wand as given; the length scaled; ball A's or ball B's radius scaled; f_guess (the search unbounded);
// and each camera's balls against camera 0's a few frames on (one out of step). `cause` names the one the
// data points at (docs/camcal.md, "When a session does not start"), empty when none; `tests` the figures.
struct WandStartCheck {
    std::string cause;
    std::vector<std::string> tests;
};
WandStartCheck check_wand_start(const WandSession &session, const std::vector<WandObs> &obs);

// The calibration. Throws (exit 3, naming WAND.json or a camera) when the frames do not determine it.
WandCalResult calibrate_wand(const WandSession &session, const std::vector<WandObs> &obs,
                             const WandCalOptions &opts);

// The world point of each ball in each frame, for the check frames: from the calibrated cameras, each ball
// triangulated freely from its centre rays; frame lengths and their errors against the wand's.
std::vector<WandFrame> check_wand_frames(const WandSession &session, const WandCalResult &result,
                                         const std::vector<WandObs> &obs, size_t nframes);

// An axis frame, as OpenLPT offers: the bar laid on the floor twice. In frame f1 ball A is the origin and
// ball B on +x; in frame f2 ball A lies on the floor (the xy plane) on the +y side; z = x cross y. R, origin:
// X_axis = R (X_world - origin); each camera's pose from the axis frame (rvec, tvec). Throws naming a frame
// the solve did not use, or two frames whose balls are in line.
struct WandAxis {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    std::vector<std::array<double, 3>> rvec, tvec; // per camera: axis frame -> camera
};
WandAxis wand_axis(const WandSession &session, const WandCalResult &result, int frame1, int frame2);

// Ball b's centre in each frame of the solve, world (camera 0) frame, mm.
std::array<double, 3> wand_ball(const WandSession &session, const WandCalResult &result, size_t frame,
                                size_t ball);

} // namespace ballcal
