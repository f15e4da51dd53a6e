#include "linescan/linescan.h"
#include "common/input.h"
#include "common/progress.h"
#include "common/linalg.h"
#include "common/solver.h"
#include "common/plot.h"
#include "common/stats.h"
#include "common/printable.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <unistd.h>

namespace ballcal
{

using nlohmann::json;

// ---- readers --------------------------------------------------------------------

Pattern parse_pattern_json(const std::string &text, const std::string &name)
{
    const json j = parse_json_input(text, name);
    if (!j.is_object()) input_error(name, "must be a JSON object");
    check_keys(j, {"height", "stripe_width", "stripes"}, name, "");
    Pattern p;
    p.height = json_number(j, "height", name, 1e-3, 1e5);
    p.stripe_width = json_number(j, "stripe_width", name, 1e-4, 1e4);
    if (!j.contains("stripes") || !j["stripes"].is_array()) input_error(name, "stripes must be an array");
    if (j["stripes"].size() < 4 || j["stripes"].size() > 4096) input_error(name, "needs 4..4096 stripes");
    for (const auto &s : j["stripes"]) {
        check_keys(s, {"x_bottom", "x_top"}, name, "stripes[].");
        p.stripes.push_back(
            {json_number(s, "x_bottom", name, -1e5, 1e5), json_number(s, "x_top", name, -1e5, 1e5)});
    }
    for (size_t i = 1; i < p.stripes.size(); i++)
        if (p.stripes[i][0] + p.stripes[i][1] < p.stripes[i - 1][0] + p.stripes[i - 1][1])
            input_error(name, "stripes must be listed left to right (stripe " + std::to_string(i) + ")");
    return p;
}

FrameSet parse_frames_json(const std::string &text, const std::string &path)
{
    const json j = parse_json_input(text, path);
    if (!j.is_object()) input_error(path, "must be a JSON object");
    check_keys(j, {"pattern", "frames"}, path, "");
    if (!j.contains("pattern") || !j["pattern"].is_string()) input_error(path, "pattern must be a file name");
    if (!j.contains("frames") || !j["frames"].is_array() || j["frames"].empty())
        input_error(path, "frames must be a non-empty array");
    if (j["frames"].size() > 10000) input_error(path, "more than 10000 frames");
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    FrameSet fs;
    fs.path = path;
    const std::string pp = (dir / j["pattern"].get<std::string>()).string();
    fs.pattern = parse_pattern_json(read_input_file(pp), pp);
    for (size_t i = 0; i < j["frames"].size(); i++) {
        const json &f = j["frames"][i];
        const std::string fn = path + ": frames[" + std::to_string(i) + "]";
        if (!f.is_object() || !f.contains("image") || !f["image"].is_string())
            input_error(fn, "needs an image file name");
        check_keys(f, {"image", "stage_mm"}, fn, "");
        if (!f.contains("stage_mm") || !f["stage_mm"].is_array() || f["stage_mm"].size() != 3)
            input_error(fn, "needs stage_mm [tx, ty, tz]");
        ScanFrame sf;
        sf.image = (dir / f["image"].get<std::string>()).string();
        for (size_t k = 0; k < 3; k++) {
            if (!f["stage_mm"][k].is_number()) input_error(fn, "stage_mm must be numbers");
            sf.stage_mm[k] = f["stage_mm"][k].get<double>();
            if (!std::isfinite(sf.stage_mm[k]) || std::fabs(sf.stage_mm[k]) > 1e5)
                input_error(fn, "stage_mm out of range");
        }
        // the same file twice is not a second observation: it would shrink every 1 sigma by sqrt(2)
        for (size_t k = 0; k < fs.frames.size(); k++)
            if (std::filesystem::path(fs.frames[k].image).lexically_normal() ==
                std::filesystem::path(sf.image).lexically_normal())
                input_error(fn, "the image " + f["image"].get<std::string>() + " is listed twice (frames[" +
                                    std::to_string(k) + "] too): a copy is not a new observation");
        fs.frames.push_back(sf);
    }
    return fs;
}

FrameSet load_frames_json(const std::string &path)
{
    return parse_frames_json(read_input_file(path), path);
}

// ---- stripes ----------------------------------------------------------------------

namespace
{

// One line's darkness profile p, normalised by a local background (a running maximum, smoothed), so
// uneven illumination and vignetting cancel, and the edge measurements on it. An edge's gradient
// w_i = sign (p[i+1] - p[i]) sits at i + 1/2 and covers the cell [i, i + 1].
struct StripeProfile {
    int W;
    std::vector<double> p;

