// `ballcal sphere sensitivity`: Monte Carlo of Gu 2012's §4.2 (Fig. 8):
// stage position errors and sphere radius tolerance against the fitted
// polynomial and its corrected centres, and the exact model under error in K.
#include "studies/simulate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>

#include <unistd.h>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "sphere/bias.h"
#include "sphere/engine.h"
#include "common/plot.h"
#include "common/progress.h"

namespace ballcal
{

namespace
{
// Outline of the sphere (centre c, radius r) in pixels of `cam`.
void outline(const Camera &cam, const Eigen::Vector3d &c, double r, std::vector<double> &us,
             std::vector<double> &vs)
{
    const Eigen::Vector3d d = c.normalized(), e1 = d.unitOrthogonal(), e2 = d.cross(e1);
    const double sa = r / c.norm(), ca = std::sqrt(1 - sa * sa);
    us.clear();
    vs.clear();
    for (int k = 0; k < 96; k++) {
        const double t = 2 * M_PI * k / 96;
        const Eigen::Vector3d q = d * ca + (std::cos(t) * e1 + std::sin(t) * e2) * sa;
        us.push_back(cam.fx * q.x() / q.z() + cam.cx);
        vs.push_back(cam.fy * q.y() / q.z() + cam.cy);
    }
}
double rms(const std::vector<double> &e)
{
    double s = 0;
    for (double x : e) s += x * x;
    return e.empty() ? 0 : std::sqrt(s / double(e.size()));
}
} // namespace

// Over 80 lines: one Monte Carlo trial's perturbation, fit and three errors, written as the trial does
// them (Gu 2012 §4.2).
SensitivityReport sensitivity_study(const SensitivityOpts &opts)
{
    const Camera &c = opts.camera;
    std::mt19937_64 rng(opts.seed);
    std::uniform_real_distribution<double> Upos(-opts.pos_mm, opts.pos_mm),
        Urad(-opts.radius_tol_mm, opts.radius_tol_mm);
    std::normal_distribution<double> N(0, 1);
    const double Z0 = 1000, r = opts.sigma * Z0;
    // Fit points: 10 over the lower-right quadrant; test points: a 9 x 9 grid there.
    std::vector<Eigen::Vector3d> fitc, testc;
    static const double fr[10][2] = {{0.08, 0.08}, {0.5, 0.1},  {0.92, 0.08}, {0.3, 0.4},  {0.72, 0.45},
                                     {0.1, 0.7},   {0.5, 0.75}, {0.92, 0.65}, {0.3, 0.95}, {0.8, 0.95}};
    for (const auto &f : fr) {
        auto s = sphere_at(c, c.cx + f[0] * (c.width - 1 - c.cx), c.cy + f[1] * (c.height - 1 - c.cy), Z0);
        fitc.emplace_back(s[0], s[1], s[2]);
    }
    for (int j = 0; j < 9; j++)
        for (int i = 0; i < 9; i++) {
            auto s = sphere_at(c, c.cx + (c.width - 1 - c.cx) * i / 8.0,
                               c.cy + (c.height - 1 - c.cy) * j / 8.0, Z0);
            testc.emplace_back(s[0], s[1], s[2]);
        }
    std::vector<std::array<double, 6>> A, B;
    SensitivityReport rep;
    std::vector<double> &err_poly = rep.err_poly, &err_exact = rep.err_exact, &err_exact_k = rep.err_exact_k;
    Progress pr("sensitivity: trials", size_t(opts.trials), !opts.json_out);
    for (int t = 0; t < opts.trials; t++) {
        pr.update(size_t(t));
        // The stage puts each sphere off its nominal position by up to pos_mm
        // per axis, and each sphere's radius is off by up to radius_tol_mm:
        // the ideal points come from the nominal positions.
        std::vector<Pair> pairs;
        for (const auto &n : fitc) {
            const Eigen::Vector3d act = n + Eigen::Vector3d(Upos(rng), Upos(rng), Upos(rng));
            const SphereImage m = sphere_image(c, {act.x(), act.y(), act.z()}, r + Urad(rng));
            pairs.push_back({c.fx * n.x() / n.z() + c.cx, c.fy * n.y() / n.z() + c.cy, m.eu, m.ev});
        }
        const PolyFitReport fit = fit_poly(pairs, c.cx, c.cy, PolyFitLimits::plain());
        A.push_back(fit.poly.a);
        B.push_back(fit.poly.b);
        // The K the exact model believes: fx, fy off by k_rel, cx, cy by k_px (1 sigma).
        Camera kb = c;
        kb.fx *= 1 + opts.k_rel * N(rng);
        kb.fy *= 1 + opts.k_rel * N(rng);
        kb.cx += opts.k_px * N(rng);
        kb.cy += opts.k_px * N(rng);
        for (const auto &tc : testc) {
            const double rr = r + Urad(rng);
            const SphereImage m = sphere_image(c, {tc.x(), tc.y(), tc.z()}, rr);
            double cu, cv;
            poly_correct_d(fit.poly, m.eu, m.ev, cu, cv);
            err_poly.push_back(std::hypot(cu - m.u, cv - m.v));
            std::vector<double> us, vs, xs, ys;
            outline(c, tc, rr, us, vs);
            for (int pass = 0; pass < 2; pass++) {
                const Camera &kk = pass ? kb : c;
                xs.clear();
                ys.clear();
                for (size_t k = 0; k < us.size(); k++) {
                    xs.push_back((us[k] - kk.cx) / kk.fx);
                    ys.push_back((vs[k] - kk.cy) / kk.fy);
                }
                double xc, yc, sa;
                std::array<double, 3> dir;
                if (!cone_fit_d(xs, ys, xc, yc, sa, dir)) continue;
                // the centre image in pixels of the believed K, against the truth
                (pass ? err_exact_k : err_exact)
                    .push_back(std::hypot(kk.fx * xc + kk.cx - m.u, kk.fy * yc + kk.cy - m.v));
            }
        }
    }
    pr.update(size_t(opts.trials));
    pr.done();
    // coefficient spread
    for (int k = 0; k < 6; k++) {
        double m = 0, sd = 0;
        for (const auto &a : A) m += a[size_t(k)];
        m /= double(A.size());
        for (const auto &a : A) sd += (a[size_t(k)] - m) * (a[size_t(k)] - m);
        rep.a_mean[size_t(k)] = m;
        rep.a_std[size_t(k)] = std::sqrt(sd / double(A.size()));
    }
    return rep;
}

nlohmann::json sensitivity_report(const SensitivityOpts &opts)
{
    const SensitivityReport rep = sensitivity_study(opts);
    const std::vector<double> &err_poly = rep.err_poly, &err_exact = rep.err_exact,
                              &err_exact_k = rep.err_exact_k;
    const std::array<double, 6> &ma = rep.a_mean, &sa = rep.a_std;
    nlohmann::json j;
    auto pct = [](std::vector<double> v, double q) {
        if (v.empty()) return 0.0;
        std::sort(v.begin(), v.end());
        return v[size_t(q * double(v.size() - 1))];
    };
    j["setup"] = {{"sigma", opts.sigma},
                  {"trials", opts.trials},
                  {"position_error_mm", opts.pos_mm},
                  {"radius_tolerance_mm", opts.radius_tol_mm},
                  {"k_rel_1sigma", opts.k_rel},
                  {"k_px_1sigma", opts.k_px}};
    j["poly_coefficients_a"] = {{"mean", ma}, {"std", sa}};
    j["poly_corrected_error_px"] = {
        {"rms", rms(err_poly)}, {"p95", pct(err_poly, 0.95)}, {"max", pct(err_poly, 1)}};
    j["exact_error_px"] = {{"rms", rms(err_exact)}, {"max", pct(err_exact, 1)}};
    j["exact_with_k_error_px"] = {
        {"rms", rms(err_exact_k)}, {"p95", pct(err_exact_k, 0.95)}, {"max", pct(err_exact_k, 1)}};
    // CDF plot of the corrected-centre errors
    auto cdf = [&](const std::vector<double> &e, const std::string &lab) {
        std::vector<double> v = e;
        std::sort(v.begin(), v.end());
        Series s{lab, {}, {}};
        for (size_t i = 0; i < v.size(); i += std::max<size_t>(1, v.size() / 200)) {
            s.x.push_back(100.0 * double(i) / double(v.size()));
            s.y.push_back(std::max(v[i], 1e-6));
        }
        return s;
    };
    plot_png(opts.out + "/sensitivity.png",
             {"corrected-centre error over " + std::to_string(opts.trials) + " trials (sorted)", "percentile",
              "error against truth, px", true},
             {cdf(err_poly, "poly, stage +-" + std::to_string(opts.pos_mm).substr(0, 4) + " mm"),
              cdf(err_exact_k, "exact, K error"), cdf(err_exact, "exact, K known")});
    std::ofstream(opts.out + "/sensitivity.json") << j.dump(1) << "\n";
    return j;
}

} // namespace ballcal
