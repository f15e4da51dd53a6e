#include "sphere/bias.h"

#include "common/input.h"
#include "common/lens.h"
#include "common/linalg.h"
#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include <Eigen/Dense>

namespace ballcal
{

SphereImage sphere_image(const Camera &cam, const std::array<double, 3> &cc, double r)
{
    Eigen::Matrix3d K;
    K << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1;
    const Eigen::Vector3d c(cc[0], cc[1], cc[2]);
    const Eigen::Matrix3d Ki = K.inverse();
    const Eigen::Matrix3d Q = c * c.transpose() - (c.squaredNorm() - r * r) * Eigen::Matrix3d::Identity();
    const Eigen::Matrix3d C = Ki.transpose() * Q * Ki;
    Eigen::Matrix2d A;
    A << C(0, 0), C(0, 1), C(0, 1), C(1, 1);
    const Eigen::Vector2d e = A.ldlt().solve(-Eigen::Vector2d(C(0, 2), C(1, 2)));
    SphereImage s;
    s.u = cam.fx * c.x() / c.z() + cam.cx;
    s.v = cam.fy * c.y() / c.z() + cam.cy;
    s.eu = e.x();
    s.ev = e.y();
    // semi-axes: x'^T A x' = -f' with f' = C22 + e . (C02, C12)
    const double fp = -(C(2, 2) + e.x() * C(0, 2) + e.y() * C(1, 2));
    const Eigen::Vector2d ev = linalg::symmetric_eigenvalues(A);
    s.a = std::sqrt(fp / ev(0));
    s.b = std::sqrt(fp / ev(1));
    if (s.a < s.b) std::swap(s.a, s.b);
    return s;
}

std::array<double, 3> sphere_at(const Camera &cam, double u, double v, double Z0)
{
    Eigen::Vector3d d((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1);
    d.normalize();
    return {Z0 * d.x(), Z0 * d.y(), Z0 * d.z()};
}

std::vector<Pair> load_pairs_csv(const std::string &path)
{
    return parse_pairs_csv(read_input_file(path), path);
}

std::vector<Pair> parse_pairs_csv(const std::string &text, const std::string &path)
{
    const CsvTable t = parse_csv(text, path);
    const std::vector<std::string> want = {"u_ideal", "v_ideal", "u_measured", "v_measured"};
    if (t.header != want)
        input_error(path,
                    "header must be " + csv_header_text(want) + " (got '" + csv_header_text(t.header) + "')");
    std::vector<Pair> out;
    std::map<std::array<double, 4>, int> seen; // row -> its line
    for (const CsvRow &r : t.rows) {
        if (r.cells.size() != 4) t.error(r, "expected 4 fields, got " + std::to_string(r.cells.size()));
        std::array<double, 4> v;
        for (size_t k = 0; k < 4; k++) v[k] = t.number(r, k, -1e9, 1e9);
        // a copied row is not a second observation: it would shrink the fit's 1 sigma by sqrt(2)
        const auto [it, fresh] = seen.emplace(v, r.line);
        if (!fresh)
            t.error(r, "the same pair as line " + std::to_string(it->second) +
                           " (a copy, not a new observation)");
        out.push_back({v[0], v[1], v[2], v[3], r.line});
    }
    return out;
}

namespace
{
// Design row of eq. 13 on the measured (ellipse) centre, offsets in px.
Eigen::Matrix<double, 1, 6> row(const Pair &p, double u0, double v0)
{
    const double au = std::fabs(p.u_meas - u0), av = std::fabs(p.v_meas - v0);
    Eigen::Matrix<double, 1, 6> r;
    r << au * au, au * av, av * av, au, av, 1;
    return r;
}
// Table 1 folding: the target in the quadrant-independent sense.
double tu(const Pair &p, double u0)
{
    return (p.u_meas - u0 >= 0 ? 1 : -1) * (p.u_ideal - p.u_meas);
}
double tv(const Pair &p, double v0)
{
    return (p.v_meas - v0 >= 0 ? 1 : -1) * (p.v_ideal - p.v_meas);
}

struct Solve {
    Eigen::Matrix<double, 6, 1> a, b;
    int rank;
    double cond;
};

Solve solve(const std::vector<Pair> &P, double u0, double v0)
{
    const int n = int(P.size());
    Eigen::MatrixXd A(n, 6);
    Eigen::VectorXd yu(n), yv(n);
    for (int i = 0; i < n; i++) {
        A.row(i) = row(P[size_t(i)], u0, v0);
        yu(i) = tu(P[size_t(i)], u0);
        yv(i) = tv(P[size_t(i)], v0);
    }
    // Column scaling to unit norm: the monomials span px^2 .. 1.
    Eigen::VectorXd sc(6);
    for (int j = 0; j < 6; j++) {
        sc(j) = A.col(j).norm();
        if (sc(j) == 0) sc(j) = 1;
        A.col(j) /= sc(j);
    }
    const Eigen::VectorXd s = linalg::singular_values(A);
    Solve out;
    out.cond = s(5) > 0 ? s(0) / s(5) : INFINITY;
    Eigen::MatrixXd Y(n, 2);
    Y << yu, yv;
    long rank = 0;
    const Eigen::MatrixXd X = linalg::least_squares(A, Y, 1e-10, &rank);
    out.rank = int(rank);
    out.a = (X.col(0).array() / sc.array()).matrix();
    out.b = (X.col(1).array() / sc.array()).matrix();
    return out;
}

void apply(const Eigen::Matrix<double, 6, 1> &a, const Eigen::Matrix<double, 6, 1> &b, const Pair &p,
           double u0, double v0, double &u, double &v)
{
    const auto r = row(p, u0, v0);
    u = p.u_meas + (p.u_meas - u0 >= 0 ? 1 : -1) * r.dot(a.transpose());
    v = p.v_meas + (p.v_meas - v0 >= 0 ? 1 : -1) * r.dot(b.transpose());
}
} // namespace

namespace
{
// Leave-one-out: each pair predicted by the fit to the others, px (NaN where the rest is rank-deficient).
std::vector<double> loo_errors(const std::vector<Pair> &pairs, double u0, double v0)
{
    std::vector<double> e(pairs.size(), NAN);
    if (pairs.size() <= 6) return e;
    std::vector<Pair> rest(pairs.size() - 1);
    for (size_t i = 0; i < pairs.size(); i++) {
        std::copy(pairs.begin(), pairs.begin() + long(i), rest.begin());
        std::copy(pairs.begin() + long(i) + 1, pairs.end(), rest.begin() + long(i));
        const Solve t = solve(rest, u0, v0);
        if (t.rank < 6) continue;
        double u, v;
        apply(t.a, t.b, pairs[i], u0, v0, u, v);
        e[i] = std::hypot(u - pairs[i].u_ideal, v - pairs[i].v_ideal);
    }
    return e;
}

// The leverage of each of `all` against the design of `ref`: a x (A'A)^-1 x'. For a pair not in ref the
// variance of its prediction from ref's fit is sigma^2 (1 + h); for a pair of ref (all = ref: the diagonal
// of the hat matrix), its leave-one-out error has the variance sigma^2 / (1 - h), so a pair at the edge of
// the others' span is predicted less well by them and must not be judged as if it were among them.
std::vector<double> leverages_against(const std::vector<Pair> &ref, const std::vector<Pair> &all, double u0,
                                      double v0)
{
    Eigen::MatrixXd A(long(ref.size()), 6);
    for (size_t i = 0; i < ref.size(); i++) A.row(long(i)) = row(ref[i], u0, v0);
    Eigen::Matrix<double, 1, 6> sc;
    for (int j = 0; j < 6; j++) {
        sc(j) = A.col(j).norm();
        if (sc(j) == 0) sc(j) = 1;
        A.col(j) /= sc(j);
    }
    const Eigen::MatrixXd G = (A.transpose() * A).completeOrthogonalDecomposition().pseudoInverse();
    std::vector<double> h(all.size());
    for (size_t i = 0; i < all.size(); i++) {
        const Eigen::Matrix<double, 1, 6> x = (row(all[i], u0, v0).array() / sc.array()).matrix();
        h[i] = std::max(0.0, double(x * G * x.transpose()));
    }
    return h;
}

// Pairs whose measured and ideal centres are over max_offset_px apart are no sphere-centre bias: left out,
// each into rep.rejected.
std::vector<Pair> offset_pass(const std::vector<Pair> &pairs, const PolyFitLimits &lim, PolyFitReport &rep)
{
    std::vector<Pair> use;
    char why[320];
    for (const Pair &p : pairs) {
        const double off = std::hypot(p.u_meas - p.u_ideal, p.v_meas - p.v_ideal);
        if (off <= lim.max_offset_px) {
            use.push_back(p);
            continue;
        }
        std::snprintf(
            why, sizeof why,
            "measured and ideal are %.4g px apart, over %.3g px: no sphere-centre bias is that large; "
            "a mismatched pair or a typo",
            off, lim.max_offset_px);
        rep.rejected.push_back({p.line, off, why});
    }
    return use;
}

// Least median of squares over 300 subsets of 8 (fixed seed: the same pairs give the same answer): a start
// that many outliers cannot pull, unlike the least-squares fit the leave-one-out step uses. With a fifth of
// the pairs bad, a subset is clean with probability 0.8^8 = 0.17, so 300 miss one with probability 1e-24.
// A pair over 0.3 px and 8 robust sigmas from the reweighted fit is left out (into rep.rejected).
// Over 80 lines: the subsets, the reweighted fit and the rejection work on one set of residual arrays.
std::vector<Pair> lmeds_pass(const std::vector<Pair> &use, double u0, double v0, PolyFitReport &rep)
{
    if (use.size() < 10) return use;
    uint64_t lcg = 0x9E3779B97F4A7C15ull;
    std::vector<double> res(use.size()), best_res;
    double best = INFINITY;
    std::vector<Pair> sub(8);
    for (int trial = 0; trial < 300; trial++) {
        std::vector<size_t> idx;
        while (idx.size() < 8) {
            lcg = lcg * 6364136223846793005ull + 1442695040888963407ull;
            const size_t k = size_t((lcg >> 33) % use.size());
            if (std::find(idx.begin(), idx.end(), k) == idx.end()) idx.push_back(k);
        }
        for (size_t k = 0; k < 8; k++) sub[k] = use[idx[k]];
        const Solve t = solve(sub, u0, v0);
        if (t.rank < 6 || !(t.cond < 1e8)) continue;
        for (size_t i = 0; i < use.size(); i++) {
            double u, v;
            apply(t.a, t.b, use[i], u0, v0, u, v);
            res[i] = std::hypot(u - use[i].u_ideal, v - use[i].v_ideal);
        }
        // judged by the pairs it was not fitted to: 8 pairs fit eq. 13 nearly exactly, so with few pairs the
        // median over all would be theirs, near 0, and every other pair an "outlier"
        std::vector<double> others;
        for (size_t i = 0; i < use.size(); i++)
            if (std::find(idx.begin(), idx.end(), i) == idx.end()) others.push_back(res[i]);
        const double m = median(others);
        if (m < best) {
            best = m;
            best_res = res;
        }
    }
    if (!std::isfinite(best)) return use;
    // The best subset's fit interpolates its 8 pairs and can extrapolate far from them (eq. 13 has 6
    // unknowns per axis): judged against it, a good pair at the frame's edge could be 0.3 px out. So the
    // subset only names the first inliers; the least-squares fit to the inliers judges every pair by its
    // residual over its own spread, sigma sqrt(1 + h) with h the pair's leverage against the inliers (a pair
    // the inliers must extrapolate to is predicted less well), and the inliers grow to every pair within
    // 2.5 of those, until they settle (reweighted least squares). Before, 7 of the 12 ways of adding one good
    // pair to workflow-demo's 20 were refused ("6 of 21 pairs disagree with the rest").
    double sigma = 1.4826 * best;
    std::vector<char> in(use.size());
    std::vector<double> spread(use.size(), 1.0);
    for (size_t i = 0; i < use.size(); i++) in[i] = best_res[i] <= std::max(2.5 * sigma, 0.05);
    for (int round = 0; round < 6; round++) {
        std::vector<Pair> ref;
        for (size_t i = 0; i < use.size(); i++)
            if (in[i]) ref.push_back(use[i]);
        if (ref.size() < 8) break;
        const Solve t = solve(ref, u0, v0);
        if (t.rank < 6 || !(t.cond < 1e8)) break;
        const std::vector<double> h = leverages_against(ref, use, u0, v0);
        std::vector<double> inres;
        for (size_t i = 0; i < use.size(); i++) {
            double u, v;
            apply(t.a, t.b, use[i], u0, v0, u, v);
            best_res[i] = std::hypot(u - use[i].u_ideal, v - use[i].v_ideal);
            spread[i] = std::sqrt(1 + h[i]);
            if (in[i]) inres.push_back(best_res[i] / spread[i]);
        }
        sigma = std::max(sigma, 1.4826 * median(inres));
        bool same = true;
        for (size_t i = 0; i < use.size(); i++) {
            const char now = best_res[i] <= std::max(2.5 * sigma * spread[i], 0.05);
            same = same && now == in[i];
            in[i] = now;
        }
        if (same) break;
    }
    // Only gross mismatches go here (0.3 px and 8 sigmas); the leave-one-out pass after it judges the rest
    // against a fit to all the others.

    std::vector<Pair> keep;
    char why[320];
    for (size_t i = 0; i < use.size(); i++) {
        if (best_res[i] <= std::max(0.3, 8 * sigma * spread[i])) {
            keep.push_back(use[i]);
            continue;
        }
        std::snprintf(why, sizeof why,
                      "the robust fit (least median of squares, then least squares on its inliers) puts it "
                      "%.4g px off, %.3g times its robust sigma (%.3g px): a mismatched pair or a bad "
                      "measurement",
                      best_res[i], best_res[i] / std::max(sigma * spread[i], 1e-12), sigma * spread[i]);
        rep.rejected.push_back({use[i].line, best_res[i], why});
    }
    return keep;
}

// The robust step: the offset pass, the least-median-of-squares pass, then one at a time the pair the others
// predict worst, while it stands out; refused when more than max_rejected_share are left out. Returns the
// pairs kept.
std::vector<Pair> reject_outliers(const std::vector<Pair> &pairs, double u0, double v0,
                                  const PolyFitLimits &lim, PolyFitReport &rep)
{
    std::vector<Pair> use = lmeds_pass(offset_pass(pairs, lim, rep), u0, v0, rep);
    char why[320];
    for (;;) {
        if (double(rep.rejected.size()) > lim.max_rejected_share * double(pairs.size())) {
            std::string list;
            for (const auto &x : rep.rejected) list += "\n  line " + std::to_string(x.line) + ": " + x.why;
            throw std::runtime_error(
                std::to_string(rep.rejected.size()) + " of " + std::to_string(pairs.size()) +
                " pairs disagree with the rest, more than " +
                std::to_string(int(std::lround(100 * lim.max_rejected_share))) +
                " %: check that each measured centre is paired with its own ideal point" + list);
        }
        if (use.size() <= 7) return use; // the leave-one-out check needs a spare point
        const std::vector<double> e = loo_errors(use, u0, v0);
        const std::vector<double> h = leverages_against(use, use, u0, v0);
        // each leave-one-out error in units of its own spread: e sqrt(1 - h) (a pair the others must
        // extrapolate to is predicted less well; before, 17 good pairs of 50 random subsets of
        // workflow-demo's 32 were left out this way, corners predicted 0.15-0.38 px off)
        std::vector<double> fin, z;
        std::vector<size_t> idx; // the pair of each entry of fin (the rest's fit can be rank-deficient)
        for (size_t i = 0; i < e.size(); i++)
            if (std::isfinite(e[i])) {
                fin.push_back(e[i]);
                z.push_back(e[i] * std::sqrt(std::max(1e-6, 1 - h[i])));
                idx.push_back(i);
            }
        if (z.empty()) return use;
        const double med = median(z);
        long k = -1;
        for (size_t i = 0; i < z.size(); i++)
            if (fin[i] > 0.1 && z[i] > 8 * 1.4826 * med && (k < 0 || z[i] > z[size_t(k)])) k = long(i);
        if (k < 0) return use;
        const size_t worst = idx[size_t(k)];
        const double sigma = 1.4826 * med / std::sqrt(std::max(1e-6, 1 - h[worst]));
        std::snprintf(why, sizeof why,
                      "the other pairs predict it %.4g px off, %.3g times their robust sigma (%.3g px): a "
                      "mismatched pair or a bad measurement",
                      e[worst], e[worst] / std::max(sigma, 1e-12), sigma);
        rep.rejected.push_back({use[worst].line, e[worst], why});
        use.erase(use.begin() + long(worst));
    }
}
} // namespace

std::vector<Pair> undistort_pairs(const std::vector<Pair> &pairs, const Camera &cam)
{
    std::vector<Pair> out = pairs;
    if (std::all_of(cam.dist.begin(), cam.dist.end(), [](double d) { return d == 0; })) return out;
    for (Pair &q : out) {
        double x, y;
        lens::unproject(cam, q.u_ideal, q.v_ideal, x, y);
        q.u_ideal = cam.fx * x + cam.cx;
        q.v_ideal = cam.fy * y + cam.cy;
        lens::unproject(cam, q.u_meas, q.v_meas, x, y);
        q.u_meas = cam.fx * x + cam.cx;
        q.v_meas = cam.fy * y + cam.cy;
    }
    return out;
}

void check_pair_roles(const std::vector<Pair> &pairs, double u0, double v0, const std::string &name)
{
    int outward = 0, inward = 0;
    for (const Pair &q : pairs) {
        const double du = q.u_meas - q.u_ideal, dv = q.v_meas - q.v_ideal;
        if (std::hypot(du, dv) < 0.02 || !(std::hypot(du, dv) < 1e3)) continue;
        (du * (q.u_ideal - u0) + dv * (q.v_ideal - v0) >= 0 ? outward : inward)++;
    }
    if (inward >= 6 && inward > 4 * outward)
        input_error(name,
                    "in " + std::to_string(inward) + " of " + std::to_string(inward + outward) +
                        " pairs the measured centre lies nearer the principal point (" + sig3(u0) + ", " +
                        sig3(v0) +
                        ") than the ideal point; a sphere's ellipse centre lies farther out than the image "
                        "of its centre, so the columns look swapped: u_ideal,v_ideal are the projected "
                        "sphere centres, u_measured,v_measured the ellipse centres");
}

PolyFitReport fit_poly(const std::vector<Pair> &all, double u0, double v0, const PolyFitLimits &lim)
{
    if (all.size() < 6)
        throw std::runtime_error("fit-correction: " + std::to_string(all.size()) +
                                 " pairs; eq. 13 has 6 unknowns per axis and needs at least 6");
    PolyFitReport rep;
    const std::vector<Pair> pairs = lim.robust ? reject_outliers(all, u0, v0, lim, rep) : all;
    if (pairs.size() < 6)
        throw std::runtime_error("fit-correction: " + std::to_string(pairs.size()) + " of " +
                                 std::to_string(all.size()) +
                                 " pairs left after the outliers; eq. 13 needs at least 6");
    rep.points = int(pairs.size());
    Solve s = solve(pairs, u0, v0);
    rep.rank = s.rank;
    rep.condition = s.cond;
    if (s.rank < 6 || !(s.cond < 1e8))
        throw std::runtime_error(
            "fit-correction: the pairs leave eq. 13 rank-deficient (rank " + std::to_string(s.rank) +
            " of 6, condition " + std::to_string(s.cond) +
            "): spread the points over the quadrant, not along one line or in one patch");
    rep.poly.u0 = u0;
    rep.poly.v0 = v0;
    for (int j = 0; j < 6; j++) {
        rep.poly.a[size_t(j)] = s.a(j);
        rep.poly.b[size_t(j)] = s.b(j);
    }
    double su = 0, sv = 0;
    for (const auto &p : pairs) {
        double u, v;
        apply(s.a, s.b, p, u0, v0, u, v);
        su += (u - p.u_ideal) * (u - p.u_ideal);
        sv += (v - p.v_ideal) * (v - p.v_ideal);
        rep.worst_u = std::max(rep.worst_u, std::fabs(u - p.u_ideal));
        rep.worst_v = std::max(rep.worst_v, std::fabs(v - p.v_ideal));
    }
    rep.rms_u = std::sqrt(su / double(pairs.size()));
    rep.rms_v = std::sqrt(sv / double(pairs.size()));
    // Leave-one-out: refit without each point and predict it.
    double sl = 0;
    int nl = 0;
    for (double e : loo_errors(pairs, u0, v0)) {
        if (!std::isfinite(e)) continue;
        sl += e * e;
        nl++;
        rep.loo_worst = std::max(rep.loo_worst, e);
    }
    rep.loo_rms = nl ? std::sqrt(sl / nl) : NAN;
    if (rep.loo_rms > lim.max_loo_rms_px) {
        char msg[300];
        std::snprintf(
            msg, sizeof msg,
            "fit-correction: the fit predicts its own pairs to %.4g px rms (leave-one-out, over %.3g "
            "px; worst %.4g px): the pairs do not follow one correction; check the pairing and the "
            "principal point",
            rep.loo_rms, lim.max_loo_rms_px, rep.loo_worst);
        throw std::runtime_error(msg);
    }
    if (pairs.size() == 6)
        rep.warnings.push_back("exactly 6 points: the fit interpolates; no residual or leave-one-out check");
    // Coverage of the folded quadrant: the |du|, |dv| ranges against the largest offsets seen.
    double mu = 0, mv = 0, nu = 1e30, nv = 1e30;
    for (const auto &p : pairs) {
        const double au = std::fabs(p.u_meas - u0), av = std::fabs(p.v_meas - v0);
        mu = std::max(mu, au);
        mv = std::max(mv, av);
        nu = std::min(nu, au);
        nv = std::min(nv, av);
    }
    if (nu > 0.25 * mu || nv > 0.25 * mv)
        rep.warnings.push_back(
            "the points do not reach the principal point's neighbourhood (min |du|, |dv| = " +
            std::to_string(int(nu)) + ", " + std::to_string(int(nv)) +
            " px): the correction there is an extrapolation");
    if (s.cond > 1e4)
        rep.warnings.push_back("weak geometry: condition number " + std::to_string(s.cond) +
                               " (the points do not span the quadrant)");
    return rep;
}

} // namespace ballcal
