// Camera calibration from spheres at stage-known positions (issue 8):
// intrinsics, distortion and each camera's pose from the spheres' outline
// points themselves, with the exact sphere model (docs/geometry.md §1), uncertainty, and
// their scores against ground truth (the rig renderer: studies/rig_sim.h).
#pragma once
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/camera.h"
#include "common/image_io.h"

namespace ballcal
{

struct Image;

// RIG.json: {"radius_mm": R, "cameras": [{"name", "positions": "cam0.csv", "width", "height",
// "f_guess"}]}; each CSV has rows image,x_mm,y_mm,z_mm (one sphere per image, stage frame), paths
// relative to RIG.json.
struct RigFrame {
    std::string image;
    std::array<double, 3> pos_mm{}; // NaN when the CSV has no positions (header "image" alone)
};
struct RigCamera {
    std::string name;
    int width = 0, height = 0;
    double f_guess = 0;
    bool positions_known = true; // false: row k of every camera's CSV is the same unknown position
    std::vector<RigFrame> frames;
};
struct Rig {
    std::string path;
    double radius_mm = 0;
    std::vector<RigCamera> cameras;
};
Rig load_rig(const std::string &path);
// A sphere whose outline points a calibration can fit: it has a centre, is whole, fits, and has points.
struct SphereOut;
bool outline_usable(const SphereOut &sphere);
Rig parse_rig(const std::string &text, const std::string &path);
// RIG.json's inline positions: rows [image, x_mm, y_mm, z_mm], or [image] (unknown), images relative to dir.
std::vector<RigFrame> parse_positions_rows(const nlohmann::json &rows, const std::string &name,
                                           const std::string &dir);
std::vector<RigFrame> parse_positions_csv(const std::string &text, const std::string &name,
                                          const std::string &dir);

// One sphere seen by a camera: its stage position, outline points (pixels) and ellipse centre.
struct SphereView {
    std::array<double, 3> pos_mm{};
    std::vector<std::array<double, 2>> edge;
    double ecx = 0, ecy = 0;
    std::string image;
};

// Where a camera saw its spheres, and how well they fit there: the outline rms over a 9 x 7 grid of the
// image (NAN: no point in the cell), each sphere's ellipse centre, and the cells no sphere reached.
struct Coverage {
    static constexpr int nx = 9, ny = 7;
    std::vector<double> rms;
    std::vector<std::array<double, 2>> seen;
    int empty_cells = 0;
    // bins one outline point's residual distance (px) at (u, v) of a w x h image
    void add(double u, double v, double dist, int w, int h);
    // after the points: the rms per cell and the empty cells; a warning (naming `what`: "ball", "sphere")
    // when any cell is empty, kept in `warning` too (the command names the plot when it writes one)
    std::string finish(const std::string &what, const std::string &advice);
    std::string warning;
    std::vector<double> s2_;
    std::vector<int> n_;
};

struct CamCalResult {
    std::string name;
    Camera cam;                                  // K and distortion (k1 k2 p1 p2 k3)
    std::array<double, 3> rvec{}, tvec{};        // stage -> camera (Rodrigues, mm)
    double rms = 0, worst = 0;                   // outline residuals, px
    double edge_blur = 0, edge_blur_sigma = NAN; // px^2: the edge blur's variance (OutlineCost), 1 sigma
    int points = 0, outliers = 0, spheres = 0;
    std::vector<std::string> names;
    std::vector<double> values, sigma;
    std::vector<double> cov; // covariance of `values`, row-major
    std::vector<std::string> warnings;
    // projection uncertainty: 1 sigma (px, RMS of u and v) of a fixed point at the spheres' mean depth,
    // on an nx x ny grid over the image
    int grid_nx = 0, grid_ny = 0;
    std::vector<double> grid_sigma;
    double mean_depth_mm = 0;
    // the initial solve (DLT on ellipse centres; with unknown positions, the absolute conic or f_guess)
    Camera init;
    std::string init_note;
    // images the robust solve left out, with why (known positions)
    std::vector<std::pair<std::string, std::string>> rejected;
    // the images used, each with its outline rms (px), and the coverage
    std::vector<std::pair<std::string, double>> view_rms;
    Coverage coverage;
};
// Calibrates one camera: DLT on the ellipse centres for a start, then a bundle adjustment (Ceres, Huber
// loss) of K, distortion and the pose on the outline points: each point's distance to the predicted
// outline of its sphere. An image whose outline stands out (over 0.5 px rms and 10 times the median
// image's) is left out and named in `rejected`, and the solve repeated, up to a fifth of the images. A
// solve that leaves more than max_rms_px, or more than 10 % of its points outliers, is refused (naming the
// radius the outlines fit when radius_mm is the cause).
CamCalResult calibrate_camera_views(const std::vector<SphereView> &views, double radius_mm, int width,
                                    int height, const std::string &name, double max_rms_px = 0.5);
// 1 sigma (px, RMS of u and v) of the image of a fixed stage point, from the covariance.
double projection_sigma(const CamCalResult &result, const std::array<double, 3> &stage_mm);
// The stage point that images at (u, v) at a depth (camera z, mm), through the calibrated camera.
std::array<double, 3> stage_point_at(const CamCalResult &result, double u, double v, double depth_mm);
// Images measured so far, by their pixels: one picture under two names (a copied file) is one observation,
// and counted twice it would shrink every 1 sigma. add() refuses (exit 3) an image whose pixels are an
// earlier one's, naming both (`what`: where each is listed, e.g. "frame 3, cam1"). Only images that show a
// sphere are registered: two blank frames are alike and add nothing.
class SeenImages
{
  public:
    // `images`: where an earlier image is read again to compare (nullptr: files)
    explicit SeenImages(const ImageSource *images = nullptr) : images_(images) {}
    void add(const Image &img, const std::string &path, const std::string &what);

