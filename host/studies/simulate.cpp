// `ballcal sphere simulate`: Gu 2012's bias study (Fig. 2-5) with the exact
// conic, and where its polynomial breaks (depth, large sigma, principal
// point), beside the exact model. Writes CSV, PNG and summary.json.
#include "studies/simulate.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>

#include <nlohmann/json.hpp>

#include <functional>

#include <Eigen/Dense>

#include "sphere/bias.h"
#include "sphere/engine.h"
#include "common/stats.h"
#include "common/input.h"
#include "common/plot.h"

namespace ballcal
{

namespace
{

// Ten points spread over the lower-right quadrant, edges and interior (seed
// §3: "uniform, covering the border and the inside").
std::vector<std::array<double, 2>> ten_points(const Camera &cam)
{
    static const double fr[10][2] = {{0.08, 0.08}, {0.5, 0.1},  {0.92, 0.08}, {0.3, 0.4},  {0.72, 0.45},
                                     {0.1, 0.7},   {0.5, 0.75}, {0.92, 0.65}, {0.3, 0.95}, {0.8, 0.95}};
    std::vector<std::array<double, 2>> p;
    for (const auto &f : fr)
        p.push_back({cam.cx + f[0] * (cam.width - 1 - cam.cx), cam.cy + f[1] * (cam.height - 1 - cam.cy)});
    return p;
}

Pair pair_at(const Camera &cam, double u, double v, double sigma)
{
    const double Z0 = 1000;
    SphereImage s = sphere_image(cam, sphere_at(cam, u, v, Z0), sigma * Z0);
    return {s.u, s.v, s.eu, s.ev};
}

// Poly fitted on `fit` (the model's u0 = pu0, pv0), evaluated on a grid over
// the quadrant; sigma_of gives each point's sigma.
ErrorStats eval_poly(const Camera &cam, const PolyFitReport &rep,
                     const std::function<double(double, double)> &sigma_of, int n,
                     std::vector<double> *field = nullptr)
{
    ErrorStats e;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            const double u = cam.cx + (cam.width - 1 - cam.cx) * i / (n - 1.0),
                         v = cam.cy + (cam.height - 1 - cam.cy) * j / (n - 1.0);
            const Pair p = pair_at(cam, u, v, sigma_of(u, v));
            double cu, cv;
            poly_correct_d(rep.poly, p.u_meas, p.v_meas, cu, cv);
            const double d = std::hypot(cu - p.u_ideal, cv - p.v_ideal);
            if (field) field->push_back(d);
            e.add(d);
        }
    return e;
}

} // namespace