    explicit StripeProfile(const std::vector<double> &line) : W(int(line.size())), p(line.size())
    {
        const int R = 12;
        std::vector<double> bg(static_cast<size_t>(W));
        for (int x = 0; x < W; x++) {
            double m = 0;
            for (int k = std::max(0, x - R); k <= std::min(W - 1, x + R); k++)
                m = std::max(m, line[size_t(k)]);
            bg[size_t(x)] = m;
        }
        for (int x = 0; x < W; x++) { // smooth the background envelope
            double s = 0;
            int n = 0;
            for (int k = std::max(0, x - R); k <= std::min(W - 1, x + R); k++, n++) s += bg[size_t(k)];
            p[size_t(x)] = line[size_t(x)] / std::max(1e-9, s / n);
        }
    }
    double w(int i, int sign) const { return sign * (p[size_t(i + 1)] - p[size_t(i)]); }
    // The overlap of cell i with the window [c - h, c + h] (0 off the line).
    double cell_overlap(int i, double c, double h) const
    {
        if (i < 0 || i > W - 2) return 0.0;
        return std::max(0.0, std::min(double(i + 1), c + h) - std::max(double(i), c - h));
    }
    // The gradient's moments over the window, each cell weighted by its overlap: the sum of the
    // weights, the first moment (about 0) and the second (about c).
    struct EdgeMoments {
        double sw = 0, sx = 0, sv = 0;
    };
    EdgeMoments edge_moments(double c, double h, int sign) const
    {
        EdgeMoments m;
        for (int i = std::max(0, int(std::floor(c - h)) - 1); i <= std::min(W - 2, int(std::ceil(c + h)));
             i++) {
            const double om = cell_overlap(i, c, h);
            if (om <= 0) continue;
            const double wi = om * w(i, sign);
            m.sw += wi;
            m.sx += wi * (i + 0.5);
            m.sv += wi * (i + 0.5 - c) * (i + 0.5 - c);
        }
        return m;
    }
    // First estimate of an edge: the moment of the contiguous run of the edge's sign around its peak.
    double run_moment(int lo, int hi, int sign) const
    {
        int pk = lo;
        for (int i = lo; i < hi; i++)
            if (w(i, sign) > w(pk, sign)) pk = i;
        int i0 = pk, i1 = pk;
        while (i0 > lo && w(i0 - 1, sign) > 0.01) i0--;
        while (i1 < hi - 1 && w(i1 + 1, sign) > 0.01) i1++;
        double sw = 0, sx = 0;
        for (int i = i0; i <= i1; i++) {
            sw += w(i, sign);
            sx += w(i, sign) * (i + 0.5);
        }
        return sw > 0.2 ? sx / sw : double(NAN); // a real edge carries most of the contrast
    }
    // Then the moment over a window [c - h, c + h] centred on the estimate
    // itself (each derivative sample covers [i, i + 1] and is weighted by
    // its overlap), iterated to its fixed point: a symmetric edge response
    // gives its exact centre, and the estimate is continuous in the data
    // (a window that jumps with the noise doubles the noise on some edges).
    // They give the stripe's width and the window for its centre.
    double refine(double c, double h, int sign) const
    {
        if (!std::isfinite(c)) return c;
        for (int it = 0; it < 12; it++) {
            const EdgeMoments m = edge_moments(c, h, sign);
            if (!(m.sw > 0.2)) return double(NAN);
            const double nc = m.sx / m.sw;
            const bool done = std::fabs(nc - c) < 1e-9;
            c = nc;
            if (done) break;
        }
        return c;
    }
};

// The stripes' edges: each dark run's two edges by their derivative moments, with each edge's window
// (edge_h) and response spread (edge_var).
std::vector<StripeObs> stripe_edges(const StripeProfile &sp, std::vector<double> &edge_h,
                                    std::vector<double> &edge_var)
{
    const std::vector<double> &p = sp.p;
    const int W = sp.W;
    std::vector<StripeObs> out;
    int x = 2;
    while (x < W - 2) {
        if (p[size_t(x)] > 0.6) {
            x++;
            continue;
        }
        int a = x;
        while (x < W - 2 && p[size_t(x)] <= 0.6) x++;
        const int b = x - 1; // dark run [a, b]
        // Each edge is the first moment (centroid) of the derivative over its
        // side of the stripe: d[i] = p[i+1] - p[i] sits at i + 1/2. For
        // area-sampled pixels this is exact at any pixel phase, and a symmetric
        // blur leaves it unchanged (an extremum-and-parabola fit is biased by
        // up to 0.15 px on these 4 px stripes).
        int mid = a;
        for (int i = a; i <= b; i++)
            if (p[size_t(i)] < p[size_t(mid)]) mid = i;
        const int lo = std::max(0, a - 5), hi = std::min(W - 1, b + 5);
        const double l0 = sp.run_moment(lo, mid, -1), r0 = sp.run_moment(mid, hi, +1);
        const double h = std::clamp(0.45 * (r0 - l0), 1.5, 3.0);
        const double l = sp.refine(l0, h, -1), r = sp.refine(r0, h, +1);
        if (std::isfinite(l) && std::isfinite(r) && r > l) {
            out.push_back({l, r, 0.5 * (l + r), 0, 0});
            edge_h.push_back(h);
            // The spread of each edge's response about its moment: 1/6 px^2 (the pixel's own, on
            // average over the phase) plus the blur's variance, less what the window cuts off.
            auto spread = [&](double e, int sign) {
                const StripeProfile::EdgeMoments m = sp.edge_moments(e, h, sign);
                return m.sw > 0 ? m.sv / m.sw : 0.0;
            };
            edge_var.push_back(0.5 * (spread(l, -1) + spread(r, +1)));
        }
    }
    return out;
}

// The centre: the centroid of the stripe's darkness 1 - p over a window
// [c - H, c + H] centred on the estimate itself (cells weighted by their
// overlap), iterated to its fixed point. For a symmetric stripe this is
// the mean of its two edges, but with a blurred edge it has no pixel-phase
// error: the edge moments above truncate each edge's blurred response and
// err by up to 0.017 px with the phase (blur 0.6 px), the centroid by
// < 0.001 px. H grows until the darkness at the window's ends is under 2 %
// of the stripe's depth, and stops short of the neighbouring stripes.
// A sharp stripe turns this round. Its darkness, integrated by the pixels,
// keeps the stripe's spectrum at 1 cycle/px, and the centroid errs by up to
// 0.011 px with the phase (blur 0 px; 0.006 px at 0.2 px), while each edge's
// response fits in its window and the edge moments are exact. The same
// holds for a blur applied to the finished pixels (a discrete filter keeps
// the pixels' moments). So the centre blends the two by the edges' measured
// spread: the edges' mean below 0.22 px^2 (about 0.23 px of blur), the
// centroid above 0.36 px^2 (about 0.44 px), linear between.
// `var` (optional): each pixel's noise variance; the centre's precision is then propagated through the
// (linearised) moment estimator into .precision.
void stripe_centre(const StripeProfile &sp, const std::vector<double> &line, const std::vector<double> *var,
                   std::vector<StripeObs> &out, size_t k, double edge_h_k, double edge_var_k)
{
    const std::vector<double> &p = sp.p;
    const int W = sp.W;
    StripeObs &o = out[k];
    double c = o.center;
    const double lim =
        std::min(k > 0 ? c - out[k - 1].right : 1e9, k + 1 < out.size() ? out[k + 1].left - c : 1e9);
    auto D = [&](double t) { // linear interpolation of the darkness
        const int i = std::clamp(int(std::floor(t)), 0, W - 2);
        const double f = t - i;
        return 1 - ((1 - f) * p[size_t(i)] + f * p[size_t(i + 1)]);
    };
    const double depth = D(c);
    double H = 0.5 * (o.right - o.left) + 2;
    while (H < 0.5 * (o.right - o.left) + 10 && H + 1 < lim && std::max(D(c - H), D(c + H)) > 0.02 * depth)
        H += 0.5;
    H = std::min(H, lim - 1);
    const int ilo = std::max(0, int(std::floor(c - H - 2))), ihi = std::min(W - 1, int(std::ceil(c + H + 2)));
    auto om = [&](int i, double cc) { // overlap of pixel [i - 1/2, i + 1/2] with the window
        return std::max(0.0, std::min(i + 0.5, cc + H) - std::max(i - 0.5, cc - H));
    };
    double sw = 0;
    for (int it = 0; it < 20; it++) {
        double sx = 0;
        sw = 0;
        for (int i = ilo; i <= ihi; i++) {
            const double wgt = om(i, c) * (1 - p[size_t(i)]);
            sw += wgt;
            sx += wgt * i;
        }
        if (!(sw > 0)) break;
        const double nc = sx / sw;
        const bool done = std::fabs(nc - c) < 1e-9;
        c = nc;
        if (done) break;
    }
    const double alpha = std::clamp((edge_var_k - 0.22) / (0.36 - 0.22), 0.0, 1.0);
    o.center = alpha * c + (1 - alpha) * 0.5 * (o.left + o.right);
    // precision, each pixel's variance through p = line / bg, of the blend of
    //   the centroid: dc/dp_j = -om_j (j - c) / S;
    //   an edge moment e = sum om_i w_i (i + 1/2) / S_e, w_i = sign (p_{i+1} - p_i):
    //   de/dp_j = sign (om_{j-1} (j - 1/2 - e) - om_j (j + 1/2 - e)) / S_e.
    if (var && sw > 0) {
        const double he = edge_h_k;
        const double sl = sp.edge_moments(o.left, he, -1).sw, sr = sp.edge_moments(o.right, he, +1).sw;
        auto edge_grad = [&](double e, double se, int sign, int j) {
            if (!(se > 0)) return 0.0;
            return sign *
                   (sp.cell_overlap(j - 1, e, he) * (j - 0.5 - e) -
                    sp.cell_overlap(j, e, he) * (j + 0.5 - e)) /
                   se;
        };
        const int jlo = std::min(ilo, std::max(0, int(std::floor(o.left - he)) - 1)),
                  jhi = std::max(ihi, std::min(W - 1, int(std::ceil(o.right + he)) + 1));
        double v = 0;
        for (int j = jlo; j <= jhi; j++) {
            const double gc = j >= ilo && j <= ihi ? -om(j, c) * (j - c) / sw : 0.0;
            const double ge =
                alpha < 1 ? 0.5 * (edge_grad(o.left, sl, -1, j) + edge_grad(o.right, sr, +1, j)) : 0.0;
            const double g = alpha * gc + (1 - alpha) * ge;
            const double bgj = line[size_t(j)] / std::max(1e-12, p[size_t(j)]);
            v += g * g * (*var)[size_t(j)] / (bgj * bgj);
        }
        o.precision = std::sqrt(v);
    }
}

// Edges and centres of one line's stripes, each centre with its precision when `var` is given.
std::vector<StripeObs> stripes_of_line(const std::vector<double> &line,
                                       const std::vector<double> *var = nullptr)
{
    const StripeProfile sp(line);
    std::vector<double> edge_h, edge_var;
    std::vector<StripeObs> out = stripe_edges(sp, edge_h, edge_var);
    for (size_t k = 0; k < out.size(); k++) stripe_centre(sp, line, var, out, k, edge_h[k], edge_var[k]);
    return out;
}

} // namespace

std::vector<StripeObs> find_stripes(const Image &img, size_t expected, const std::string &name)
{
    const uint32_t W = img.width, L = img.height;
    if (W < 16 || L < 1) input_error(name, "frame too small for a line-scan frame");
    std::vector<double> mean(W, 0.0);
    std::vector<std::vector<StripeObs>> per_line;
    for (uint32_t y = 0; y < L; y++) {
        std::vector<double> line(W);
        for (uint32_t x = 0; x < W; x++) {
            line[x] = img.at(x, y);
            mean[x] += line[x] / L;
        }
        per_line.push_back(stripes_of_line(line));
    }
    // each pixel's noise variance in the mean line, from the line-to-line scatter
    std::vector<double> var(W, 0.0);
    if (L >= 2) {
        for (uint32_t y = 0; y < L; y++)
            for (uint32_t x = 0; x < W; x++) {
                const double d = img.at(x, y) - mean[x];
                var[x] += d * d / (double(L - 1) * L);
            }
    }
    std::vector<StripeObs> s = stripes_of_line(mean, L >= 2 ? &var : nullptr);
    if (expected && s.size() != expected)
        input_error(name, "sees " + std::to_string(s.size()) + " stripes, the pattern has " +
                              std::to_string(expected) + " (every stripe must be in view in every frame)");
    // precision from the line-to-line scatter of each stripe's centre
    for (auto &o : s) {
        std::vector<double> c;
        for (const auto &pl : per_line)
            for (const auto &q : pl)
                if (std::fabs(q.center - o.center) < 1.0) c.push_back(q.center);
        if (c.size() >= 2) {
            double m = 0, v = 0;
            for (double t : c) m += t / double(c.size());
            for (double t : c) v += (t - m) * (t - m) / double(c.size() - 1);
            o.sigma = std::sqrt(v / double(c.size()));
        }
    }
    return s;
}

// ---- exact features ----------------------------------------------------------------

ScanLine exact_features(const Pattern &p, const std::vector<StripeObs> &obs)
{
    const size_t n = p.stripes.size();
    std::vector<size_t> vert, diag;
    for (size_t i = 0; i < n; i++) (p.stripes[i][0] == p.stripes[i][1] ? vert : diag).push_back(i);
    if (vert.size() < 3 || diag.size() < 2)
        throw std::runtime_error("exact features need at least 3 vertical and 2 diagonal stripes");
    // 1D projectivity x = (h0 u + h1) / (h2 u + 1) from the vertical stripes (x known exactly)
    Eigen::MatrixXd A(long(vert.size()), 3);
    Eigen::VectorXd bv(long(vert.size()));
    const double us = 1000.0; // conditioning: u in thousands of px
    for (size_t k = 0; k < vert.size(); k++) {
        const double u = obs[vert[k]].center / us, x = p.stripes[vert[k]][0];
        A(long(k), 0) = u;
        A(long(k), 1) = 1;
        A(long(k), 2) = -x * u;
        bv(long(k)) = x;
    }
    const Eigen::Vector3d h = linalg::least_squares(A, bv);
    auto x_of = [&](double u) {
        u /= us;
        return (h(0) * u + h(1)) / (h(2) * u + 1);
    };
    // diagonal crossings: x from the projectivity, y from the stripe's own line
    Eigen::MatrixXd B(long(diag.size()), 2);
    Eigen::VectorXd yv(long(diag.size()));
    for (size_t k = 0; k < diag.size(); k++) {
        const auto &s = p.stripes[diag[k]];
        const double x = x_of(obs[diag[k]].center), y = p.height * (x - s[0]) / (s[1] - s[0]);
        B(long(k), 0) = 1;
        B(long(k), 1) = x;
        yv(long(k)) = y;
    }
    const Eigen::Vector2d ab = linalg::least_squares(B, yv);
    ScanLine sl;
    sl.a = ab(0);
    sl.b = ab(1);
    for (size_t i = 0; i < n; i++) {
        const auto &s = p.stripes[i];
        // the stripe's centre line meets y = a + b x: x = s0 + (s1 - s0) y / H
        const double g = (s[1] - s[0]) / p.height, x = (s[0] + g * sl.a) / (1 - g * sl.b);
        sl.xy.push_back({x, sl.a + sl.b * x});
    }
    return sl;
}

ScanLine paper_features(const Pattern &p, const std::vector<StripeObs> &obs)
{
    const size_t n = p.stripes.size();
    auto vertical = [&](size_t i) { return p.stripes[i][0] == p.stripes[i][1]; };
    std::vector<size_t> diag;
    std::vector<std::array<double, 2>> dxy;
    for (size_t i = 0; i < n; i++) {
        if (vertical(i)) continue;
        long l = long(i) - 1, r = long(i) + 1;
        while (l >= 0 && !vertical(size_t(l))) l--;
        while (r < long(n) && !vertical(size_t(r))) r++;
        if (l < 0 || r >= long(n))
            throw std::runtime_error("paper features need every diagonal stripe between two vertical stripes "
                                     "(stripe " +
                                     std::to_string(i) + ")");
        // eq. 3: the pattern distances are in the ratio of the image distances
        const double rho =
            (obs[i].center - obs[size_t(l)].center) / (obs[size_t(r)].center - obs[size_t(l)].center);
        const double xl = p.stripes[size_t(l)][0], xr = p.stripes[size_t(r)][0];
        const double x = xl + rho * (xr - xl);
        const auto &s = p.stripes[i];
        diag.push_back(i);
        dxy.push_back({x, p.height * (x - s[0]) / (s[1] - s[0])});
    }
    if (diag.empty()) throw std::runtime_error("paper features need at least one diagonal stripe");
    ScanLine sl;
    if (diag.size() == 1)
        sl.a = dxy[0][1];
    else {
        Eigen::MatrixXd B(long(diag.size()), 2);
        Eigen::VectorXd yv(long(diag.size()));
        for (size_t k = 0; k < diag.size(); k++) {
            B(long(k), 0) = 1;
            B(long(k), 1) = dxy[k][0];
            yv(long(k)) = dxy[k][1];
        }
        const Eigen::Vector2d ab = linalg::least_squares(B, yv);
        sl.a = ab(0);
        sl.b = ab(1);
    }
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        if (!vertical(i))
            sl.xy.push_back(dxy[k++]);
        else
            sl.xy.push_back({p.stripes[i][0], sl.a + sl.b * p.stripes[i][0]});
    }
    return sl;
}

