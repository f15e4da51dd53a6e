#include "studies/linescan_sim.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <stdexcept>

#include <Eigen/Dense>
#include <unistd.h>

#include "common/plot.h"
#include "common/progress.h"

namespace ballcal
{

using nlohmann::json;

namespace
{

Eigen::Matrix3d rot_zyx(const std::array<double, 3> &deg)
{
    const double k = M_PI / 180;
    return (Eigen::AngleAxisd(deg[2] * k, Eigen::Vector3d::UnitZ()) *
            Eigen::AngleAxisd(deg[1] * k, Eigen::Vector3d::UnitY()) *
            Eigen::AngleAxisd(deg[0] * k, Eigen::Vector3d::UnitX()))
        .toRotationMatrix();
}

// Antiderivative of the pixel kernel K = box(1) * Gaussian(sigma):
// K(t) = Phi((t + 1/2)/s) - Phi((t - 1/2)/s), and the integral of Phi(z/s) is
// s psi(z/s) with psi(z) = z Phi(z) + phi(z).
double kernel_cdf(double t, double s)
{
    if (s < 1e-3) return std::clamp(t + 0.5, 0.0, 1.0);
    auto psi = [](double z) {
        return z * 0.5 * std::erfc(-z / M_SQRT2) + std::exp(-0.5 * z * z) / std::sqrt(2 * M_PI);
    };
    return s * (psi((t + 0.5) / s) - psi((t - 0.5) / s));
}

struct Cut {
    double u, s;           // image position, parameter along the stripe (0 bottom, 1 top)
    Eigen::Vector3d world; // world point
};

// A pattern line P0 + s D (world) cut by the camera's view plane, projected.
Cut cut_line(const LineScanModel &model, const Eigen::Matrix3d &R, const Eigen::Vector3d &T,
             const Eigen::Vector3d &P0, const Eigen::Vector3d &D)
{
    const Eigen::Vector3d c0 = R * P0 + T, cd = R * D;
    if (std::fabs(cd(1)) < 1e-12)
        throw std::runtime_error("simulate: a stripe is parallel to the view plane");
    Cut c;
    c.s = -c0(1) / cd(1);
    c.world = P0 + c.s * D;
    c.u = model.project({c.world(0), c.world(1), c.world(2)});
    return c;
}

} // namespace

void LineSimSpec::fill_defaults()
{
    if (pattern.stripes.empty()) {
        pattern.height = 100;
        pattern.stripe_width = 1;
        for (int i = 0; i <= 20; i++) {
            const double x = 20.0 * (i / 2);
            pattern.stripes.push_back({x, i % 2 ? x + 20 : x});
        }
    }
    if (stages_mm.empty())
        for (double tz : {0.0, -100.0, -200.0})
            for (double ty : {-30.0, -10.0, 10.0})
                for (double tx : {-90.0, 0.0, 90.0}) stages_mm.push_back({tx, ty, tz});
}

void LineSimSpec::set_end_distortion(double px)
{
    const double x = std::max(u0, width - 1 - u0) / f;
    k1 = px / (f * x * x * x);
    k2 = p2 = 0;
}

void LineSimSpec::rotate_about_target(const std::array<double, 3> &rot)
{
    const Eigen::Vector3d C(100, 55, -100); // the default stage grid's crossings, middle depth
    const Eigen::Vector3d Xc = rot_zyx(rot_deg) * C + Eigen::Vector3d(T_mm[0], T_mm[1], T_mm[2]);
    rot_deg = rot;
    const Eigen::Vector3d T = Xc - rot_zyx(rot) * C;
    T_mm = {T(0), T(1), T(2)};
}

LineScanModel LineSimSpec::model() const
{
    LineScanModel m;
    m.width = width;
    m.f = f;
    m.u0 = u0;
    const Eigen::Matrix3d R = rot_zyx(rot_deg);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) m.R[size_t(3 * i + k)] = R(i, k);
    m.T = T_mm;
    m.distortion = p2 != 0 ? "paper" : (k1 != 0 || k2 != 0) ? "radial" : "none";
    m.k1 = k1;
    m.k2 = k2;
    m.p2 = p2;
    return m;
}

