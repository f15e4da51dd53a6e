// The project's own line-scan renderer (`ballcal linescan simulate`) and the
// studies built on it: Monte Carlo validation of the reported 1 sigma, the
// Wang 2014's features against the exact ones as the pattern tilts, and Wang 2014's
// non-parallelism analysis (eq. 20-24) against direct projection.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/image_io.h"
#include "linescan/linescan.h"

namespace ballcal
{

struct LineSimSpec {
    int width = 2048, lines = 16, bits = 8;
    double f = 4500, u0 = 1010;
    // camera rotation, deg: R = Rz(rz) Ry(ry) Rx(rx), world -> camera; ry tilts the pattern against the
    // sensor line (Wang 2014's theta), rz tilts the scan line on the pattern
    std::array<double, 3> rot_deg = {1.0, -0.5, 0.7};
    std::array<double, 3> T_mm = {-100, -45, 1100};
    double k1 = 0, k2 = 0, p2 = 0; // the LineScanModel distortion (radial k1, k2; p2 as Wang 2014's p)
    double noise_dn = 1, blur_px = 0.6;
    double light_dn = 200, dark_dn = 40; // at the line's centre (8 bit); scaled by 256 for 16 bit
    double vignetting = 0.3;             // relative fall-off at the line's ends (cos^4-like)
    uint64_t seed = 1;
    Pattern pattern;                              // empty: the default 21-stripe |/|/ pattern, 200 x 100 mm
    std::vector<std::array<double, 3>> stages_mm; // empty: the default 3 x 3 x 3 grid
    void fill_defaults();
    // k1 such that distortion moves the line's farther end by `px` (k2 = p2 = 0)
    void set_end_distortion(double px);
    // a new rotation, with T changed so that the target's centre stays where the camera imaged it
    void rotate_about_target(const std::array<double, 3> &rot);
    LineScanModel model() const;
};

struct SimCrossing {
    std::array<double, 3> world_mm;
    double u, pattern_y;
};
struct SimFrame {
    Image image;
    std::vector<SimCrossing> truth; // per stripe, left to right
};

// Renders one frame: for each stripe, both edges' exact images (edge line cut
// by the view plane, projected, distorted), integrated over each pixel with a
// Gaussian blur in closed form; illumination fall-off, per-line Gaussian
// noise, quantisation. Throws if a stripe leaves the pattern or the line.
SimFrame render_linescan_frame(const LineSimSpec &spec, const std::array<double, 3> &stage, uint64_t seed);

// Writes frames fNNN.pgm, frames.json, pattern.json and truth.json (the
// POV-Ray truth format plus the spec) to dir.
nlohmann::json write_linescan_sim(const LineSimSpec &spec, const std::string &dir, bool progress);
// Renders in memory and measures the stripes: what calibrate_linescan_obs takes.
struct SimSet {
    FrameSet fs;
    std::vector<FrameObs> obs;
    nlohmann::json truth;
};
SimSet simulate_obs(const LineSimSpec &spec, uint64_t seed);

struct LineSimOpts {
    LineSimSpec spec;
    std::string dir;
    bool json_out = false;
};
struct LineStudyOpts {
    std::string which; // montecarlo | tilt | parallelism
    int trials = 100;
    std::string plot;
    bool json_out = false;
};
// `linescan study WHICH`: montecarlo (trials noise draws), tilt (trials / 20 per tilt) or parallelism
// (Wang 2014's eq. 20-24); a table on stdout unless quiet, PNG plots when `plot` is set; the figures.
nlohmann::json linescan_study(const std::string &which, int trials, const std::string &plot, bool quiet);

struct McResult {
    std::vector<std::string> names;
    std::vector<double> predicted, observed;      // mean reported 1 sigma; spread of the estimates
    std::vector<double> bias;                     // mean estimate - truth (f, u0 only; others NaN)
    double proj_predicted = 0, proj_observed = 0; // at the line's centre, px
    int trials = 0;
};
// Wang 2014's eq. 20, 23, 24 and 22 against direct projection (z0 1100 mm, features at +-100 mm); prints
// a table unless quiet, writes PNG plots if `plot` is set.
nlohmann::json linescan_parallelism(const std::string &plot, bool quiet);
McResult linescan_monte_carlo(const LineSimSpec &spec, int trials, const std::string &distortion,
                              bool progress);

} // namespace ballcal