// ---- the model ---------------------------------------------------------------------

namespace
{
// d = {k1, k2}, p = {p2}
template <class T> T distort_u(const T &x, const T &f, const T &u0, const T *d, const T *p)
{
    const T r2 = x * x;
    return u0 + f * (x * (T(1) + d[0] * r2 + d[1] * r2 * r2) + T(3) * p[0] * r2);
}
} // namespace

double LineScanModel::project(const std::array<double, 3> &X) const
{
    const double xc = R[0] * X[0] + R[1] * X[1] + R[2] * X[2] + T[0];
    const double zc = R[6] * X[0] + R[7] * X[1] + R[8] * X[2] + T[2];
    const double d[2] = {k1, k2};
    return distort_u(xc / zc, f, u0, d, &p2);
}
double LineScanModel::plane_distance(const std::array<double, 3> &X) const
{
    return R[3] * X[0] + R[4] * X[1] + R[5] * X[2] + T[1];
}

namespace
{

// One stripe crossing: the stripe's centre line at its stage position, cut by
// the camera's view plane, projected and distorted (the generative model).
struct CrossingCost {
    double x0, x1, H, tx, ty, tz, u, wt = 1; // wt: relative weight, mean sigma / this crossing's sigma
    template <class Tp>
    bool operator()(const Tp *intr, const Tp *aa, const Tp *t, const Tp *dist, const Tp *tan, Tp *res) const
    {
        // line L(s) = (x0 + tx + (x1 - x0) s, H s + ty, tz), s in [0, 1]
        const Tp P0[3] = {Tp(x0 + tx), Tp(ty), Tp(tz)}, Dv[3] = {Tp(x1 - x0), Tp(H), Tp(0)};
        Tp c0[3], cd[3];
        ceres::AngleAxisRotatePoint(aa, P0, c0);
        ceres::AngleAxisRotatePoint(aa, Dv, cd);
        for (int k = 0; k < 3; k++) c0[k] += t[k];
        // view plane: camera y = 0
        const Tp s = -c0[1] / cd[1];
        const Tp xc = c0[0] + s * cd[0], zc = c0[2] + s * cd[2];
        res[0] = (distort_u(xc / zc, intr[0], intr[1], dist, tan) - Tp(u)) * wt;
        return true;
    }
};

// Wang 2014's objective (eq. 25): a feature's world point, projected. Alone it
// is degenerate (the points are all in the view plane, docs/geometry.md §2), so a second
// residual holds the view plane to the points: the point's offset from the
// line in the image, f Yc / Zc, px.
struct PointCost {
    double X, Y, Z, u, wt = 1;
    template <class Tp>
    bool operator()(const Tp *intr, const Tp *aa, const Tp *t, const Tp *dist, const Tp *tan, Tp *res) const
    {
        const Tp P[3] = {Tp(X), Tp(Y), Tp(Z)};
        Tp c[3];
        ceres::AngleAxisRotatePoint(aa, P, c);
        for (int k = 0; k < 3; k++) c[k] += t[k];
        res[0] = (distort_u(c[0] / c[2], intr[0], intr[1], dist, tan) - Tp(u)) * wt;
        res[1] = intr[0] * c[1] / c[2];
        return true;
    }
};

struct Obs3 {
    size_t frame, stripe;
    double u, X, Y, Z; // image u, world crossing (from the features)
    double sigma;      // the stripe's measured precision (line-to-line scatter), px
};

struct LinearSolution {
    double f = 0, u0 = 0;
    Eigen::Matrix3d R;
    Eigen::Vector3d T;
};

// The well-posed linear solve (docs/geometry.md §2): the view plane fitted to the
// points, the 5-DOF 1D homography in the plane's coordinates, decomposed into
// f, u0, R, T. `u` overrides the observations' u (the paper's iteration).
LinearSolution solve_view_plane(const std::vector<Obs3> &obs, const std::vector<double> &u,
                                const std::string &name)
{
    const size_t n = obs.size();
    Eigen::Vector3d O = Eigen::Vector3d::Zero();
    for (const auto &o : obs) O += Eigen::Vector3d(o.X, o.Y, o.Z) / double(n);
    Eigen::MatrixXd C(long(n), 3);
    for (size_t k = 0; k < n; k++) C.row(long(k)) = Eigen::Vector3d(obs[k].X, obs[k].Y, obs[k].Z) - O;
    const linalg::Svd ps = linalg::svd(C);
    const Eigen::Vector3d e1 = ps.V.col(0), e2 = ps.V.col(1);
    if (ps.s(1) < 1e-6 * ps.s(0))
        throw std::runtime_error(name + ": the crossings lie on a line; move the stage in depth too");
    // u = (m11 p + m12 q + m13) / (m21 p + m22 q + m23), m23 = 1 after scaling
    Eigen::MatrixXd Hm(long(n), 5);
    Eigen::VectorXd hb(static_cast<long>(n));
    const double sc = 100.0;
    for (size_t k = 0; k < n; k++) {
        const Eigen::Vector3d d = Eigen::Vector3d(obs[k].X, obs[k].Y, obs[k].Z) - O;
        const double pp = d.dot(e1) / sc, qq = d.dot(e2) / sc, uk = u[k];
        Hm.row(long(k)) << pp, qq, 1, -uk * pp, -uk * qq;
        hb(long(k)) = uk;
    }
    const Eigen::VectorXd hv = linalg::least_squares(Hm, hb);
    // rows of M in plane units (mm): row2 = (r3.e1, r3.e2, r3.O + Tz) * s
    const Eigen::Vector3d row1(hv(0) / sc, hv(1) / sc, hv(2)), row2(hv(3) / sc, hv(4) / sc, 1.0);
    double s = std::hypot(row2(0), row2(1));
    Eigen::Vector2d r3p(row2(0) / s, row2(1) / s);
    double tz_plus = row2(2) / s; // r3.O + Tz: the depth of the points' centroid
    if (tz_plus < 0) {            // points in front of the camera: flip the overall sign
        s = -s;
        r3p = -r3p;
        tz_plus = -tz_plus;
    }
    const Eigen::Vector2d m1(row1(0) / s, row1(1) / s);
    LinearSolution L;
    L.u0 = m1.dot(r3p);
    const Eigen::Vector2d fr1 = m1 - L.u0 * r3p;
    L.f = fr1.norm();
    const Eigen::Vector2d r1p = fr1 / L.f;
    const Eigen::Vector3d r1 = r1p(0) * e1 + r1p(1) * e2, r3 = r3p(0) * e1 + r3p(1) * e2, r2 = r3.cross(r1);
    L.R.row(0) = r1;
    L.R.row(1) = r2;
    L.R.row(2) = r3;
    L.T = Eigen::Vector3d((row1(2) / s - L.u0 * tz_plus) / L.f - r1.dot(O), -r2.dot(O), tz_plus - r3.dot(O));
    return L;
}

// Wang 2014's Fig. 3: alternate the linear solve on corrected positions and a
// linear least-squares fit of eq. 11 to the back-projection errors (eq. 9),
// until the corrections stop changing. x = (u' - u0) / f is the normalised
// coordinate, so eq. 11 reads du = f [x (k0 x^2 + k1 x^4) + 3 p x^2] with
// v_d = 0 (dimensionless k0, k1, p; Wang 2014 mixes pixel and normalised units).
LinearSolution paper_iteration(const std::vector<Obs3> &obs, const std::string &name, double dist[2],
                               double *tan, int *iterations, double *last_change)
{
    const size_t n = obs.size();
    std::vector<double> uc(n), delta(n, 0.0);
    for (size_t k = 0; k < n; k++) uc[k] = obs[k].u;
    LinearSolution L;
    dist[0] = dist[1] = *tan = 0;
    int it = 0;
    for (; it < 200; it++) {
        L = solve_view_plane(obs, uc, name);
        Eigen::MatrixXd A(long(n), 3);
        Eigen::VectorXd b(static_cast<long>(n));
        for (size_t k = 0; k < n; k++) {
            const Eigen::Vector3d c = L.R * Eigen::Vector3d(obs[k].X, obs[k].Y, obs[k].Z) + L.T;
            const double x = c(0) / c(2), up = L.u0 + L.f * x; // eq. 8
            A.row(long(k)) << L.f * x * x * x, L.f * x * x * x * x * x, 3 * L.f * x * x;
            b(long(k)) = obs[k].u - up; // eq. 9, against the observed u
        }
        const Eigen::Vector3d d = linalg::least_squares(A, b);
        double change = 0;
        for (size_t k = 0; k < n; k++) {
            const double dk = A.row(long(k)).dot(d);
            change = std::max(change, std::fabs(dk - delta[k]));
            delta[k] = dk;
            uc[k] = obs[k].u - dk;
        }
        dist[0] = d(0);
        dist[1] = d(1);
        *tan = d(2);
        *last_change = change;
        if (change < 1e-7) break;
    }
    *iterations = std::min(it + 1, 200);
    return solve_view_plane(obs, uc, name);
}

// x with distort_u(x) = u (Newton, from the undistorted guess)
double undistort_x(double u, double f, double u0, const double *d, const double *p)
{
    double x = (u - u0) / f;
    for (int i = 0; i < 20; i++) {
        const double r2 = x * x, g = distort_u(x, f, u0, d, p) - u;
        const double dg = f * (1 + 3 * d[0] * r2 + 5 * d[1] * r2 * r2 + 6 * p[0] * x);
        x -= g / dg;
        if (std::fabs(g) < 1e-12) break;
    }
    return x;
}

} // namespace