namespace
{

// The study's context: the camera, the options, the summary being filled.
struct SimCtx {
    const Camera &c;
    const SimulateOpts &o;
    nlohmann::json &sum;
    void say(const std::string &s) const
    {
        if (!o.json_out) std::fprintf(stderr, "simulate: %s\n", s.c_str());
    }
};

std::function<double(double, double)> fixed_sigma(double s)
{
    return [s](double, double) { return s; };
}

// Fig. 2: bias against sigma at Gu 2012's five points
void fig2(const SimCtx &x)
{
    const Camera &c = x.c;
    const std::string &D = x.o.out;
    const double smin = x.o.sigma_min, smax = x.o.sigma_max;
    const double pts[5][2] = {{700, 600}, {700, 950}, {1000, 600}, {1000, 950}, {900, 800}};
    std::vector<Series> su, sv;
    std::ofstream csv(D + "/fig2_bias_vs_sigma.csv");
    csv << "u,v,sigma,bias_u_px,bias_v_px\n";
    for (const auto &p : pts) {
        // Gu 2012's points are for 1392x1040; scale them to this frame.
        const double u = p[0] * c.width / 1392.0, v = p[1] * c.height / 1040.0;
        char lab[64];
        std::snprintf(lab, sizeof lab, "(%.0f, %.0f)", u, v);
        Series a{lab, {}, {}}, b{lab, {}, {}};
        for (int k = 0; k <= 30; k++) {
            const double s = smin + (smax - smin) * k / 30;
            const Pair q = pair_at(c, u, v, s);
            csv << u << "," << v << "," << s << "," << q.u_meas - q.u_ideal << "," << q.v_meas - q.v_ideal
                << "\n";
            a.x.push_back(s);
            a.y.push_back(q.u_meas - q.u_ideal);
            b.x.push_back(s);
            b.y.push_back(q.v_meas - q.v_ideal);
        }
        su.push_back(a);
        sv.push_back(b);
    }
    plot_png(D + "/fig2_bias_u.png",
             {"Fig. 2: ellipse centre - true centre image, u", "sigma = r / Z0", "u bias, px"}, su);
    plot_png(D + "/fig2_bias_v.png",
             {"Fig. 2: ellipse centre - true centre image, v", "sigma = r / Z0", "v bias, px"}, sv);
    x.say("fig. 2 written");
}

// Fig. 3 and 4: the bias field over the image at sigma_max
void fig3_fig4(const SimCtx &x)
{
    const Camera &c = x.c;
    const SimulateOpts &o = x.o;
    const std::string &D = x.o.out;
    const double smax = x.o.sigma_max;
    nlohmann::json &sum = x.sum;
    const int n = o.grid;
    std::vector<std::array<double, 4>> arrows;
    std::vector<double> bu, bv, qu, qv;
    std::ofstream csv(D + "/fig3_fig4_bias_field.csv");
    csv << "u,v,bias_u_px,bias_v_px\n";
    double worst = 0;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            const double u = (c.width - 1) * i / (n - 1.0), v = (c.height - 1) * j / (n - 1.0);
            const Pair q = pair_at(c, u, v, smax);
            bu.push_back(q.u_meas - q.u_ideal);
            bv.push_back(q.v_meas - q.v_ideal);
            worst = std::max(worst, std::hypot(bu.back(), bv.back()));
            csv << u << "," << v << "," << bu.back() << "," << bv.back() << "\n";
            if (i % 2 == 0 && j % 2 == 0) arrows.push_back({u, v, bu.back(), bv.back()});
        }
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            const double u = c.cx + (c.width - 1 - c.cx) * i / (n - 1.0),
                         v = c.cy + (c.height - 1 - c.cy) * j / (n - 1.0);
            const Pair q = pair_at(c, u, v, smax);
            qu.push_back(q.u_meas - q.u_ideal);
            qv.push_back(q.v_meas - q.v_ideal);
        }
    char t[96];
    std::snprintf(t, sizeof t, "Fig. 3: bias field, sigma %.3f (largest %.3f px)", smax, worst);
    quiver_png(D + "/fig3_bias_field.png", t, c.width, c.height, arrows,
               0.05 * c.width / std::max(worst, 1e-9));
    heatmap_png(D + "/fig4_bias_u_full.png", "Fig. 4a: u bias over the image", bu, n, n, 0, c.width - 1, 0,
                c.height - 1, {}, "u bias (px)");
    heatmap_png(D + "/fig4_bias_v_full.png", "Fig. 4b: v bias over the image", bv, n, n, 0, c.width - 1, 0,
                c.height - 1, {}, "v bias (px)");
    heatmap_png(D + "/fig4_bias_u_quadrant.png", "Fig. 4c: u bias, lower-right quadrant", qu, n, n, c.cx,
                c.width - 1, c.cy, c.height - 1, {}, "u bias (px)");
    heatmap_png(D + "/fig4_bias_v_quadrant.png", "Fig. 4d: v bias, lower-right quadrant", qv, n, n, c.cx,
                c.width - 1, c.cy, c.height - 1, {}, "v bias (px)");
    sum["bias_max_px"] = worst;
    x.say("fig. 3 and 4 written");
}

