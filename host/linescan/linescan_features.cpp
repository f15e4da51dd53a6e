// Line-scan features (docs/linescan.md): the dark stripes of a frame, their subpixel centres and precision,
// and each stripe's crossing with the scan line on the pattern (exact, or Wang 2014's).
#include "linescan/linescan.h"
#include "common/input.h"
#include "common/linalg.h"
#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <Eigen/Dense>

namespace ballcal
{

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
        if (!(std::fabs(c) <= W + 1 && h >= 0 && h <= W)) return m; // no window on the line (a NaN start too)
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

ScanLine exact_features(const Pattern &pattern, const std::vector<StripeObs> &obs)
{
    const size_t n = pattern.stripes.size();
    std::vector<size_t> vert, diag;
    for (size_t i = 0; i < n; i++)
        (pattern.stripes[i][0] == pattern.stripes[i][1] ? vert : diag).push_back(i);
    if (vert.size() < 3 || diag.size() < 2)
        throw std::runtime_error("exact features need at least 3 vertical and 2 diagonal stripes");
    // 1D projectivity x = (h0 u + h1) / (h2 u + 1) from the vertical stripes (x known exactly)
    Eigen::MatrixXd A(long(vert.size()), 3);
    Eigen::VectorXd bv(long(vert.size()));
    const double us = 1000.0; // conditioning: u in thousands of px
    for (size_t k = 0; k < vert.size(); k++) {
        const double u = obs[vert[k]].center / us, x = pattern.stripes[vert[k]][0];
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
        const auto &s = pattern.stripes[diag[k]];
        const double x = x_of(obs[diag[k]].center), y = pattern.height * (x - s[0]) / (s[1] - s[0]);
        B(long(k), 0) = 1;
        B(long(k), 1) = x;
        yv(long(k)) = y;
    }
    const Eigen::Vector2d ab = linalg::least_squares(B, yv);
    ScanLine sl;
    sl.a = ab(0);
    sl.b = ab(1);
    for (size_t i = 0; i < n; i++) {
        const auto &s = pattern.stripes[i];
        // the stripe's centre line meets y = a + b x: x = s0 + (s1 - s0) y / H
        const double g = (s[1] - s[0]) / pattern.height, x = (s[0] + g * sl.a) / (1 - g * sl.b);
        sl.xy.push_back({x, sl.a + sl.b * x});
    }
    return sl;
}

ScanLine paper_features(const Pattern &pattern, const std::vector<StripeObs> &obs)
{
    const size_t n = pattern.stripes.size();
    auto vertical = [&](size_t i) { return pattern.stripes[i][0] == pattern.stripes[i][1]; };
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
        const double xl = pattern.stripes[size_t(l)][0], xr = pattern.stripes[size_t(r)][0];
        const double x = xl + rho * (xr - xl);
        const auto &s = pattern.stripes[i];
        diag.push_back(i);
        dxy.push_back({x, pattern.height * (x - s[0]) / (s[1] - s[0])});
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
            sl.xy.push_back({pattern.stripes[i][0], sl.a + sl.b * pattern.stripes[i][0]});
    }
    return sl;
}

} // namespace ballcal
