// Line-scan calibration from a planar stripe pattern moved by a stage (the
// Wang 2014, Wang et al. 2014), done with exact features and a well-posed
// solve (docs/linescan.md, docs/geometry.md §2).
#pragma once
#include <array>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/image_io.h"

namespace ballcal
{

// pattern.json: dark stripes of width w; centre line i from (x_bottom, 0) to (x_top, height), mm.
struct Pattern {
    double height = 0, stripe_width = 0;
    std::vector<std::array<double, 2>> stripes; // {x_bottom, x_top}, left to right
};
struct ScanFrame {
    std::string image; // resolved path
    std::array<double, 3> stage_mm{};
};
struct FrameSet {
    std::string path;
    Pattern pattern;
    std::vector<ScanFrame> frames;
};
// Readers: bounded, every field range-checked; throw std::runtime_error naming the file and the field.
Pattern parse_pattern_json(const std::string &text, const std::string &name);
FrameSet load_frames_json(const std::string &path);
FrameSet parse_frames_json(const std::string &text, const std::string &path);

// One stripe in one frame: both edges by a gradient fit, its centre, and the
// line-to-line scatter of the centre (1 sigma of the mean over the lines).
struct StripeObs {
    double left = 0, right = 0, center = 0, sigma = 0;
    // the centre's precision propagated from each pixel's noise (its line-to-line variance) through the
    // estimator: what the calibration's 1 sigma is built on (0 with a single line)
    double precision = 0;
};
// Finds the dark stripes of a W x L frame (L lines of the same scene, averaged).
// Throws naming `name` when the count differs from `expected` (0 = any).
std::vector<StripeObs> find_stripes(const Image &img, size_t expected, const std::string &name);

// Exact features: each stripe's crossing with the scan line on the pattern,
// from the 1D projectivity between pattern x and image u (cross-ratio
// invariant) fitted on the vertical stripes, and the scan line y = a + b x
// fitted through the diagonal stripes. Returns pattern (x, y) per stripe.
struct ScanLine {
    double a = 0, b = 0;                   // y = a + b x on the pattern, mm
    std::vector<std::array<double, 2>> xy; // per stripe
};
ScanLine exact_features(const Pattern &pattern, const std::vector<StripeObs> &obs);
// Wang 2014's features (eq. 3, Table 1): each diagonal crossing divides the gap
// between its two vertical neighbours in the ratio of the image distances,
// which holds only when the pattern is parallel to the sensor. The scan line
// through the diagonal crossings gives the vertical crossings' y.
ScanLine paper_features(const Pattern &pattern, const std::vector<StripeObs> &obs);

struct LineScanModel {
    int width = 0;
    double f = 0, u0 = 0;
    std::array<double, 9> R{}; // world -> camera, rows
    std::array<double, 3> T{};
    // u = u0 + f [x (1 + k1 x^2 + k2 x^4) + 3 p2 x^2], x = Xc/Zc: OpenCV's radial-tangential model on
    // the line (y = 0). "paper" is Wang 2014's eq. 11 in the same form (k0 = k1, k1 = k2, p = p2).
    std::string distortion = "none"; // none | radial | paper
    double k1 = 0, k2 = 0, p2 = 0;
    // u of a world point (no view-plane check); distance of a point from the view plane, mm
    double project(const std::array<double, 3> &X) const;
    double plane_distance(const std::array<double, 3> &X) const;
};

struct CalibReport {
    LineScanModel model;
    double rms = 0, worst = 0;
    int points = 0, outliers = 0;
    int dlt_rank = 0;                   // rank of Wang 2014's 7-parameter DLT on these points
    std::vector<double> dlt_singular;   // its singular values, largest first
    std::vector<std::string> names;     // parameter names
    std::vector<double> values, sigma;  // sigma from the measured feature noise (sigma_basis)
    std::vector<double> sigma_residual; // the same, scaled by the residual variance instead
    std::string sigma_basis;            // "feature noise" or "residual" (no line-to-line scatter: 1 line)
    double feature_noise_px = 0;        // rms of the stripes' measured precision
    std::vector<std::string> warnings;
    double scan_tilt_deg = 0;            // mean tilt of the scan line on the pattern
    std::vector<double> stripe_sigma_px; // per-stripe precision, mean over frames
    // projection uncertainty across the line: 1 sigma of u (px) of a fixed point of the view plane at
    // the target's mean depth, from the covariance, at u = uncertainty_u[i]
    std::vector<double> uncertainty_u, uncertainty_sigma_px;
    double mean_depth_mm = 0;
    std::vector<double> crossing_u; // the measured u of every crossing the model was fitted on (coverage)
    std::string features;
    int paper_iterations = 0; // --distortion paper: iterations of Wang 2014's Fig. 3 loop
    // Frames the robust solve left out, each with its residual and why (docs/linescan.md, "What it
    // refuses"); the model is the solve without them.
    struct Rejected {
        size_t frame;
        std::string image, why;
        double rms_px;
    };
    std::vector<Rejected> rejected;
};
struct CalibOptions {
    std::string features = "exact";    // exact | paper
    std::string distortion = "radial"; // none | radial | paper
    bool progress = false;
    // The acceptance bounds: a solve that leaves more residual, or has to leave out a larger share of
    // its frames, is refused (exit 3) instead of written.
    double max_rms_px = 0.5, max_rejected_share = 0.2;
    // FRAMES.json's content in memory ("": the file calibrate_linescan is given, which then only names it)
    std::string text;
    const ImageSource *images = nullptr; // the frames in memory by the names FRAMES.json gives (nullptr: files)
};
// The options with these features and distortion, the rest at their defaults.
inline CalibOptions calib_options(const std::string &features, const std::string &distortion)
{
    CalibOptions o;
    o.features = features;
    o.distortion = distortion;
    return o;
}
// Observations already measured: per frame, each stripe's image centre.
struct FrameObs {
    std::vector<StripeObs> stripes;
};
CalibReport calibrate_linescan(const FrameSet &frame_set, const CalibOptions &opts);
CalibReport calibrate_linescan_obs(const FrameSet &frame_set, const std::vector<FrameObs> &obs, int width,
                                   const CalibOptions &opts);
nlohmann::json model_to_json(const CalibReport &report, const FrameSet &frame_set);
LineScanModel model_from_json(const nlohmann::json &j, const std::string &name);

// calibrate as a library call (issue 37): FRAMES.json read, its frames measured and the model solved
// (calibrate_linescan above); its report is what `linescan calibrate --json` prints (the model, the warnings,
// the DLT's rank and singular values, the scan tilt, the stripes' 1 sigma), and with model_path and plot_path
// the model file (written whole) and the uncertainty plot. `linescan calibrate`, the C API and Python make the
// same two calls.
struct LinescanCalibration {
    FrameSet frames;
    CalibReport report;
};
LinescanCalibration calibrate_linescan(const std::string &frames_json, const CalibOptions &opts);
nlohmann::json report_linescan_calibration(const LinescanCalibration &cal, const std::string &model_path,
                                           const std::string &plot_path);
// Each point of a POINTS.json ({"points_mm": [[X, Y, Z], ...]}) projected: u and its distance from the view
// plane, mm. Refuses (naming `name` and the point) a point not in front of the camera.
struct LineProjection {
    std::vector<double> u, plane_distance_mm;
};
LineProjection project_points(const LineScanModel &model, const nlohmann::json &points,
                              const std::string &name);
// A model against ground truth ({f_px, u0, frames: [[{world_mm, u}, ...], ...]}, the POV-Ray truth format):
// f and u0 errors, and the model's projection of the true crossings against their true images.
struct TruthScore {
    double f_error_percent = 0, u0_error_px = 0, rms_px = 0, worst_px = 0;
    int crossings = 0;
};
TruthScore score_linescan(const LineScanModel &model, const nlohmann::json &truth, const std::string &name);

} // namespace ballcal
