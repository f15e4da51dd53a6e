// Line-scan calibration (docs/linescan.md): the view-plane solve, Wang 2014's DLT and its rank, the Ceres
// refinement with the lens model, the covariance and the projection uncertainty, the robust passes.
#include "linescan/linescan.h"
#include "common/input.h"
#include "common/progress.h"
#include "common/linalg.h"
#include "common/solver.h"
#include "common/rotation.h"
#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

namespace ballcal
{

using nlohmann::json;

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

CalibReport calibrate_linescan(const FrameSet &frame_set, const CalibOptions &opts)
{
    Progress pr("linescan: stripes of frame", frame_set.frames.size(), opts.progress);
    std::vector<FrameObs> fo;
    int width = 0;
    Image loaded;
    for (size_t fi = 0; fi < frame_set.frames.size(); fi++) {
        const ScanFrame &fr = frame_set.frames[fi];
        const Image &img = read_image(opts.images, fr.image, loaded);
        if (width && int(img.width) != width)
            input_error(fr.image, "is " + std::to_string(img.width) + " px wide, the other frames " +
                                      std::to_string(width));
        width = int(img.width);
        fo.push_back({find_stripes(img, frame_set.pattern.stripes.size(), fr.image)});
        pr.update(fi + 1);
    }
    pr.done();
    return calibrate_linescan_obs(frame_set, fo, width, opts);
}

namespace
{

// Every stripe crossing of every frame as a world point (the features, exact or Wang 2014's) with its
// image u and precision; the mean scan tilt and per-stripe precision go to the report.
std::vector<Obs3> crossings(const FrameSet &frame_set, const std::vector<FrameObs> &fo,
                            const std::string &features, CalibReport &rep)
{
    const Pattern &pat = frame_set.pattern;
    std::vector<Obs3> obs;
    std::vector<double> sig(pat.stripes.size(), 0.0);
    double tilt = 0;
    for (size_t fi = 0; fi < frame_set.frames.size(); fi++) {
        const ScanFrame &fr = frame_set.frames[fi];
        const std::vector<StripeObs> &st = fo[fi].stripes;
        if (st.size() != pat.stripes.size())
            input_error(fr.image, "sees " + std::to_string(st.size()) + " stripes, the pattern has " +
                                      std::to_string(pat.stripes.size()));
        const ScanLine sl = features == "exact" ? exact_features(pat, st) : paper_features(pat, st);
        tilt += std::atan(sl.b) * 180 / M_PI / double(frame_set.frames.size());
        for (size_t i = 0; i < st.size(); i++) {
            obs.push_back({fi, i, st[i].center, sl.xy[i][0] + fr.stage_mm[0], sl.xy[i][1] + fr.stage_mm[1],
                           fr.stage_mm[2], st[i].sigma});
            sig[i] += st[i].sigma / double(frame_set.frames.size());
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
        rotation_vector(L.R, aa);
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
        const Eigen::Matrix3d R = rotation_matrix(aa);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) m.R[size_t(3 * i + j)] = R(i, j);
        for (int k = 0; k < 3; k++) m.T[size_t(k)] = t[k];
        return m;
    }
};

// Residual RMS, worst and outliers (beyond 5 MAD or 0.05 px); returns the sum of squares.
double residual_stats(const Refinement &rf, const std::vector<Obs3> &obs, CalibReport &rep)
{
    std::vector<double> res;
    ErrorStats e;
    for (const auto &q : obs) {
        const double r = rf.residual(q);
        res.push_back(r);
        e.add(std::fabs(r));
    }
    const double s2 = e.sum2;
    rep.worst = std::max(rep.worst, e.worst);
    rep.points = int(obs.size());
    rep.rms = e.rms(NAN);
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
void check_geometry(const FrameSet &frame_set, const std::vector<Obs3> &obs)
{
    std::vector<std::array<double, 3>> pos;
    for (const auto &q : obs) {
        const auto &sp = frame_set.frames[q.frame].stage_mm;
        if (std::find(pos.begin(), pos.end(), sp) == pos.end()) pos.push_back(sp);
    }
    if (pos.size() < 2)
        throw std::runtime_error(frame_set.path + ": every frame is at one stage position (" +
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
            frame_set.path + ": every crossing lies on one line of the view plane (" +
            std::to_string(off_line_mm) +
            " mm rms off it): the stage never moved the pattern along its normal, so f and the pose are not "
            "determined; add frames at 2 or more depths (stage z), as far apart as the depth of field "
            "allows");
}

// One solve on these crossings: the linear start (the view plane and a 1D homography, or Wang 2014's Fig. 3
// iteration), then the refinement on the stripe image positions (Ceres, Huber loss): the generative model
// with exact features, Wang 2014's point objective (eq. 25) with its features. Wang 2014's distortion
// (Fig. 3) is not refined. The solve's own warnings go to `warn`.
std::unique_ptr<Refinement> solve(const FrameSet &frame_set, const std::vector<Obs3> &obs,
                                  const CalibOptions &opts, CalibReport &rep, std::vector<std::string> &warn)
{
    const size_t n = obs.size();
    std::vector<double> u_obs(n);
    for (size_t k = 0; k < n; k++) u_obs[k] = obs[k].u;
    double dist[2] = {0, 0}, tan = 0, paper_change = 0;
    const LinearSolution L =
        opts.distortion == "paper"
            ? paper_iteration(obs, frame_set.path, dist, &tan, &rep.paper_iterations, &paper_change)
            : solve_view_plane(obs, u_obs, frame_set.path);
    auto rf = std::make_unique<Refinement>(frame_set, opts.features, opts.distortion, L, dist, tan);
    rf->build(obs);
    if (opts.distortion != "paper") {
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
void accept_model(const FrameSet &frame_set, const CalibReport &rep, const CalibOptions &opts)
{
    char msg[400];
    if (!(rep.rms <= opts.max_rms_px)) {
        std::snprintf(
            msg, sizeof msg,
            ": the model leaves %.4g px rms (over %.3g px, worst %.4g px): the frames do not fit one "
            "line camera; check pattern.json's dimensions (mm), the stage_mm units and axes, and "
            "that every frame shows the whole pattern",
            rep.rms, opts.max_rms_px, rep.worst);
        throw std::runtime_error(frame_set.path + msg);
    }
    if (double(rep.outliers) > 0.1 * double(rep.points)) {
        std::snprintf(msg, sizeof msg,
                      ": %d of %d crossings are outliers (over 10 %%): the stripes are not measured reliably "
                      "or the model does not fit; see the worst frames with --json",
                      rep.outliers, rep.points);
        throw std::runtime_error(frame_set.path + msg);
    }
    // conditioning: the covariance exists (Wang 2014's p and u0 are inseparable by construction, so its
    // model is exempt) and f is known to 1 %
    if (opts.distortion != "paper" && !(rep.sigma[0] <= 0.01 * std::fabs(rep.model.f))) {
        std::snprintf(msg, sizeof msg,
                      ": the data do not determine the camera (1 sigma of f %.4g px of %.6g): add frames at "
                      "more depths and across the whole line",
                      rep.sigma[0], rep.model.f);
        throw std::runtime_error(frame_set.path + msg);
    }
}

CalibReport calibrate_linescan_obs(const FrameSet &frame_set, const std::vector<FrameObs> &fo, int width,
                                   const CalibOptions &opts)
{
    const std::string &distortion = opts.distortion, &features = opts.features;
    if (distortion != "none" && distortion != "radial" && distortion != "paper")
        throw std::runtime_error("--distortion must be none, radial or paper (got \"" + distortion + "\")");
    if (features != "exact" && features != "paper")
        throw std::runtime_error("--features must be exact or paper (got \"" + features + "\")");
    if (fo.size() != frame_set.frames.size())
        throw std::runtime_error(frame_set.path + ": observations do not match frames");
    CalibReport rep;
    rep.features = features;
    std::vector<Obs3> obs = crossings(frame_set, fo, features, rep);
    const size_t nf = frame_set.frames.size();

    // The robust solve: a frame whose residual stands out from the others' is left out and named, and the
    // solve repeated without it, up to max_rejected_share of the frames.
    std::unique_ptr<Refinement> rf;
    std::vector<std::string> warn;
    for (;;) {
        if (obs.size() < 12)
            throw std::runtime_error(frame_set.path + ": too few stripe crossings (" +
                                     std::to_string(obs.size()) + "; 12 or more, on 2 or more depths)");
        check_geometry(frame_set, obs);
        warn.clear();
        rf = solve(frame_set, obs, opts, rep, warn);
        double r = 0, med = 0;
        const long bad = outlier_frame(*rf, obs, nf, &r, &med);
        if (bad < 0) break;
        char why[200];
        std::snprintf(
            why, sizeof why,
            "residual %.4g px rms, %.3g times the median frame's (%.4g px): its stage position or its "
            "stripes disagree with the other frames",
            r, r / std::max(med, 1e-12), med);
        rep.rejected.push_back({size_t(bad), frame_set.frames[size_t(bad)].image, why, r});
        if (double(rep.rejected.size()) > opts.max_rejected_share * double(nf)) {
            std::string list;
            for (const auto &x : rep.rejected) list += "\n  " + x.image + ": " + x.why;
            throw std::runtime_error(
                frame_set.path + ": " + std::to_string(rep.rejected.size()) + " of " + std::to_string(nf) +
                " frames disagree with the rest, more than " +
                std::to_string(int(std::lround(100 * opts.max_rejected_share))) +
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

    accept_model(frame_set, rep, opts);
    return rep;
}

} // namespace ballcal