SimFrame render_linescan_frame(const LineSimSpec &spec, const std::array<double, 3> &stage, uint64_t seed)
{
    if (spec.width < 16 || spec.width > 65536 || spec.lines < 1 || spec.lines > 4096)
        throw std::runtime_error("simulate: width must be 16..65536 and lines 1..4096");
    if (spec.bits != 8 && spec.bits != 16) throw std::runtime_error("simulate: bits must be 8 or 16");
    const LineScanModel m = spec.model();
    const Eigen::Matrix3d R = rot_zyx(spec.rot_deg);
    const Eigen::Vector3d T(spec.T_mm[0], spec.T_mm[1], spec.T_mm[2]);
    const Pattern &p = spec.pattern;
    const size_t W = size_t(spec.width);
    std::vector<double> cover(W, 0.0);
    SimFrame out;
    for (size_t i = 0; i < p.stripes.size(); i++) {
        const auto &st = p.stripes[i];
        const Eigen::Vector3d P0(st[0] + stage[0], stage[1], stage[2]), D(st[1] - st[0], p.height, 0);
        const Eigen::Vector3d n = Eigen::Vector3d(p.height, -(st[1] - st[0]), 0).normalized();
        const Cut c = cut_line(m, R, T, P0, D);
        if (c.s < 0 || c.s > 1)
            throw std::runtime_error("simulate: stage (" + std::to_string(stage[0]) + ", " +
                                     std::to_string(stage[1]) + ", " + std::to_string(stage[2]) +
                                     "): the view plane misses stripe " + std::to_string(i) +
                                     " (at y = " + std::to_string(c.s * p.height) + " mm of the pattern)");
        double ua = cut_line(m, R, T, P0 - 0.5 * p.stripe_width * n, D).u;
        double ub = cut_line(m, R, T, P0 + 0.5 * p.stripe_width * n, D).u;
        if (ua > ub) std::swap(ua, ub);
        if (ua < 8 || ub > double(W) - 9)
            throw std::runtime_error("simulate: stripe " + std::to_string(i) + " is outside the line (u " +
                                     std::to_string(c.u) + ") at stage (" + std::to_string(stage[0]) + ", " +
                                     std::to_string(stage[1]) + ", " + std::to_string(stage[2]) + ")");
        out.truth.push_back({{c.world(0), c.world(1), c.world(2)}, c.u, c.s * p.height});
        const double reach = 0.5 + 6 * spec.blur_px + 1;
        const long i0 = std::max(0L, long(std::floor(ua - reach))),
                   i1 = std::min(long(W) - 1, long(std::ceil(ub + reach)));
        for (long x = i0; x <= i1; x++)
            cover[size_t(x)] +=
                kernel_cdf(ub - double(x), spec.blur_px) - kernel_cdf(ua - double(x), spec.blur_px);
    }
    const double scale = spec.bits == 16 ? 256.0 : 1.0, maxv = spec.bits == 16 ? 65535.0 : 255.0;
    std::vector<double> clean(W);
    for (size_t x = 0; x < W; x++) {
        const double r = (double(x) - 0.5 * double(W)) / (0.5 * double(W));
        const double illum = (1 - spec.vignetting * r * r) * (1 + 0.05 * r); // fall-off and a slight slope
        clean[x] = scale * illum * (spec.light_dn - (spec.light_dn - spec.dark_dn) * std::min(1.0, cover[x]));
    }
    Image &img = out.image;
    img.width = uint32_t(W);
    img.height = uint32_t(spec.lines);
    img.bits = uint8_t(spec.bits);
    img.data.assign(W * size_t(spec.lines) * (spec.bits == 16 ? 2 : 1), 0);
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    for (size_t y = 0; y < size_t(spec.lines); y++)
        for (size_t x = 0; x < W; x++) {
            const double v = std::clamp(std::round(clean[x] + spec.noise_dn * g(rng)), 0.0, maxv);
            if (spec.bits == 8)
                img.data[y * W + x] = uint8_t(v);
            else {
                const uint16_t q = uint16_t(v);
                std::memcpy(&img.data[(y * W + x) * 2], &q, 2);
            }
        }
    return out;
}