CalibReport calibrate_linescan(const FrameSet &fs, const CalibOptions &o)
{
    Progress pr("linescan: stripes of frame", fs.frames.size(), o.progress);
    std::vector<FrameObs> fo;
    int width = 0;
    for (size_t fi = 0; fi < fs.frames.size(); fi++) {
        const ScanFrame &fr = fs.frames[fi];
        const Image img = load_image(fr.image);
        if (width && int(img.width) != width)
            input_error(fr.image, "is " + std::to_string(img.width) + " px wide, the other frames " +
                                      std::to_string(width));
        width = int(img.width);
        fo.push_back({find_stripes(img, fs.pattern.stripes.size(), fr.image)});
        pr.update(fi + 1);
    }
    pr.done();
    return calibrate_linescan_obs(fs, fo, width, o);
}

namespace
{

// Every stripe crossing of every frame as a world point (the features, exact or Wang 2014's) with its
// image u and precision; the mean scan tilt and per-stripe precision go to the report.
std::vector<Obs3> crossings(const FrameSet &fs, const std::vector<FrameObs> &fo, const std::string &features,
                            CalibReport &rep)
{
    const Pattern &pat = fs.pattern;
    std::vector<Obs3> obs;
    std::vector<double> sig(pat.stripes.size(), 0.0);
    double tilt = 0;
    for (size_t fi = 0; fi < fs.frames.size(); fi++) {
        const ScanFrame &fr = fs.frames[fi];
        const std::vector<StripeObs> &st = fo[fi].stripes;
        if (st.size() != pat.stripes.size())
            input_error(fr.image, "sees " + std::to_string(st.size()) + " stripes, the pattern has " +
                                      std::to_string(pat.stripes.size()));
        const ScanLine sl = features == "exact" ? exact_features(pat, st) : paper_features(pat, st);
        tilt += std::atan(sl.b) * 180 / M_PI / double(fs.frames.size());
        for (size_t i = 0; i < st.size(); i++) {
            obs.push_back({fi, i, st[i].center, sl.xy[i][0] + fr.stage_mm[0], sl.xy[i][1] + fr.stage_mm[1],
                           fr.stage_mm[2], st[i].sigma});
            sig[i] += st[i].sigma / double(fs.frames.size());
            obs.back().sigma = st[i].precision;
        }
    }
    rep.scan_tilt_deg = tilt;
    rep.stripe_sigma_px = sig;
    return obs;
}

// Wang 2014's DLT (eq. 4): u (l5 X + l6 Y + l7 Z + 1) = l1 X + l2 Y + l3 Z + l4; its rank on these
// points, with a warning when it is degenerate (docs/geometry.md §2).
void dlt_rank(const std::vector<Obs3> &obs, CalibReport &rep)
{
    const size_t n = obs.size();
    Eigen::MatrixXd A(long(n), 8);
    for (size_t k = 0; k < n; k++) {
        const Obs3 &q = obs[k];
        A.row(long(k)) << q.X, q.Y, q.Z, 1, -q.u * q.X, -q.u * q.Y, -q.u * q.Z, -q.u;
    }
    // column scaling for a meaningful rank
    Eigen::VectorXd cs = A.colwise().norm().transpose();
    for (long c = 0; c < 8; c++) A.col(c) /= std::max(cs(c), 1e-12);
    const Eigen::VectorXd sv = linalg::singular_values(A);
    for (long i = 0; i < sv.size(); i++) rep.dlt_singular.push_back(sv(i));
    // Significant singular values of the column-scaled system: a full 7-parameter
    // DLT shows 7 (the 8th, its solution, ~0); points in one plane show 5, then a
    // gap of ~3 decades down to the noise (POV-Ray sample: 0.127 -> 1.8e-4).
    int rank = 0;
    for (long i = 0; i < sv.size(); i++)
        if (sv(i) > 1e-3 * sv(0)) rank++;
    // Rank 5 is what every valid session gives (its points lie in the view plane; docs/geometry.md §2, which
    // is why the solve is the view plane and a 5-DOF 1D homography): reported in the summary and the JSON
    // (dlt_rank), not as a warning on every run (issue 22).
    rep.dlt_rank = std::min(rank, 7);
}

// The refinement's state: the parameter blocks Ceres works on and its problem over every crossing.
struct Refinement {
    const FrameSet &fs;
    const std::string &features, &distortion;
    double intr[2], t[3], aa[3], dist[2] = {0, 0}, tan = 0;
    double vn = 0; // mean variance of the crossings' measured precision
    bool have_noise = true;
    ceres::Problem prob;

