// Sphere detection engines: the fixed-point core ("fixed", what the board
// runs) and a double-precision reference of the same algorithms ("float").
// Both share the integer blob and ray-search stages of the core, so their
// differences measure the fixed-point numerics alone.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "ballcal/bc_core.h"
#include "common/camera.h"
#include "common/image_io.h"
#include "common/stats.h"

namespace ballcal
{

// Which measurement a sphere's centre is: the core's outline fit, or the host's photometric refinement.
enum class SpherePath { core, photometric };

// The centre's pull from a lamp's shading: px per unit of the shade harmonic (bc_sphere.shade), 6.5 (4-9
// measured, docs/accuracy.md).
constexpr double kShadePullPx = 6.5;

struct SphereOut {
    double u = 0, v = 0, u_und = 0, v_und = 0;
    double ecx = 0, ecy = 0, ea = 0, eb = 0, eangle = 0;
    double fit_rms = 0;
    int edge_points = 0, rays = 0, arc_deg = 0, contrast = 0;
    bool has_3d = false;
    std::array<double, 3> center_mm{};
    std::array<double, 2> shade{}; // first harmonic of slope / contrast around the outline (bc_sphere.shade)
    double shade_noise = 0;
    double shade_mean = 0; // mean slope / contrast around the outline (bc_sphere.shade_mean)
    // first harmonic of the edge's 80 %-20 % width around the outline, px: the outline at 80 % of the
    // contrast minus the one at 20 % (bc_sphere.level_shift), and the 1 sigma of each term
    std::array<double, 2> level_shift{};
    double level_noise = 0;
    double fit_pred = 0;   // outline RMS the pixel noise and edge slope predict, px (bc_sphere.fit_pred_px)
    // the covariance of (u, v), input pixels^2: c_uu, c_uv, c_vv (has_cov: the centre has one; the core's
    // from its outline fit, bc_center_cov; a refined centre's from its photometric fit)
    bool has_cov = false;
    std::array<double, 3> center_cov{};
    uint32_t flags = 0;
    int polarity = BC_POL_BRIGHT; // the sphere's own (bc_sphere.polarity): a frame can hold both
    // its blob's (bc_blob_info.polarity, .thr): a sphere found as a hole in a panel stands on the panel
    int blob_polarity = 0;
    uint32_t blob_thr = 0;
    SpherePath path = SpherePath::core;
    std::string photo_why; // a refinement tried and not applied: why (a reason of the record)
    // the accepted subpixel outline points, input pixels (detect_float only): what camera
    // calibration from spheres fits to
    std::vector<std::array<double, 2>> edge;
};

struct FrameOut {
    std::vector<SphereOut> spheres;
    uint32_t threshold = 0;
    int polarity = 0;
    bool other_polarity = false; // the other polarity was searched too (bc_result.other_polarity)
    uint32_t blobs = 0;
    uint32_t too_small = 0, too_large = 0, dropped = 0; // blobs not measured (bc_result)
    bool flat = false;                                  // no contrast in the frame: nothing searched
    bool label_overflow = false;
    double noise_dn = 0;  // the frame's pixel noise, 1 sigma, DN at 8-bit scale (bc_result.noise)
    int min_contrast = 0; // the low_contrast limit in force, DN at 8-bit scale (bc_min_contrast)
};

// Why a measured sphere is not trusted: one line per untrusted flag, in words a user can act on
// (min_contrast is the limit in force, DN at 8-bit scale).
// With the fixed engine's parameters (cam: null for the float engine), a centre refused because the
// outline reaches beyond the core's field (|x|, |y| <= 1.5 on the normalised plane) says so.
std::vector<std::string> flag_reasons(const SphereOut &sphere, int min_contrast,
                                      const bc_params *fixed = nullptr);

std::vector<std::string> flag_names(uint32_t flags);

// Runs the fixed-point core. `ws` is reused between calls.
FrameOut detect_fixed(const Image &img, const bc_params &params, bc_workspace &ws);
// The same on a frame in the caller's memory (any stride; no copy).
FrameOut detect_fixed(const bc_frame &frame, const bc_params &params, bc_workspace &ws);
// Runs the double-precision reference; `cam` and `poly` are the double
// values behind `p` (use from_fixed(p) to get exactly what the board has).
FrameOut detect_float(const Image &img, const bc_params &params, const Params &dp, bc_workspace &ws);

// Double-precision building blocks (also used by tests).
struct EllipseD {
    double cx, cy, a, b, angle_deg;
};
bool fit_ellipse_d(const std::vector<double> &x, const std::vector<double> &y, const std::vector<char> &use,
                   EllipseD &e, double &rms, std::vector<double> &resid);
bool cone_fit_d(const std::vector<double> &xn, const std::vector<double> &yn, double &xc, double &yc,
                double &sin_alpha, std::array<double, 3> &dir);
void poly_correct_d(const Poly &p, double ud, double vd, double &u, double &v);
// The core's bc_center_cov in double: the covariance of a centre (cx, cy) fitted to the points in use, with
// one point's normal scatter sigma px, over 5 parameters (free_shape: the ellipse) or 3 (the cone). False
// when the geometry determines no centre.
bool center_cov_d(const std::vector<double> &x, const std::vector<double> &y, const std::vector<char> &use,
                  double cx, double cy, bool free_shape, double sigma, std::array<double, 3> &cov);
// The larger eigenvalue's square root of a covariance c_uu, c_uv, c_vv: the 1 sigma along the worst
// direction.
double cov_sigma_max(const std::array<double, 3> &c);

} // namespace ballcal