namespace
{

json truth_json(const LineSimSpec &spec, const std::vector<SimFrame> &frames)
{
    const LineScanModel m = spec.model();
    json fr = json::array();
    for (const auto &f : frames) {
        json c = json::array();
        for (const auto &t : f.truth)
            c.push_back({{"world_mm", t.world_mm}, {"u", t.u}, {"pattern_y", t.pattern_y}});
        fr.push_back(c);
    }
    return {{"f_px", spec.f},
            {"u0", spec.u0},
            {"R", {{m.R[0], m.R[1], m.R[2]}, {m.R[3], m.R[4], m.R[5]}, {m.R[6], m.R[7], m.R[8]}}},
            {"T_mm", spec.T_mm},
            {"k1", spec.k1},
            {"k2", spec.k2},
            {"p2", spec.p2},
            {"spec",
             {{"renderer", "ballcal linescan simulate"},
              {"width", spec.width},
              {"lines", spec.lines},
              {"bits", spec.bits},
              {"rot_deg", spec.rot_deg},
              {"noise_dn", spec.noise_dn},
              {"blur_px", spec.blur_px},
              {"light_dn", spec.light_dn},
              {"dark_dn", spec.dark_dn},
              {"vignetting", spec.vignetting},
              {"seed", spec.seed}}},
            {"frames", fr}};
}

FrameSet frameset_of(const LineSimSpec &spec, const std::string &dir)
{
    FrameSet fs;
    fs.path = dir + "/frames.json";
    fs.pattern = spec.pattern;
    for (size_t i = 0; i < spec.stages_mm.size(); i++) {
        char name[32];
        std::snprintf(name, sizeof name, "f%03zu.pgm", i);
        fs.frames.push_back({dir + "/" + name, spec.stages_mm[i]});
    }
    return fs;
}

} // namespace

SimSet simulate_obs(const LineSimSpec &spec, uint64_t seed)
{
    LineSimSpec s = spec;
    s.fill_defaults();
    SimSet r;
    r.fs = frameset_of(s, "(simulated)");
    std::vector<SimFrame> frames;
    for (size_t i = 0; i < s.stages_mm.size(); i++) {
        frames.push_back(render_linescan_frame(s, s.stages_mm[i], seed * 100003 + i));
        r.obs.push_back({find_stripes(frames.back().image, s.pattern.stripes.size(), r.fs.frames[i].image)});
        frames.back().image.data.clear();
    }
    r.truth = truth_json(s, frames);
    return r;
}

json write_linescan_sim(const LineSimSpec &spec, const std::string &dir, bool progress)
{
    LineSimSpec s = spec;
    s.fill_defaults();
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) throw std::runtime_error(dir + ": cannot create (" + ec.message() + ")");
    const FrameSet fs = frameset_of(s, dir);
    std::vector<SimFrame> frames;
    json fj = json::array();
    Progress pr("linescan simulate: frames", s.stages_mm.size(), progress);
    for (size_t i = 0; i < s.stages_mm.size(); i++) {
        frames.push_back(render_linescan_frame(s, s.stages_mm[i], s.seed * 100003 + i));
        save_pgm(fs.frames[i].image, frames.back().image);
        frames.back().image.data.clear();
        fj.push_back({{"image", std::filesystem::path(fs.frames[i].image).filename().string()},
                      {"stage_mm", s.stages_mm[i]}});
        pr.update(i + 1);
    }
    pr.done();
    json stripes = json::array();
    for (const auto &st : s.pattern.stripes) stripes.push_back({{"x_bottom", st[0]}, {"x_top", st[1]}});
    const json truth = truth_json(s, frames);
    auto write = [&](const std::string &name, const json &j) {
        std::ofstream f(dir + "/" + name);
        f << j.dump(1) << "\n";
        if (!f) throw std::runtime_error(dir + "/" + name + ": cannot write");
    };
    write("pattern.json",
          {{"height", s.pattern.height}, {"stripe_width", s.pattern.stripe_width}, {"stripes", stripes}});
    write("frames.json", {{"pattern", "pattern.json"}, {"frames", fj}});
    write("truth.json", truth);
    return truth;
}

