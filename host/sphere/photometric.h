// Photometric refinement of a sphere's centre (host, double precision).
//
// The core locates the outline by a step-edge estimator. On a lit sphere the inside of the edge
// is not a plateau: a Lambertian limb rises like sqrt(depth) from the outline, and its slope
// and the step at the outline change around the sphere with the light's direction, which pulls
// the outline towards the dark side. This module fits the pixels of a band around the outline
// with a model of what the camera sees there:
//
//   pixel = B(p) + integral_0^inf g_sigma(delta(p) - s) * (I(s) - B(p)) ds
//
// - the sphere: its centre direction w and tangent-cone half-angle alpha (through K and the lens
//   model: exact, as the core's cone fit); delta(p) is the pixel's depth inside the outline along
//   the outline's normal, px;
// - I(s): a shaded sphere, I = A + max(0, l . n) + sum_k q_k Y_k(n) at the surface point seen s px
//   inside the outline (n its unit normal, l = albedo x the light direction, A the ambient level; Y_k
//   the five order-2 harmonics, nx ny, ny nz, nx nz, nx^2 - ny^2, 3 nz^2 - 1, which with A and l span
//   what any set of distant lamps makes of a Lambertian sphere to about 2 %: several lamps, a ring);
// - B(p): the background, a plane (b0 + bx x + by y) over the band (vignetting, gradients);
// - g_sigma: the edge spread (optics and pixel), a Gaussian of sigma px fitted per sphere.
//
// 11 parameters with q = 0, Levenberg-Marquardt on the model's analytic derivatives (Huber loss),
// started from the core's result; then all 16 from there, whose move of the centre is a part of the
// stated 1 sigma (the centre stays the 11-parameter fit's). Angular sectors whose residual is far above the
// rest (a stem, a neighbour) are dropped and the fit repeated. The self-check's noise is the background's,
// measured outside every blob beyond the band. See docs/accuracy.md, "Shading".
#pragma once
#include <array>
#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "common/camera.h"
#include "sphere/engine.h"
#include "common/image_io.h"

namespace ballcal
{

struct PhotoFit {
    bool ok = false;
    double u = 0, v = 0, u_und = 0, v_und = 0; // refined centre's image, px
    double sin_alpha = 0;                      // tangent-cone half-angle
    double sigma_px = 0;                       // fitted edge spread, px
    std::array<double, 3> light{};             // albedo x light direction, camera frame, DN
    bool unlit = false;                        // fitted without a lit term (light 0: a flat disc)
    double ambient = 0, background = 0;        // DN at the band's centre
    double rms_dn = 0, noise_dn = 0;           // residual RMS and the background's noise, DN
    double worst_sector_rms_dn = 0;            // the worst 10-degree sector's residual RMS, DN
    std::array<double, 3> center_cov{};        // the centre's covariance c_uu, c_uv, c_vv, input px^2
    double center_sigma_px = 0;                // sqrt of its larger eigenvalue, px
    std::string why;                           // ok = false: why the fit failed
    int pixels = 0, sectors_dropped = 0, iterations = 0;
    int arc_deg = 0;     // 10-degree sectors of the band the final fit used, degrees
    double shift_px = 0; // distance from the starting centre, px
    // the lighting model's own error, 1 sigma, px: kModelShare of the move it makes (shift_px), a floor of
    // 0.004 px and the order-2 terms' move (quad_move_px) in quadrature, in each axis;
    // apply_photometric adds it to center_cov (the bounds judge the fit's own)
    double model_sigma_px = 0;
    // the same fit with the shading's order-2 harmonic terms free (quad_ok: it converged): the chi-square by
    // which they lower the residual, their coefficients (DN), and how far they move the centre (px, a
    // part of model_sigma_px)
    bool quad_ok = false;
    double quad_chi2 = 0, quad_move_px = 0;
    std::array<double, 5> quad{};
};

// Refines s (from either engine, exact correction: needs the camera) on the frame's pixels.
// ws is the workspace the frame was detected with (its thresholds, local ones included): band
// sectors whose outside is foreground are left out. Returns ok = false when the band is too small
// or the fit fails.
PhotoFit refine_photometric(const Image &img, const Camera &cam, const SphereOut &sphere,
                            const bc_workspace &ws);
// Whether a fit explains the pixels: its residual RMS within 1.25 x the background's noise + 1 % of the
// edge's contrast + 0.5 DN, and no 10-degree sector at twice that. why: the reason when not.
bool photometric_explains(const PhotoFit &fit, std::string *why);
// The largest 1 sigma (px, the worse axis) of a centre the host stands behind, for a sphere of this radius
// (px, the outline's semi-minor axis): 0.1 px, and 1 % of the radius.
double max_trusted_sigma_px(double radius_px);
// Puts a fit that explains the pixels, with a 1 sigma within max_trusted_sigma_px and a move within 1 px,
// into s (u, v, u_und, v_und, the 3D centre, center_cov, path photometric) and clears BC_FLAG_SHADED,
// BC_FLAG_MODEL_MISMATCH, BC_FLAG_POOR_FIT and BC_FLAG_IMPRECISE; no geometry flag changes. A fit
// that failed or does not explain the pixels leaves s's centre and flags as they are and says why in
// s.photo_why. Returns whether the fit was applied.
bool apply_photometric(const PhotoFit &fit, const Camera &cam, double radius_mm, SphereOut &sphere);
nlohmann::json photometric_json(const PhotoFit &fit);
// For tests: the model's analytic derivatives against central differences at n random parameter sets and
// band pixels (half of them with the order-2 terms free); the worst relative error.
double photometric_derivative_check(int n, uint64_t seed);

} // namespace ballcal