    Refinement(const FrameSet &f, const std::string &feat, const std::string &dis, const LinearSolution &L,
               const double d[2], double p)
        : fs(f), features(feat),
          distortion(dis), intr{L.f, L.u0}, t{L.T(0), L.T(1), L.T(2)}, dist{d[0], d[1]}, tan(p)
    {
        double Rc[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) Rc[3 * j + i] = L.R(i, j); // column-major for Ceres
        ceres::RotationMatrixToAngleAxis(Rc, aa);
    }
    // the crossing's residual at the current parameters, px
    double residual(const Obs3 &q) const
    {
        double r[2];
        if (features == "exact") {
            const auto &st = fs.pattern.stripes[q.stripe];
            const ScanFrame &fr = fs.frames[q.frame];
            CrossingCost{st[0],          st[1], fs.pattern.height, fr.stage_mm[0], fr.stage_mm[1],
                         fr.stage_mm[2], q.u}(intr, aa, t, dist, &tan, r);
        } else
            PointCost{q.X, q.Y, q.Z, q.u}(intr, aa, t, dist, &tan, r);
        return r[0];
    }
    // Each crossing weighted by its measured precision (relative weights: the residuals stay in px, the
    // covariance is scaled by the mean variance): the least-squares estimate whose covariance is
    // (J^T S^-1 J)^-1. Huber loss.
    void build(const std::vector<Obs3> &obs)
    {
        const double n = double(obs.size());
        for (const auto &q : obs) {
            vn += q.sigma * q.sigma / n;
            if (!(q.sigma > 0)) have_noise = false;
        }
        for (const auto &q : obs) {
            const double w = have_noise ? std::sqrt(vn) / q.sigma : 1.0;
            ceres::CostFunction *cost;
            if (features == "exact") {
                const auto &st = fs.pattern.stripes[q.stripe];
                const ScanFrame &fr = fs.frames[q.frame];
                cost = new ceres::AutoDiffCostFunction<CrossingCost, 1, 2, 3, 3, 2, 1>(new CrossingCost{
                    st[0], st[1], fs.pattern.height, fr.stage_mm[0], fr.stage_mm[1], fr.stage_mm[2], q.u, w});
            } else
                cost = new ceres::AutoDiffCostFunction<PointCost, 2, 2, 3, 3, 2, 1>(
                    new PointCost{q.X, q.Y, q.Z, q.u, w});
            prob.AddResidualBlock(cost, new ceres::HuberLoss(0.5), intr, aa, t, dist, &tan);
        }
        // The tangential term 3 p x^2 is, to first order, an in-plane rotation of
        // the camera plus a shift of u0 (x -> x + d + d x^2): a line camera cannot
        // tell them apart, so only Wang 2014's model carries p (docs/linescan.md).
        if (distortion == "none") prob.SetParameterBlockConstant(dist);
        if (distortion != "paper") prob.SetParameterBlockConstant(&tan);
    }
    LineScanModel model(int width) const
    {
        LineScanModel m;
        m.width = width;
        m.f = intr[0];
        m.u0 = intr[1];
        m.distortion = distortion;
        m.k1 = dist[0];
        m.k2 = dist[1];
        m.p2 = tan;
        double Rc[9];
        ceres::AngleAxisToRotationMatrix(aa, Rc);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) m.R[size_t(3 * i + j)] = Rc[3 * j + i];
        for (int k = 0; k < 3; k++) m.T[size_t(k)] = t[k];
        return m;
    }
};

// Residual RMS, worst and outliers (beyond 5 MAD or 0.05 px); returns the sum of squares.
double residual_stats(const Refinement &rf, const std::vector<Obs3> &obs, CalibReport &rep)
{
    std::vector<double> res;
    double s2 = 0;
    for (const auto &q : obs) {
        const double r = rf.residual(q);
        res.push_back(r);
        s2 += r * r;
        rep.worst = std::max(rep.worst, std::fabs(r));
    }
    rep.points = int(obs.size());
    rep.rms = std::sqrt(s2 / double(obs.size()));
    std::vector<double> a(res.size());
    for (size_t i = 0; i < res.size(); i++) a[i] = std::fabs(res[i]);
    std::nth_element(a.begin(), a.begin() + long(a.size() / 2), a.end());
    const double mad = 1.4826 * a[a.size() / 2];
    for (double r : res)
        if (std::fabs(r) > std::max(5 * mad, 0.05)) rep.outliers++;
    return s2;
}

// The projection uncertainty across the line at the target's mean depth, from covariance Cm (p x p,
// already scaled), by central differences of u through the parameter vector.
void line_uncertainty(const Refinement &rf, const std::vector<Obs3> &obs, const Eigen::MatrixXd &Cm,
                      int width, CalibReport &rep)
{
    const int p = int(Cm.rows());
    double zbar = 0;
    for (const auto &q : obs) {
        double X[3] = {q.X, q.Y, q.Z}, c[3];
        ceres::AngleAxisRotatePoint(rf.aa, X, c);
        zbar += (c[2] + rf.t[2]) / double(obs.size());
    }
    rep.mean_depth_mm = zbar;
    double pv[11];
    std::copy(rf.intr, rf.intr + 2, pv);
    std::copy(rf.aa, rf.aa + 3, pv + 2);
    std::copy(rf.t, rf.t + 3, pv + 5);
    std::copy(rf.dist, rf.dist + 2, pv + 8);
    pv[10] = rf.tan;
    auto u_of = [&](const double *q, const double *Xw) {
        double c[3];
        ceres::AngleAxisRotatePoint(q + 2, Xw, c);
        for (int k = 0; k < 3; k++) c[k] += q[5 + k];
        return distort_u(c[0] / c[2], q[0], q[1], q + 8, q + 10);
    };
    const int K = 17;
    for (int i = 0; i < K; i++) {
        const double u = double(width - 1) * i / (K - 1);
        const double x = undistort_x(u, rf.intr[0], rf.intr[1], rf.dist, &rf.tan);
        // the camera point (x zbar, 0, zbar) in the world: R^T (Xc - T)
        double Xc[3] = {x * zbar - rf.t[0], -rf.t[1], zbar - rf.t[2]}, Xw[3],
               na[3] = {-rf.aa[0], -rf.aa[1], -rf.aa[2]};
        ceres::AngleAxisRotatePoint(na, Xc, Xw);
        Eigen::RowVectorXd J(p);
        for (int k = 0; k < p; k++) {
            double a[11], b[11];
            std::copy(pv, pv + 11, a);
            std::copy(pv, pv + 11, b);
            const double h = 1e-6 * std::max(1.0, std::fabs(pv[k]));
            a[k] += h;
            b[k] -= h;
            J(k) = (u_of(a, Xw) - u_of(b, Xw)) / (2 * h);
        }
        rep.uncertainty_u.push_back(u);
        rep.uncertainty_sigma_px.push_back(std::sqrt(std::max(0.0, double(J * Cm * J.transpose()))));
    }
}