// ---- studies ------------------------------------------------------------------------------

McResult linescan_monte_carlo(const LineSimSpec &spec, int trials, const std::string &distortion,
                              bool progress)
{
    LineSimSpec s = spec;
    s.fill_defaults();
    const LineScanModel truth = s.model();
    McResult r;
    r.trials = trials;
    std::vector<std::vector<double>> est;
    std::vector<double> sig2, proj;
    double psig2 = 0;
    // a fixed world point of the view plane that images at the line's centre, at the target's depth
    std::array<double, 3> Xc{};
    Progress mc("linescan study: trials", size_t(trials), progress);
    for (int k = 0; k < trials; k++) {
        const SimSet ss = simulate_obs(s, s.seed + 7919 * uint64_t(k + 1));
        const CalibReport c = calibrate_linescan_obs(ss.fs, ss.obs, s.width, calib_options("exact", distortion));
        if (k == 0) {
            r.names = c.names;
            sig2.assign(c.names.size(), 0.0);
            est.assign(c.names.size(), {});
            // the true camera's point at u = W/2 and the mean depth
            const Eigen::Matrix3d R = rot_zyx(s.rot_deg);
            const double z = c.mean_depth_mm,
                         x = (0.5 * (s.width - 1) - s.u0) / s.f; // centre: distortion ~ 0
            const Eigen::Vector3d Xw = R.transpose() * (Eigen::Vector3d(x * z, 0, z) -
                                                        Eigen::Vector3d(s.T_mm[0], s.T_mm[1], s.T_mm[2]));
            Xc = {Xw(0), Xw(1), Xw(2)};
        }
        for (size_t i = 0; i < c.names.size(); i++) {
            est[i].push_back(c.values[i]);
            sig2[i] += c.sigma[i] * c.sigma[i] / trials;
        }
        proj.push_back(c.model.project(Xc));
        const size_t mid = c.uncertainty_sigma_px.size() / 2;
        if (!c.uncertainty_sigma_px.empty())
            psig2 += c.uncertainty_sigma_px[mid] * c.uncertainty_sigma_px[mid] / trials;
        mc.update(size_t(k + 1));
    }
    mc.done();
    auto sd = [](const std::vector<double> &v, double *mean) {
        double m = 0, q = 0;
        for (double x : v) m += x / double(v.size());
        for (double x : v) q += (x - m) * (x - m) / double(v.size() - 1);
        *mean = m;
        return std::sqrt(q);
    };
    for (size_t i = 0; i < r.names.size(); i++) {
        double mean;
        r.observed.push_back(sd(est[i], &mean));
        r.predicted.push_back(std::sqrt(sig2[i]));
        r.bias.push_back(i == 0 ? mean - truth.f : i == 1 ? mean - truth.u0 : NAN);
    }
    double pm;
    r.proj_observed = sd(proj, &pm);
    r.proj_predicted = std::sqrt(psig2);
    return r;
}