  private:
    struct Entry {
        std::string path, what;
    };
    const ImageSource *images_;
    std::unordered_multimap<uint64_t, Entry> seen_; // by a hash of the pixels
};
// Measures a camera's frames (the double engine, no lens model: outline points in raw pixels), read from
// `images` (nullptr: files). With `seen`, an image whose pixels another measured image holds is refused,
// naming both.
std::vector<SphereView> measure_rig_camera(const RigCamera &cam, SeenImages *seen = nullptr,
                                           const ImageSource *images = nullptr);

// Unknown positions, known radius: every camera starts from `start` if given, else the absolute conic of
// its outlines (iac_intrinsics; checked against f_guess when RIG.json gives one), else f_guess; each
// sphere's centre from the tangent cone of its outline (direction, and distance from the radius), the
// cameras' relative poses from those centres (Umeyama); then one bundle adjustment of every camera's K,
// distortion and pose (camera 0 is the reference frame) and every sphere's position, on the outline points.
// rvec/tvec of the results map camera 0's frame to each camera.
std::vector<CamCalResult> calibrate_rig_unknown(const std::vector<std::vector<SphereView>> &views,
                                                double radius_mm, const std::vector<RigCamera> &cams,
                                                const std::vector<Camera> *start = nullptr);

// Intrinsics (fx, fy, cx, cy, zero skew, no distortion) from 3 or more sphere outlines alone, through the
// image of the absolute conic (Zhang, Wong and Zhang 2007; Agrawal and Davis 2003): no positions, no
// radius, no starting K. ok false and why say what was missing.
struct IacResult {
    bool ok = false;
    Camera cam;
    int pairs = 0; // sphere pairs whose equations were used
    std::string why;
};
IacResult iac_intrinsics(const std::vector<SphereView> &views, int width, int height);

// OpenCV's calibrateCamera on the same spheres, their ellipse centres taken as the images of the centres
// (what a user would do today), started from the same DLT.
Camera opencv_on_ellipse_centres(const std::vector<SphereView> &views, int width, int height,
                                 const Camera &init, std::array<double, 3> *rvec,
                                 std::array<double, 3> *tvec);

// Scores a calibration against the truth the renderer wrote: f, principal point, held-out centres.
struct CamScore {
    double f_err_pct = 0, fy_err_pct = 0, cx_err = 0, cy_err = 0, heldout_rms = 0, heldout_worst = 0;
    int heldout = 0;
};
CamScore score_camera(const Camera &cam, const std::array<double, 3> &rvec, const std::array<double, 3> &tvec,
                      const nlohmann::json &truth_cam);

// Camera `to`'s pose in camera `from`'s frame (X_to = R X_from + t), and the 1 sigma of its rotation
// angle drawn from both poses' covariances.
struct RelativePose {
    std::array<double, 3> rvec{}, tvec_mm{};
    double rotation_deg = 0, rotation_sigma_deg = NAN;
};
RelativePose relative_pose(const CamCalResult &from, const CamCalResult &to);
// The angle between p's rotation and the one of two true poses (stage to camera rvecs), deg.
double rotation_error_deg(const RelativePose &p, const std::array<double, 3> &rvec_from,
                          const std::array<double, 3> &rvec_to);

// The image of a sphere's centre (stage point P, mm) through a camera and its pose (stage to camera).
std::array<double, 2> project_center(const Camera &cam, const std::array<double, 3> &rvec,
                                     const std::array<double, 3> &tvec, const std::array<double, 3> &P);
// The DLT on the ellipse centres of views at known positions (Hartley-normalised), decomposed by RQ
// into K, R, t: the start of a known-positions calibration; throws naming `name` when degenerate.
Camera dlt_init(const std::vector<SphereView> &v, int width, int height, std::array<double, 3> *rvec,
                std::array<double, 3> *tvec, const std::string &name);

} // namespace ballcal