// 1 sigma of every free parameter, from the measured feature noise (as mrcal propagates its input
// noise) and, beside it, scaled by the residual; where the residual exceeds what the noise explains,
// the difference is systematic and is said so. Then the projection uncertainty across the line.
void covariance(Refinement &rf, const std::vector<Obs3> &obs, double s2, int width, CalibReport &rep)
{
    const size_t n = obs.size();
    const std::string &distortion = rf.distortion;
    const bool free_dist = distortion != "none", free_tan = distortion == "paper";
    const int p = 8 + (free_dist ? 2 : 0) + (free_tan ? 1 : 0);
    const double s2r = s2 / double(std::max<size_t>(1, n - size_t(p)));
    rep.feature_noise_px = rf.have_noise ? std::sqrt(rf.vn) : NAN;
    const double scale2 = rf.have_noise ? rf.vn : s2r;
    rep.sigma_basis = rf.have_noise ? "feature noise" : "residual";
    if (rf.have_noise) {
        const double expect = std::sqrt(rf.vn * (1 - double(p) / double(n)));
        if (rep.rms > 1.5 * expect)
            rep.warnings.push_back(
                "the residual (" + sig3(rep.rms) + " px rms) is " + sig3(rep.rms / expect) +
                " times what the feature noise explains (" + sig3(expect) +
                " px): systematic feature or model errors of about " +
                sig3(std::sqrt(std::max(0.0, rep.rms * rep.rms - expect * expect))) +
                " px; the 1 sigma from the noise leaves them out, sigma_residual counts them as random");
    }
    rep.names = {"f_px", "u0_px", "rx_rad", "ry_rad", "rz_rad", "Tx_mm", "Ty_mm", "Tz_mm"};
    rep.values = {rf.intr[0], rf.intr[1], rf.aa[0], rf.aa[1], rf.aa[2], rf.t[0], rf.t[1], rf.t[2]};
    if (free_dist) {
        if (distortion == "paper")
            rep.names.insert(rep.names.end(), {"k0", "k1", "p"});
        else
            rep.names.insert(rep.names.end(), {"k1", "k2"});
        rep.values.insert(rep.values.end(), {rf.dist[0], rf.dist[1]});
        if (free_tan) rep.values.push_back(rf.tan);
    }
    rep.sigma.assign(rep.values.size(), NAN);
    rep.sigma_residual.assign(rep.values.size(), NAN);
    std::vector<const double *> blocks = {rf.intr, rf.aa, rf.t};
    if (free_dist) blocks.push_back(rf.dist);
    if (free_tan) blocks.push_back(&rf.tan);
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double *, const double *>> pairs;
    for (size_t i = 0; i < blocks.size(); i++)
        for (size_t j = i; j < blocks.size(); j++) pairs.push_back({blocks[i], blocks[j]});
    Eigen::MatrixXd Cm(p, p);
    if (!(cov.Compute(pairs, &rf.prob) && cov.GetCovarianceMatrix(blocks, Cm.data()))) {
        rep.warnings.push_back(
            "covariance is rank-deficient: some parameters are not determined by this data");
        return;
    }
    // row-major and symmetric: the layout does not matter
    for (int i = 0; i < p; i++) {
        rep.sigma[size_t(i)] = std::sqrt(std::max(0.0, Cm(i, i) * scale2));
        rep.sigma_residual[size_t(i)] = std::sqrt(std::max(0.0, Cm(i, i) * s2r));
    }
    Cm *= scale2;
    line_uncertainty(rf, obs, Cm, width, rep);
}

// Minimum data (docs/linescan.md, "What it refuses"): the virtual target needs the pattern at two or more
// depths. Every crossing lies in the view plane; if they also lie on one line of it (the stage moved only
// within the pattern's plane), the line camera's f and pose are not determined.
void check_geometry(const FrameSet &fs, const std::vector<Obs3> &obs)
{
    std::vector<std::array<double, 3>> pos;
    for (const auto &q : obs) {
        const auto &sp = fs.frames[q.frame].stage_mm;
        if (std::find(pos.begin(), pos.end(), sp) == pos.end()) pos.push_back(sp);
    }
    if (pos.size() < 2)
        throw std::runtime_error(fs.path + ": every frame is at one stage position (" +
                                 std::to_string(pos[0][0]) + ", " + std::to_string(pos[0][1]) + ", " +
                                 std::to_string(pos[0][2]) +
                                 " mm): the virtual target needs the pattern at 2 or more depths; add frames "
                                 "with the stage moved along the pattern's normal (stage z)");
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto &q : obs) c += Eigen::Vector3d(q.X, q.Y, q.Z) / double(obs.size());
    Eigen::MatrixXd P(long(obs.size()), 3);
    for (size_t k = 0; k < obs.size(); k++)
        P.row(long(k)) = (Eigen::Vector3d(obs[k].X, obs[k].Y, obs[k].Z) - c).transpose();
    const Eigen::VectorXd sv = linalg::singular_values(P);
    // sv(1) / sqrt(n): the rms distance of the crossings from their best line, mm
    const double off_line_mm = sv(1) / std::sqrt(double(obs.size()));
    if (!(sv(1) > 1e-3 * sv(0)))
        throw std::runtime_error(
            fs.path + ": every crossing lies on one line of the view plane (" + std::to_string(off_line_mm) +
            " mm rms off it): the stage never moved the pattern along its normal, so f and the pose are not "
            "determined; add frames at 2 or more depths (stage z), as far apart as the depth of field "
            "allows");
}

// One solve on these crossings: the linear start (the view plane and a 1D homography, or Wang 2014's Fig. 3
// iteration), then the refinement on the stripe image positions (Ceres, Huber loss): the generative model
// with exact features, Wang 2014's point objective (eq. 25) with its features. Wang 2014's distortion
// (Fig. 3) is not refined. The solve's own warnings go to `warn`.
std::unique_ptr<Refinement> solve(const FrameSet &fs, const std::vector<Obs3> &obs, const CalibOptions &o,
                                  CalibReport &rep, std::vector<std::string> &warn)
{
    const size_t n = obs.size();
    std::vector<double> u_obs(n);
    for (size_t k = 0; k < n; k++) u_obs[k] = obs[k].u;
    double dist[2] = {0, 0}, tan = 0, paper_change = 0;
    const LinearSolution L = o.distortion == "paper" ? paper_iteration(obs, fs.path, dist, &tan,
                                                                       &rep.paper_iterations, &paper_change)
                                                     : solve_view_plane(obs, u_obs, fs.path);
    auto rf = std::make_unique<Refinement>(fs, o.features, o.distortion, L, dist, tan);
    rf->build(obs);
    if (o.distortion != "paper") {
        // under a second for real work; 120 s bounds any input
        const ceres::Solver::Options opt = bounded_solver(ceres::DENSE_QR, 200, 120, 1e-14, 1e-16);
        ceres::Solver::Summary sum;
        ceres::Solve(opt, &rf->prob, &sum);
        if (sum.termination_type != ceres::CONVERGENCE)
            warn.push_back("refinement did not converge: " + sum.message);
    } else
        warn.push_back(
            "--distortion paper: Wang 2014's Fig. 3 iteration, " +
            (paper_change < 1e-7 ? "converged in " + std::to_string(rep.paper_iterations) + " iterations"
                                 : "not converged after " + std::to_string(rep.paper_iterations) +
                                       " iterations (last change " + std::to_string(paper_change) + " px)") +
            "; not a joint least-squares minimum, and its p moves with u0 (a line camera cannot separate "
            "them); 1 sigma evaluated at its solution");
    return rf;
}

// The frame whose residual stands out most from the others', if one does: an rms over 0.1 px and over 10
// times the median frame's. Its rms and the median go to *rms, *median.
long outlier_frame(const Refinement &rf, const std::vector<Obs3> &obs, size_t frames, double *rms,
                   double *median)
{
    std::vector<double> s2(frames, 0.0), cnt(frames, 0.0), fr;
    std::vector<long> idx; // the frame of each entry of fr (frames left out have no crossings)
    for (const auto &q : obs) {
        const double r = rf.residual(q);
        s2[q.frame] += r * r;
        cnt[q.frame] += 1;
    }
    for (size_t i = 0; i < frames; i++)
        if (cnt[i] > 0) {
            fr.push_back(std::sqrt(s2[i] / cnt[i]));
            idx.push_back(long(i));
        }
    const long k = standout(fr, 0.1, 10, median);
    *rms = *std::max_element(fr.begin(), fr.end());
    return k < 0 ? -1 : idx[size_t(k)];
}

} // namespace

// Acceptance: what a model must show to be written (docs/linescan.md, What it refuses): the rms bound, at
// most 10 % outlier crossings, and f determined to 1 % (Wang 2014's paper model exempt: its p and u0 are
// inseparable by construction). Throws naming the frames file.
void accept_model(const FrameSet &fs, const CalibReport &rep, const CalibOptions &o)
{
    char msg[400];
    if (!(rep.rms <= o.max_rms_px)) {
        std::snprintf(
            msg, sizeof msg,
            ": the model leaves %.4g px rms (over %.3g px, worst %.4g px): the frames do not fit one "
            "line camera; check pattern.json's dimensions (mm), the stage_mm units and axes, and "
            "that every frame shows the whole pattern",
            rep.rms, o.max_rms_px, rep.worst);
        throw std::runtime_error(fs.path + msg);
    }
    if (double(rep.outliers) > 0.1 * double(rep.points)) {
        std::snprintf(msg, sizeof msg,
                      ": %d of %d crossings are outliers (over 10 %%): the stripes are not measured reliably "
                      "or the model does not fit; see the worst frames with --json",
                      rep.outliers, rep.points);
        throw std::runtime_error(fs.path + msg);
    }
    // conditioning: the covariance exists (Wang 2014's p and u0 are inseparable by construction, so its
    // model is exempt) and f is known to 1 %
    if (o.distortion != "paper" && !(rep.sigma[0] <= 0.01 * std::fabs(rep.model.f))) {
        std::snprintf(msg, sizeof msg,
                      ": the data do not determine the camera (1 sigma of f %.4g px of %.6g): add frames at "
                      "more depths and across the whole line",
                      rep.sigma[0], rep.model.f);
        throw std::runtime_error(fs.path + msg);
    }
}

