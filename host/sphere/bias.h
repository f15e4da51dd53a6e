// The sphere-centre bias (Gu et al. 2012) and its corrections:
// the exact conic of a sphere's image (docs/geometry.md §1), Gu 2012's
// quadratic model (eq. 12-13 with Table 1's signs), its least-squares fit
// with diagnostics, and the stage-to-image ideal points.
#pragma once
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "common/camera.h"

namespace ballcal
{

// Sphere of radius r at camera-frame centre c (mm): the image of its centre
// (undistorted pixels) and the centre of its image ellipse.
struct SphereImage {
    double u, v;   // K c / c_z
    double eu, ev; // ellipse centre
    double a, b;   // semi-axes, px
};
SphereImage sphere_image(const Camera &K, const std::array<double, 3> &c, double r);
// The sphere whose centre images at (u, v) at distance Z0 with sigma = r / Z0.
std::array<double, 3> sphere_at(const Camera &K, double u, double v, double Z0);

struct Pair {
    double u_ideal, v_ideal, u_meas, v_meas;
    int line = 0; // in PAIRS.csv, for messages (0: not from a file)
};
// PAIRS.csv: header u_ideal,v_ideal,u_measured,v_measured. Throws naming the
// file, line and problem.
std::vector<Pair> load_pairs_csv(const std::string &path);
std::vector<Pair> parse_pairs_csv(const std::string &text, const std::string &name);

struct PolyFitReport {
    Poly poly;
    double rms_u = 0, rms_v = 0, worst_u = 0, worst_v = 0; // residuals of the fit, px
    double loo_rms = 0, loo_worst = 0;                     // leave-one-out prediction error, px
    double condition = 0;                                  // of the scaled design matrix
    int rank = 0, points = 0;
    std::vector<std::string> warnings;
    // Pairs the robust fit left out, each with why (docs/correction.md, "What fit-correction refuses")
    struct Rejected {
        int line;
        double error_px;
        std::string why;
    };
    std::vector<Rejected> rejected;
};
// The robust fit's bounds: an offset |measured - ideal| over max_offset_px is not a sphere-centre bias; a
// pair that a least-median-of-squares fit, or the others' leave-one-out fit, puts over 0.1 px and 8 robust
// sigmas off is left out; leaving
// out more than max_rejected_share of the pairs is refused.
// robust = false is Gu 2012's plain least squares on every pair, with no gate: the studies of the method
// (sphere simulate, sphere sensitivity) measure how that fit behaves, so they must not leave pairs out.
struct PolyFitLimits {
    double max_offset_px = 50, max_rejected_share = 0.2;
    double max_loo_rms_px = 0.25; // a fit that predicts its own pairs worse than this is refused
    bool robust = true;
    static PolyFitLimits plain()
    {
        PolyFitLimits l;
        l.robust = false;
        l.max_loo_rms_px = INFINITY;
        return l;
    }
};
// Least squares on eq. 13 with all four quadrants folded by Table 1's signs,
// solved by a column-pivoting QR on columns scaled to unit norm, robustly
// (the pairs that disagree are left out and named). Throws on fewer than 6
// points, a rank-deficient system, or more pairs left out than the limit.
// The pairs in the frame the core applies eq. 12 in when it has a camera: undistorted pixels (ideal and
// measured both undistorted through the camera; the principal point stays (cx, cy)).
std::vector<Pair> undistort_pairs(const std::vector<Pair> &pairs, const Camera &cam);
// Refuses (naming `name`) pairs whose measured centres lie nearer the principal point (u0, v0) than their
// ideal points in most pairs: the true centre images lie nearer (docs/geometry.md §1), so the columns are
// swapped. Pairs whose offset is under 0.02 px say nothing and are not counted.
void check_pair_roles(const std::vector<Pair> &pairs, double u0, double v0, const std::string &name);
PolyFitReport fit_poly(const std::vector<Pair> &pairs, double u0, double v0, const PolyFitLimits &lim = {});

} // namespace ballcal