namespace
{

json study_montecarlo(int trials, const std::string &plot, bool json_out)
{
    LineSimSpec s;
    s.set_end_distortion(5);
    const McResult r = linescan_monte_carlo(s, trials, "radial", !json_out);
    json rows = json::array();
    if (!json_out)
        std::printf(
            "linescan monte carlo: %d renders (1 DN noise, distortion 5 px at the end), exact features, "
            "radial distortion\n  %-8s %12s %12s %8s\n",
            trials, "param", "predicted", "observed", "ratio");
    std::vector<double> xi, ratio;
    for (size_t i = 0; i < r.names.size(); i++) {
        const double q = r.predicted[i] / r.observed[i];
        rows.push_back({{"param", r.names[i]},
                        {"predicted_sigma", r.predicted[i]},
                        {"observed_sigma", r.observed[i]},
                        {"ratio", q}});
        if (!json_out)
            std::printf("  %-8s %12.4g %12.4g %8.3f\n", r.names[i].c_str(), r.predicted[i], r.observed[i], q);
        xi.push_back(double(i));
        ratio.push_back(q);
    }
    const double pq = r.proj_predicted / r.proj_observed;
    if (!json_out)
        std::printf("  %-8s %12.4g %12.4g %8.3f   (projection of a fixed point at the line's centre, px)\n"
                    "  f bias %.4f px, u0 bias %.4f px over %d trials\n",
                    "u(X)", r.proj_predicted, r.proj_observed, pq, r.bias[0], r.bias[1], trials);
    if (!plot.empty())
        plot_png(plot,
                 {"line-scan Monte Carlo: reported 1 sigma / observed spread, per parameter",
                  "parameter index", "ratio"},
                 {{"ratio", xi, ratio, true},
                  {"0.8", {0, double(xi.size() - 1)}, {0.8, 0.8}},
                  {"1.2", {0, double(xi.size() - 1)}, {1.2, 1.2}}});
    return {
        {"trials", trials},
        {"rows", rows},
        {"projection", {{"predicted_sigma_px", r.proj_predicted}, {"observed_sigma_px", r.proj_observed}}},
        {"f_bias_px", r.bias[0]},
        {"u0_bias_px", r.bias[1]}};
}

json study_tilt(int trials, const std::string &plot, bool json_out)
{
    json rows = json::array();
    std::vector<double> th, e_paper, e_seed, e_exact, u_paper, u_exact;
    if (!json_out)
        std::printf(
            "linescan tilt study: the pattern tilted against the sensor line (rotation about the camera's y "
            "axis), %d renders per tilt, distortion 5 px at the end\n"
            "  %5s | %-28s | %-28s | %-28s\n  %5s | %8s %8s %9s | %8s %8s %9s | %8s %8s %9s\n",
            trials, "tilt", "seed: eq. 3 + Fig. 3", "eq. 3 + joint refinement", "exact (ballcal)", "deg",
            "f %", "u0 px", "rms px", "f %", "u0 px", "rms px", "f %", "u0 px", "rms px");
    for (double t : {0.0, 1.0, 2.0, 3.0, 4.0, 5.0}) {
        LineSimSpec s;
        s.set_end_distortion(5);
        s.rotate_about_target({s.rot_deg[0], t, s.rot_deg[2]});
        const std::vector<std::array<std::string, 2>> modes = {
            {"paper", "paper"}, {"paper", "radial"}, {"exact", "radial"}};
        double acc[3][3] = {};
        for (int k = 0; k < trials; k++) {
            const SimSet ss = simulate_obs(s, 31 + uint64_t(k));
            for (size_t q = 0; q < modes.size(); q++) {
                const CalibReport c =
                    calibrate_linescan_obs(ss.fs, ss.obs, s.width, calib_options(modes[q][0], modes[q][1]));
                const TruthScore sc = score_linescan(c.model, ss.truth, "simulated truth");
                acc[q][0] += std::fabs(sc.f_error_percent) / trials;
                acc[q][1] += std::fabs(sc.u0_error_px) / trials;
                acc[q][2] += sc.rms_px / trials;
            }
        }
        rows.push_back(
            {{"tilt_deg", t},
             {"seed",
              {{"f_error_percent", acc[0][0]}, {"u0_error_px", acc[0][1]}, {"model_rms_px", acc[0][2]}}},
             {"paper_features",
              {{"f_error_percent", acc[1][0]}, {"u0_error_px", acc[1][1]}, {"model_rms_px", acc[1][2]}}},
             {"exact",
              {{"f_error_percent", acc[2][0]}, {"u0_error_px", acc[2][1]}, {"model_rms_px", acc[2][2]}}}});
        if (!json_out)
            std::printf("  %5.1f | %8.4f %8.3f %9.4f | %8.4f %8.3f %9.4f | %8.4f %8.3f %9.4f\n", t, acc[0][0],
                        acc[0][1], acc[0][2], acc[1][0], acc[1][1], acc[1][2], acc[2][0], acc[2][1],
                        acc[2][2]);
        th.push_back(t);
        e_seed.push_back(acc[0][2]);
        e_paper.push_back(acc[1][2]);
        e_exact.push_back(acc[2][2]);
    }
    if (!plot.empty())
        plot_png(plot,
                 {"line-scan calibration error against the pattern's tilt", "tilt (deg)",
                  "model rms against the true crossings (px)", true},
                 {{"seed (eq. 3, Fig. 3)", th, e_seed},
                  {"eq. 3 + refinement", th, e_paper},
                  {"exact (ballcal)", th, e_exact}});
    return {{"rows", rows}};
}

// Wang 2014's section 3.4: two features at +-w about the axis on a pattern at
// depth z0, rotated by Q = Rz(phi) Ry(theta) Rz(psi) (eq. 12) and moved by mu;
// the measured spacing converted back by z0 / F against the true one.
double direct_delta(double w, double z0, double mux, double muy, double muz, double phi, double theta,
                    double psi)
{
    const Eigen::Matrix3d Q = (Eigen::AngleAxisd(phi, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(psi, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    const Eigen::Vector3d O(mux, muy, z0 - muz), D = Q * Eigen::Vector3d(0, 1, 0);
    double u[2];
    for (int k = 0; k < 2; k++) {
        const Eigen::Vector3d P = O + Q * Eigen::Vector3d(k ? w : -w, 0, 0);
        const double s = -P(1) / D(1); // the vertical stripe through P cut by the view plane y = 0
        const Eigen::Vector3d X = P + s * D;
        u[k] = X(0) / X(2); // F = 1
    }
    const double Wc = z0 * (u[1] - u[0]);
    return 100 * std::fabs(1 - Wc / (2 * w));
}

} // namespace

json linescan_parallelism(const std::string &plot, bool json_out)
{
    const double z0 = 1100, w = 100, d2r = M_PI / 180;
    json rows = json::array();
    std::vector<double> mz, e20, d20, ang, e23, d23, c23, e24, d24;
    for (double m = -3; m <= 3.001; m += 0.5) {
        mz.push_back(m);
        e20.push_back(100 * std::fabs(m / (z0 - m)));
        d20.push_back(direct_delta(w, z0, 5, 5, m, 0, 0, 0));
    }
    for (double a = 0; a <= 5.001; a += 0.5) {
        ang.push_back(a);
        const double t = a * d2r;
        e23.push_back(100 * std::pow(1 - std::cos(t), 2));
        c23.push_back(100 * (1 - std::cos(t)));
        d23.push_back(direct_delta(w, z0, 0, 0, 0, 0, t, 0));
        e24.push_back(100 * std::fabs((std::cos(t) - 1) / std::cos(t))); // phi + psi = a
        d24.push_back(direct_delta(w, z0, 0, 0, 0, t / 2, 0, t / 2));
    }
    // eq. 22 as printed, against direct projection, at a general rotation
    auto eq22 = [&](double ph, double th, double ps) {
        const double c = std::cos(th), cf = std::cos(ph), sf = std::sin(ph), cp = std::cos(ps),
                     sp = std::sin(ps);
        const double den = std::pow(cf * cp - c * sf * sp, 2) - std::pow(w / z0, 2) * std::pow(sf * sp, 2);
        return 100 * std::fabs(1 - (c * cf * cp - sf * sp) / den);
    };
    json general = json::array();
    for (const auto &r :
         std::vector<std::array<double, 3>>{{1, 2, 1}, {2, 3, 2}, {2.5, 5, 2.5}, {0, 5, 0}, {2.5, 0, 2.5}}) {
        general.push_back(
            {{"phi_theta_psi_deg", r},
             {"eq22_percent", eq22(r[0] * d2r, r[1] * d2r, r[2] * d2r)},
             {"direct_percent", direct_delta(w, z0, 0, 0, 0, r[0] * d2r, r[1] * d2r, r[2] * d2r)}});
    }
    for (size_t i = 0; i < mz.size(); i++)
        rows.push_back({{"mu_z_mm", mz[i]}, {"eq20_percent", e20[i]}, {"direct_percent", d20[i]}});
    json rot = json::array();
    for (size_t i = 0; i < ang.size(); i++)
        rot.push_back({{"angle_deg", ang[i]},
                       {"eq23_percent", e23[i]},
                       {"one_minus_cos_percent", c23[i]},
                       {"direct_theta_percent", d23[i]},
                       {"eq24_percent", e24[i]},
                       {"direct_phi_psi_percent", d24[i]}});
    if (!json_out) {
        std::printf(
            "Wang 2014 eq. 20-24 (z0 %.0f mm, features at +-%.0f mm) against direct projection, percent\n",
            z0, w);
        std::printf("  %7s %10s %10s\n", "mu_z mm", "eq. 20", "direct");
        for (size_t i = 0; i < mz.size(); i += 2)
            std::printf("  %7.1f %10.4f %10.4f\n", mz[i], e20[i], d20[i]);
        std::printf("  %7s %10s %10s %10s | %10s %10s\n", "deg", "eq. 23", "1-cos", "direct th", "eq. 24",
                    "direct f+p");
        for (size_t i = 0; i < ang.size(); i += 2)
            std::printf("  %7.1f %10.5f %10.4f %10.4f | %10.4f %10.4f\n", ang[i], e23[i], c23[i], d23[i],
                        e24[i], d24[i]);
        std::printf("  general (phi, theta, psi) deg: eq. 22 against direct\n");
        for (const auto &g : general)
            std::printf("  (%.1f, %.1f, %.1f)  %10.4f %10.4f\n", g["phi_theta_psi_deg"][0].get<double>(),
                        g["phi_theta_psi_deg"][1].get<double>(), g["phi_theta_psi_deg"][2].get<double>(),
                        g["eq22_percent"].get<double>(), g["direct_percent"].get<double>());
    }
    if (!plot.empty()) {
        plot_png(plot,
                 {"Wang 2014 eq. 23/24 against direct projection", "angle (deg)", "percentage error (%)"},
                 {{"eq. 23 as printed", ang, e23},
                  {"direct, theta", ang, d23, true},
                  {"eq. 24: phi + psi", ang, e24},
                  {"direct, phi=psi", ang, d24, true}});
        std::string p20 = plot;
        const auto dot = p20.rfind('.');
        p20 = (dot == std::string::npos ? p20 : p20.substr(0, dot)) + "_translation.png";
        plot_png(p20, {"Wang 2014 eq. 20 against direct projection", "mu_z (mm)", "percentage error (%)"},
                 {{"eq. 20", mz, e20}, {"direct", mz, d20, true}});
    }
    return {{"z0_mm", z0}, {"w_mm", w}, {"translation", rows}, {"rotation", rot}, {"general", general}};
}

json linescan_study(const std::string &which, int trials, const std::string &plot, bool quiet)
{
    const bool json_out = quiet;
    json j;
    if (which == "montecarlo")
        j = study_montecarlo(trials, plot, json_out);
    else if (which == "tilt")
        j = study_tilt(std::max(1, trials / 20), plot, json_out);
    else if (which == "parallelism")
        j = linescan_parallelism(plot, json_out);
    else
        throw std::runtime_error("study must be montecarlo, tilt or parallelism (got \"" + which + "\")");
    return j;
}

} // namespace ballcal