CalibReport calibrate_linescan_obs(const FrameSet &fs, const std::vector<FrameObs> &fo, int width,
                                   const CalibOptions &o)
{
    const std::string &distortion = o.distortion, &features = o.features;
    if (distortion != "none" && distortion != "radial" && distortion != "paper")
        throw std::runtime_error("--distortion must be none, radial or paper (got \"" + distortion + "\")");
    if (features != "exact" && features != "paper")
        throw std::runtime_error("--features must be exact or paper (got \"" + features + "\")");
    if (fo.size() != fs.frames.size())
        throw std::runtime_error(fs.path + ": observations do not match frames");
    CalibReport rep;
    rep.features = features;
    std::vector<Obs3> obs = crossings(fs, fo, features, rep);
    const size_t nf = fs.frames.size();

    // The robust solve: a frame whose residual stands out from the others' is left out and named, and the
    // solve repeated without it, up to max_rejected_share of the frames.
    std::unique_ptr<Refinement> rf;
    std::vector<std::string> warn;
    for (;;) {
        if (obs.size() < 12)
            throw std::runtime_error(fs.path + ": too few stripe crossings (" + std::to_string(obs.size()) +
                                     "; 12 or more, on 2 or more depths)");
        check_geometry(fs, obs);
        warn.clear();
        rf = solve(fs, obs, o, rep, warn);
        double r = 0, med = 0;
        const long bad = outlier_frame(*rf, obs, nf, &r, &med);
        if (bad < 0) break;
        char why[200];
        std::snprintf(
            why, sizeof why,
            "residual %.4g px rms, %.3g times the median frame's (%.4g px): its stage position or its "
            "stripes disagree with the other frames",
            r, r / std::max(med, 1e-12), med);
        rep.rejected.push_back({size_t(bad), fs.frames[size_t(bad)].image, why, r});
        if (double(rep.rejected.size()) > o.max_rejected_share * double(nf)) {
            std::string list;
            for (const auto &x : rep.rejected) list += "\n  " + x.image + ": " + x.why;
            throw std::runtime_error(
                fs.path + ": " + std::to_string(rep.rejected.size()) + " of " + std::to_string(nf) +
                " frames disagree with the rest, more than " +
                std::to_string(int(std::lround(100 * o.max_rejected_share))) +
                " %: check the stage positions (mm, and their axes) and the pattern file" + list);
        }
        obs.erase(std::remove_if(obs.begin(), obs.end(), [&](const Obs3 &q) { return long(q.frame) == bad; }),
                  obs.end());
    }
    dlt_rank(obs, rep);
    for (const Obs3 &q : obs) rep.crossing_u.push_back(q.u);
    rep.warnings.insert(rep.warnings.end(), warn.begin(), warn.end());
    rep.model = rf->model(width);
    const double s2 = residual_stats(*rf, obs, rep);
    covariance(*rf, obs, s2, width, rep);
    if (std::fabs(rep.scan_tilt_deg) > 10)
        rep.warnings.push_back("the scan line is tilted by more than 10 deg");

    accept_model(fs, rep, o);
    return rep;
}

// ---- files ----------------------------------------------------------------------------

json model_to_json(const CalibReport &r, const FrameSet &fs)
{
    const LineScanModel &m = r.model;
    json sigma = json::object();
    json sigma_res = json::object();
    for (size_t i = 0; i < r.names.size(); i++) {
        sigma[r.names[i]] = r.sigma[i];
        sigma_res[r.names[i]] = r.sigma_residual[i];
    }
    json frames = json::array();
    for (const auto &f : fs.frames) frames.push_back({{"image", f.image}, {"stage_mm", f.stage_mm}});
    json rejected = json::array();
    for (const auto &x : r.rejected)
        rejected.push_back({{"image", x.image}, {"rms_px", x.rms_px}, {"why", x.why}});
    json stripes = json::array();
    for (const auto &s : fs.pattern.stripes) stripes.push_back({{"x_bottom", s[0]}, {"x_top", s[1]}});
    return {
        {"model", "ballcal-linescan-v1"},
        {"width", m.width},
        {"f_px", m.f},
        {"u0_px", m.u0},
        {"R", {{m.R[0], m.R[1], m.R[2]}, {m.R[3], m.R[4], m.R[5]}, {m.R[6], m.R[7], m.R[8]}}},
        {"T_mm", m.T},
        {"distortion", m.distortion == "paper"
                           ? json{{"model", "paper"}, {"k0", m.k1}, {"k1", m.k2}, {"p", m.p2}}
                           : json{{"model", m.distortion}, {"k1", m.k1}, {"k2", m.k2}, {"p2", m.p2}}},
        {"rmse_px", r.rms},
        {"max_residual_px", r.worst},
        {"points", r.points},
        {"outliers", r.outliers},
        {"rejected_frames", rejected},
        {"sigma", sigma},
        {"sigma_basis", r.sigma_basis},
        {"sigma_residual", sigma_res},
        {"feature_noise_px", r.feature_noise_px},
        {"projection_uncertainty",
         {{"depth_mm", r.mean_depth_mm}, {"u_px", r.uncertainty_u}, {"sigma_px", r.uncertainty_sigma_px}}},
        {"inputs",
         {{"frames_json", fs.path},
          {"frames", frames},
          {"pattern",
           {{"height", fs.pattern.height}, {"stripe_width", fs.pattern.stripe_width}, {"stripes", stripes}}},
          {"features", r.features}}}};
}

LineScanModel model_from_json(const json &j, const std::string &name)
{
    if (!j.is_object() || !j.contains("model") || !j["model"].is_string() ||
        j["model"].get<std::string>() != "ballcal-linescan-v1")
        input_error(name, "not a ballcal line-scan model (\"model\": \"ballcal-linescan-v1\")");
    LineScanModel m;
    m.f = json_number(j, "f_px", name, 1, 1e7);
    m.u0 = json_number(j, "u0_px", name, -1e6, 1e6);
    m.width = int(json_number(j, "width", name, 1, 1e6));
    auto finite = [&](const json &v, const char *what) {
        if (!v.is_number() || !std::isfinite(v.get<double>()) || std::fabs(v.get<double>()) > 1e7)
            input_error(name, std::string(what) + " must hold finite numbers");
        return v.get<double>();
    };
    if (!j.contains("R") || !j["R"].is_array() || j["R"].size() != 3) input_error(name, "R must be 3x3");
    for (size_t i = 0; i < 3; i++) {
        if (!j["R"][i].is_array() || j["R"][i].size() != 3) input_error(name, "R must be 3x3");
        for (size_t k = 0; k < 3; k++) m.R[3 * i + k] = finite(j["R"][i][k], "R");
    }
    { // a rotation: R R^T = I
        double e = 0;
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                double d = 0;
                for (int q = 0; q < 3; q++) d += m.R[size_t(3 * i + q)] * m.R[size_t(3 * k + q)];
                e = std::max(e, std::fabs(d - (i == k ? 1.0 : 0.0)));
            }
        if (e > 1e-6)
            input_error(name, "R is not a rotation (R R^T differs from I by " + std::to_string(e) + ")");
    }
    if (!j.contains("T_mm") || !j["T_mm"].is_array() || j["T_mm"].size() != 3)
        input_error(name, "T_mm must be [x,y,z]");
    for (size_t k = 0; k < 3; k++) m.T[k] = finite(j["T_mm"][k], "T_mm");
    if (j.contains("distortion")) {
        const json &d = j["distortion"];
        if (!d.is_object()) input_error(name, "distortion must be an object");
        if (d.contains("model") && !d["model"].is_string())
            input_error(name, "distortion model must be a name");
        m.distortion = d.contains("model") ? d["model"].get<std::string>() : "none";
        if (m.distortion == "paper") {
            m.k1 = json_number(d, "k0", name, -1e3, 1e3);
            m.k2 = json_number(d, "k1", name, -1e3, 1e3);
            m.p2 = json_number(d, "p", name, -1e3, 1e3);
        } else if (m.distortion == "radial") {
            m.k1 = json_number(d, "k1", name, -1e3, 1e3);
            m.k2 = json_number(d, "k2", name, -1e3, 1e3);
            m.p2 = d.contains("p2") ? json_number(d, "p2", name, -1e3, 1e3) : 0.0;
        } else if (m.distortion != "none")
            input_error(name, "distortion model must be none, radial or paper");
    }
    return m;
}

