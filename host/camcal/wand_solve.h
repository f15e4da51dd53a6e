// The wand calibration's internals (camcal/wand_cal.h is its interface), shared by its three files:
// wand_starts.cpp (the start: each camera's f from the bar's length, the names, the poses, each frame's
// bar; and check_wand_start, why a session would not start), wand_bundle.cpp (the bundle adjustment with the
// bar's lengths exact, its residuals, the free triangulation, the Schur-complement covariance, and one
// attempt's robust passes) and wand_cal.cpp (the measurement, the driver calibrate_wand, the axis frame and
// the check frames). Nothing outside camcal/ includes it.
#pragma once
#include <array>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "camcal/outline.h"
#include "camcal/wand_cal.h"

namespace ballcal::wand_detail
{

// A camera's state in the bundle.
struct WandCam {
    double in[4] = {0, 0, 0, 0}, d[4] = {0, 0, 0, 0}, k3 = 0, eb = bundle::kEdgeBlurStart, aa[3] = {0, 0, 0},
           t[3] = {0, 0, 0};
    Camera camera(const WandSession::Cam &cam) const
    {
        Camera m;
        m.width = cam.width;
        m.height = cam.height;
        m.fx = in[0];
        m.fy = in[1];
        m.cx = in[2];
        m.cy = in[3];
        m.dist = {d[0], d[1], d[2], d[3], k3};
        return m;
    }
};

// A start camera: focal length f, principal point at the image's centre, no distortion.
Camera centred_camera(int width, int height, double f);
// Each ball's place along the bar from ball 0 (mm, signed): the bar is straight.
std::vector<double> bar_offsets(const Wand &wand);
// The unit-radius centre of a sphere in a camera (K, distortion): the cone of its undistorted outline,
// the direction over the sine of its half-angle. false when the outline fits no cone.
bool unit_centre(const std::vector<std::array<double, 2>> &edge, const Camera &cam, Eigen::Vector3d &C);
// Names the balls among one camera's spheres of one frame through match_wand (unit centres scaled by each
// ball's radius); ball indices into obs[idx[k]].ball. Returns match_wand's result.
WandMatch name_by_radius(const Wand &wand, const std::vector<Eigen::Vector3d> &unit,
                         const std::vector<bool> &ok);
// Free triangulation of each ball in one frame from the calibrated cameras' centre rays (the cone axes of
// the undistorted outlines); the first length's error, mm (NAN when a ball has fewer than two rays).
double free_length_error(const WandSession &session, const std::vector<WandCam> &cams,
                         const std::vector<WandObs> &obs, const std::vector<size_t> &idx,
                         const std::vector<bool> &use);
// The covariance of the cameras' blocks, the frames' blocks eliminated (Schur complement): J'J over
// [cameras | frames] is [[A, B], [B', D]] with D block-diagonal, one block per frame, so the cameras'
// covariance is (A - B D^-1 B')^-1. Columns scaled to unit norm first, as scaled_covariance does; empty
// when the reduced matrix's reciprocal condition is under 1e-14.
Eigen::MatrixXd schur_covariance(ceres::Problem &prob, const std::vector<double *> &cam_blocks,
                                 const std::vector<std::vector<double *>> &frame_blocks);

// Everything the solve works on, and its passes.
struct WandSolve {
    const WandSession &s;
    const WandCalOptions &opt;
    std::vector<WandObs> obs;
    std::vector<std::vector<size_t>> by_frame;
    std::vector<WandCam> cams;
    std::vector<std::array<double, 3>> pos, dir; // per frame
    std::vector<bool> frame_ok;                  // the frame has a bar pose and is in the solve
    std::vector<bool> use;                       // per observation: in the solve
    std::vector<std::string> obs_why;            // per observation: why it is out, or what changed
    std::vector<double> offs;                    // each ball's place along the bar
    std::vector<std::string> frame_why;

    WandSolve(const WandSession &s_, const WandCalOptions &opts, const std::vector<WandObs> &ob);

    Camera camera(size_t i) const { return cams[i].camera(s.cameras[i]); }

    // Names the balls in each camera's view of each frame by their radii through the current cameras.
    void name_by_radii();

    // The start: each camera's f from the bar's length (the absolute conic's beside it), the principal
    // point at the centre; names; poses through the shared ball sightings (Umeyama, breadth first from
    // camera 0); each frame's bar from the cameras that named all its balls.
    std::string start(bool iac_first);

    // A symmetric bar's ends named alike in every view of a frame: each camera's two centres, carried into
    // the world, are paired with the first camera's (in index order) that saw both, and swapped when the
    // other pairing is nearer.
    void consistent_ends(std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen);

    // A frame's bar from the cameras that named every ball in it: the balls' world centres averaged.
    void init_bar(size_t f, const std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen);

    // Renames each view's spheres by the bar's predicted images: a sphere is the ball whose predicted centre
    // is within its predicted image radius (and 2 px) and whose image radius is within 35 % of it (the
    // nearest such sphere when two claim one ball); a sphere near no ball is a stray. Returns how many names
    // changed.
    int rename_by_projection();
    std::vector<bool> obs_rejected_;
    std::vector<WandCam> start_cams; // the start of each camera
    // stage positions (opt.stage, not in the anchor method): the stage's pose, and which views are used
    const WandStage *stage = nullptr;
    std::vector<std::pair<size_t, std::pair<std::array<double, 3>, std::array<double, 3>>>> stage_dlt;
    double saa[3] = {0, 0, 0}, st[3] = {0, 0, 0};
    std::vector<std::vector<bool>> stage_use;
    long stage_col = -1; // the stage pose's first column in the covariance
    std::vector<std::vector<std::string>> stage_why;
    std::vector<std::string> start_note; // and how it was found
    // the check of the length against the radii: the first length free (ball 1's place along the bar)
    bool free_length = false;
    double length = 0;
    long length_col = -1;
    // the sum of the squared residual distances of everything in the solve, and their count
    std::pair<double, size_t> residual_squares() const;

    std::array<double, 3> ball(size_t f, size_t b) const;

    // One bundle adjustment over the observations in use; `fix_lens` holds the distortion and edge blur (the
    // first stage from a start, which may be 20 % off in f: distortion free there can run away). With `cov`,
    // the cameras' covariance too.
    ceres::Solver::Summary solve(Eigen::MatrixXd *cov, std::vector<std::array<long, 5>> *col,
                                 bool fix_lens = false);

    // A stage view's outline distances through the current solution.
    std::vector<double> stage_dist(size_t i, size_t k) const;

    // Each observation's residuals through the current solution: outline points' distances (centres: the
    // centre's distance).
    std::vector<double> obs_dist(size_t k) const;
};

// One start and its solves: the first solve, names from its projections, then the robust passes (a view
// whose outlines stand out from the others', or a frame whose bar, triangulated freely, is not the wand's
// length, is left out and named, and the solve repeated).
struct Attempt {
    std::unique_ptr<WandSolve> w;
    std::vector<bool> frame_rejected;
    int renamed = 0, nframes0 = 0;
    std::string start;
    double fit_ratio = 0; // the worst camera's outline rms over its spheres' own ellipse fits' (median)
};

Attempt attempt(const WandSession &session, const std::vector<WandObs> &obs, const WandCalOptions &opts,
                bool iac_first);

} // namespace ballcal::wand_detail