// Fig. 5: residual after the polynomial fitted from 10 points; returns the fit, used again below
PolyFitReport fig5(const SimCtx &x, std::vector<std::array<double, 2>> &pts10)
{
    const Camera &c = x.c;
    const SimulateOpts &o = x.o;
    const std::string &D = x.o.out;
    const double smax = x.o.sigma_max;
    nlohmann::json &sum = x.sum;
    std::vector<Pair> fit10;
    pts10 = ten_points(c);
    for (const auto &p : pts10) fit10.push_back(pair_at(c, p[0], p[1], smax));
    const PolyFitReport rep = fit_poly(fit10, c.cx, c.cy, PolyFitLimits::plain());
    std::vector<double> field;
    const ErrorStats e = eval_poly(c, rep, fixed_sigma(smax), o.grid, &field);
    heatmap_png(D + "/fig5_poly_residual.png", "Fig. 5: |residual| after eq. 12 fitted at the 10 marks",
                field, o.grid, o.grid, c.cx, c.width - 1, c.cy, c.height - 1, pts10, "|residual| (px)",
                "the 10 fit points");
    sum["seed_case"] = {{"sigma", smax},
                        {"fit_points", 10},
                        {"quadrant_rms_px", e.rms()},
                        {"quadrant_worst_px", e.worst},
                        {"fit_rms_u_px", rep.rms_u},
                        {"fit_rms_v_px", rep.rms_v},
                        {"condition", rep.condition},
                        {"a", rep.poly.a},
                        {"b", rep.poly.b}};
    x.say("fig. 5: poly over the quadrant rms " + sig3(e.rms()) + " px, worst " + sig3(e.worst) + " px");
    return rep;
}

// The polynomial fitted about the image centre (repo) on a camera whose principal point is off it (off), over
// the quadrant of c: rms and worst residual.
ErrorStats off_centre_eval(const Camera &cam, const Camera &off, const PolyFitReport &repo, double smax,
                           int grid)
{
    ErrorStats eo;
    for (int j = 0; j < grid; j++)
        for (int i = 0; i < grid; i++) {
            const double u = cam.cx + (cam.width - 1 - cam.cx) * i / (grid - 1.0);
            const double v = cam.cy + (cam.height - 1 - cam.cy) * j / (grid - 1.0);
            const Pair p = pair_at(off, u, v, smax);
            double cu, cv;
            poly_correct_d(repo.poly, p.u_meas, p.v_meas, cu, cv);
            const double d = std::hypot(cu - p.u_ideal, cv - p.v_ideal);
            eo.add(d);
        }
    return eo;
}

// The exact model on the same geometry: the linear cone fit on each grid sphere's exact outline (sigma drawn
// from U, in the caller's random sequence); the worst centre error, px.
double exact_model_worst(const Camera &cam, int grid, std::mt19937 &rng,
                         std::uniform_real_distribution<double> &U)
{
    double ex_worst = 0;
    for (int j = 0; j < grid; j++)
        for (int i = 0; i < grid; i++) {
            const double u = cam.cx + (cam.width - 1 - cam.cx) * i / (grid - 1.0),
                         v = cam.cy + (cam.height - 1 - cam.cy) * j / (grid - 1.0);
            const double s = U(rng);
            const auto cc = sphere_at(cam, u, v, 1000);
            // outline rays of the cone, then the linear cone fit
            Eigen::Vector3d d(cc[0], cc[1], cc[2]);
            d.normalize();
            Eigen::Vector3d e1 = d.unitOrthogonal(), e2 = d.cross(e1);
            const double sa = s, ca = std::sqrt(1 - s * s);
            std::vector<double> xs, ys;
            for (int k = 0; k < 64; k++) {
                const double t = 2 * M_PI * k / 64;
                const Eigen::Vector3d r = d * ca + (std::cos(t) * e1 + std::sin(t) * e2) * sa;
                xs.push_back(r.x() / r.z());
                ys.push_back(r.y() / r.z());
            }
            double xc, yc, sin_a;
            std::array<double, 3> dir;
            if (!cone_fit_d(xs, ys, xc, yc, sin_a, dir)) continue;
            ex_worst = std::max(ex_worst, std::hypot(cam.fx * xc + cam.cx - u, cam.fy * yc + cam.cy - v));
        }
    return ex_worst;
}