int cmd_linescan_calibrate(const LinescanCalibrateOpts &cmd)
{
    const std::string &frames = cmd.frames, &out = cmd.out, &plot = cmd.plot;
    const CalibOptions &o = cmd.calib;
    const bool json_out = cmd.json_out;
    const FrameSet fs = load_frames_json(frames);
    CalibOptions oo = o;
    oo.progress = !json_out;
    const CalibReport r = calibrate_linescan(fs, oo);
    for (const auto &x : r.rejected)
        std::fprintf(stderr, "ballcal: %s: left out of the solve: %s\n", printable(x.image).c_str(),
                     x.why.c_str());
    const json m = model_to_json(r, fs);
    if (!out.empty()) {
        std::ofstream f(out);
        f << m.dump(1) << "\n";
        if (!f) input_error(out, "cannot write the model");
    }
    if (!plot.empty() && !r.uncertainty_u.empty()) {
        // the curve, and on it where crossings were measured: the model is fitted there, extrapolated
        // beyond
        Series seen{"u of the " + std::to_string(r.crossing_u.size()) + " measured crossings", {}, {}, true};
        for (double u : r.crossing_u) {
            const auto &U = r.uncertainty_u;
            const size_t k = size_t(std::lower_bound(U.begin(), U.end(), u) - U.begin());
            const size_t a = k == 0 ? 0 : k - 1, b = std::min(k, U.size() - 1);
            const double w = U[b] > U[a] ? (u - U[a]) / (U[b] - U[a]) : 0;
            seen.x.push_back(u);
            seen.y.push_back(r.uncertainty_sigma_px[a] +
                             w * (r.uncertainty_sigma_px[b] - r.uncertainty_sigma_px[a]));
        }
        PlotSpec ps{"line-scan projection uncertainty at the target's mean depth (" +
                        std::to_string(int(std::lround(r.mean_depth_mm))) + " mm)",
                    "u (px)", "1 sigma of u (px, log scale)"};
        ps.logy = true;
        ps.xmin = 0;
        ps.xmax = r.model.width - 1;
        plot_png(plot, ps, {{"1 sigma from the covariance", r.uncertainty_u, r.uncertainty_sigma_px}, seen});
    }
    if (json_out) {
        json j = m;
        j["warnings"] = r.warnings;
        j["dlt_rank"] = r.dlt_rank;
        j["dlt_singular_values"] = r.dlt_singular;
        j["scan_tilt_deg"] = r.scan_tilt_deg;
        j["stripe_sigma_px"] = r.stripe_sigma_px;
        if (r.paper_iterations) j["paper_iterations"] = r.paper_iterations;
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf(
        "linescan: %zu frames (%zu left out), %d crossings (features %s, distortion %s); rms %.4f px, "
        "worst %.4f px, %d outliers\n",
        fs.frames.size(), r.rejected.size(), r.points, r.features.c_str(), r.model.distortion.c_str(), r.rms,
        r.worst, r.outliers);
    for (size_t i = 0; i < r.names.size(); i++)
        std::printf("  %-8s %s  (residual-scaled 1 sigma %s)\n", r.names[i].c_str(),
                    value_pm(r.values[i], r.sigma[i]).c_str(), sig3(r.sigma_residual[i]).c_str());
    if (!r.uncertainty_u.empty()) {
        double lo = 1e9, hi = 0;
        for (double s : r.uncertainty_sigma_px) {
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        std::printf("  projection 1 sigma across the line at %.0f mm: %s..%s px (centre %s)\n",
                    r.mean_depth_mm, sig3(lo).c_str(), sig3(hi).c_str(),
                    sig3(r.uncertainty_sigma_px[r.uncertainty_sigma_px.size() / 2]).c_str());
    }
    std::printf("  scan line tilt on the pattern %.3f deg; Wang 2014's DLT rank %d of 7\n", r.scan_tilt_deg,
                r.dlt_rank);
    for (const auto &w : r.warnings) std::printf("warning: %s\n", w.c_str());
    return 0;
}

TruthScore score_linescan(const LineScanModel &m, const json &t, const std::string &truth)
{
    if (!t.is_object() || !t.contains("frames") || !t["frames"].is_array())
        input_error(truth, "needs frames[] of crossings");
    TruthScore r;
    const double f = json_number(t, "f_px", truth, 1, 1e7);
    r.f_error_percent = 100 * (m.f - f) / f;
    r.u0_error_px = m.u0 - json_number(t, "u0", truth, -1e6, 1e6);
    double s2 = 0;
    for (const auto &fr : t["frames"]) {
        if (!fr.is_array()) input_error(truth, "each frame must be an array of crossings");
        for (const auto &c : fr) {
            if (!c.is_object() || !c.contains("world_mm") || !c["world_mm"].is_array() ||
                c["world_mm"].size() != 3 || !c.contains("u") || !c["u"].is_number() ||
                !c["world_mm"][0].is_number() || !c["world_mm"][1].is_number() ||
                !c["world_mm"][2].is_number())
                input_error(truth, "each crossing needs world_mm [X,Y,Z] and u, numbers");
            const std::array<double, 3> X = {c["world_mm"][0].get<double>(), c["world_mm"][1].get<double>(),
                                             c["world_mm"][2].get<double>()};
            const double e = m.project(X) - c["u"].get<double>();
            s2 += e * e;
            r.worst_px = std::max(r.worst_px, std::fabs(e));
            r.crossings++;
        }
    }
    if (!r.crossings) input_error(truth, "no crossings");
    r.rms_px = std::sqrt(s2 / r.crossings);
    return r;
}

int cmd_linescan_score(const LinescanModelOpts &cmd)
{
    const std::string &model = cmd.model, &truth = cmd.truth;
    const bool json_out = cmd.json_out;
    const LineScanModel m = model_from_json(parse_json_input(read_input_file(model), model), model);
    const TruthScore r = score_linescan(m, parse_json_input(read_input_file(truth), truth), truth);
    if (json_out)
        std::cout << json({{"f_error_percent", r.f_error_percent},
                           {"u0_error_px", r.u0_error_px},
                           {"model_rms_px", r.rms_px},
                           {"model_worst_px", r.worst_px},
                           {"crossings", r.crossings}})
                         .dump()
                  << "\n";
    else
        std::printf(
            "linescan: f error %.4f%%, u0 error %.3f px, model rms against truth %.4f px (worst %.4f, %d "
            "true crossings)\n",
            r.f_error_percent, r.u0_error_px, r.rms_px, r.worst_px, r.crossings);
    return 0;
}

int cmd_linescan_project(const LinescanModelOpts &cmd)
{
    const std::string &model = cmd.model, &points = cmd.points;
    const bool json_out = cmd.json_out;
    const LineScanModel m = model_from_json(parse_json_input(read_input_file(model), model), model);
    const json p = parse_json_input(read_input_file(points), points);
    if (!p.is_object() || !p.contains("points_mm") || !p["points_mm"].is_array())
        input_error(points, "needs points_mm [[X,Y,Z], ...]");
    check_keys(p, {"points_mm"}, points, "");
    json u = json::array(), d = json::array();
    for (size_t i = 0; i < p["points_mm"].size(); i++) {
        const json &q = p["points_mm"][i];
        const std::string at = "points_mm[" + std::to_string(i) + "]";
        if (!q.is_array() || q.size() != 3 || !q[0].is_number() || !q[1].is_number() || !q[2].is_number())
            input_error(points, at + " must be [X, Y, Z], numbers");
        const std::array<double, 3> X = {q[0].get<double>(), q[1].get<double>(), q[2].get<double>()};
        for (double v : X)
            if (!std::isfinite(v) || std::fabs(v) > 1e7) input_error(points, at + " is not within +-1e7 mm");
        // a point on or behind the camera's plane has no image on the line (the formula would mirror it)
        const double zc = m.R[6] * X[0] + m.R[7] * X[1] + m.R[8] * X[2] + m.T[2];
        if (!(zc > 1e-3))
            input_error(points, at + " is " + std::to_string(zc) +
                                    " mm in front of the camera (behind it or on "
                                    "its plane): it has no image");
        u.push_back(m.project(X));
        d.push_back(m.plane_distance(X));
    }
    const json out = {{"u", u}, {"plane_distance_mm", d}};
    if (json_out)
        std::cout << out.dump() << "\n";
    else
        for (size_t i = 0; i < u.size(); i++)
            std::printf("u %12.4f  plane distance %10.4f mm\n", u[i].get<double>(), d[i].get<double>());
    return 0;
}

} // namespace ballcal