// beyond_sigma.png: the polynomial fitted on Gu 2012's case applied at other sigma (quadrant rms): how far it
// holds.
void plot_beyond_sigma(const Camera &cam, const PolyFitReport &rep, double smin, double smax,
                       const std::string &D)
{
    Series ss{"poly fitted at sigma " + std::to_string(smax).substr(0, 5), {}, {}};
    for (int k = 0; k <= 20; k++) {
        const double s = 0.5 * smin + (3 * smax - 0.5 * smin) * k / 20;
        const ErrorStats e = eval_poly(cam, rep, fixed_sigma(s), 15);
        ss.x.push_back(s);
        ss.y.push_back(e.rms());
    }
    plot_png(D + "/beyond_sigma.png",
             {"eq. 12 fitted at one sigma, applied at others (quadrant RMS)", "sigma = r / Z0",
              "residual RMS, px", true},
             {ss});
}

// Beyond Gu 2012: where the polynomial fails, beside the exact model
void beyond(const SimCtx &x, const PolyFitReport &rep, const std::vector<std::array<double, 2>> &pts10)
{
    const Camera &c = x.c;
    const SimulateOpts &o = x.o;
    const std::string &D = x.o.out;
    const double smin = x.o.sigma_min, smax = x.o.sigma_max;
    nlohmann::json &sum = x.sum;
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> U(smin, smax);
    // (a) depth varies: each sphere its own sigma, fit and test alike
    std::vector<Pair> fitd;
    for (const auto &p : pts10) fitd.push_back(pair_at(c, p[0], p[1], U(rng)));
    const PolyFitReport repd = fit_poly(fitd, c.cx, c.cy, PolyFitLimits::plain());
    const ErrorStats ed = eval_poly(
        c, repd, [&](double, double) { return U(rng); }, o.grid);
    // (b) large sigma
    std::vector<Pair> fitl;
    for (const auto &p : pts10) fitl.push_back(pair_at(c, p[0], p[1], 2.5 * smax));
    const PolyFitReport repl = fit_poly(fitl, c.cx, c.cy, PolyFitLimits::plain());
    const ErrorStats el = eval_poly(c, repl, fixed_sigma(2.5 * smax), o.grid);
    // (c) principal point away from the image centre, model on the image centre
    Camera off = c;
    off.cx += 0.03 * c.width;
    off.cy -= 0.03 * c.height;
    std::vector<Pair> fito;
    for (const auto &p : ten_points(c)) fito.push_back(pair_at(off, p[0], p[1], smax));
    const PolyFitReport repo =
        fit_poly(fito, (c.width - 1) / 2.0, (c.height - 1) / 2.0, PolyFitLimits::plain());
    const ErrorStats eo = off_centre_eval(c, off, repo, smax, o.grid);
    // (d) the exact model on the same geometry
    const double ex_worst = exact_model_worst(c, o.grid, rng, U);
    plot_beyond_sigma(c, rep, smin, smax, D);
    sum["failures"] = {
        {"depth_varies",
         {{"sigma_range", {smin, smax}}, {"quadrant_rms_px", ed.rms()}, {"quadrant_worst_px", ed.worst}}},
        {"large_sigma",
         {{"sigma", 2.5 * smax}, {"quadrant_rms_px", el.rms()}, {"quadrant_worst_px", el.worst}}},
        {"principal_point_off_centre",
         {{"offset_px", {0.03 * c.width, -0.03 * c.height}},
          {"quadrant_rms_px", eo.rms()},
          {"quadrant_worst_px", eo.worst}}},
        {"exact_model_worst_px", ex_worst}};
    x.say("depth varies: poly rms " + sig3(ed.rms()) + " px; large sigma: " + sig3(el.rms()) +
          " px; principal point off centre: " + sig3(eo.rms()) + " px; exact model worst " + sig3(ex_worst) +
          " px");
}

} // namespace

nlohmann::json simulate_study(const SimulateOpts &opts)
{
    const Camera &c = opts.camera;
    nlohmann::json sum;
    sum["camera"] = {{"fx", c.fx}, {"fy", c.fy},       {"cx", c.cx},
                     {"cy", c.cy}, {"width", c.width}, {"height", c.height}};
    const SimCtx x{c, opts, sum};
    fig2(x);
    fig3_fig4(x);
    std::vector<std::array<double, 2>> pts10;
    const PolyFitReport rep = fig5(x, pts10);
    beyond(x, rep, pts10);
    std::ofstream(opts.out + "/summary.json") << sum.dump(1) << "\n";
    return sum;
}

} // namespace ballcal
