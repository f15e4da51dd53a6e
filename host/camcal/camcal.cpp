#include "camcal/camcal.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <opencv2/calib3d.hpp>
#include <unistd.h>

#include "bc_render.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "common/input.h"
#include "common/plot.h"
#include "sim/scene.h"

namespace ballcal
{

using nlohmann::json;

namespace
{

// OpenCV's lens model on normalised coordinates: d = {k1, k2, p1, p2}, k3 separate.
template <class T> void distort(const T *d, const T &k3, const T &x, const T &y, T &xd, T &yd)
{
    const T r2 = x * x + y * y;
    const T rad = T(1) + d[0] * r2 + d[1] * r2 * r2 + k3 * r2 * r2 * r2;
    xd = x * rad + T(2) * d[2] * x * y + d[3] * (r2 + T(2) * x * x);
    yd = y * rad + d[2] * (r2 + T(2) * y * y) + T(2) * d[3] * x * y;
}
// The inverse by OpenCV's fixed-point iteration (enough for |k1| <= 0.3 inside the image).
template <class T> void undistort(const T *d, const T &k3, const T &xd, const T &yd, T &x, T &y)
{
    x = xd;
    y = yd;
    for (int i = 0; i < 20; i++) {
        const T r2 = x * x + y * y;
        const T rad = T(1) + d[0] * r2 + d[1] * r2 * r2 + k3 * r2 * r2 * r2;
        const T dx = T(2) * d[2] * x * y + d[3] * (r2 + T(2) * x * x);
        const T dy = d[2] * (r2 + T(2) * y * y) + T(2) * d[3] * x * y;
        x = (xd - dx) / rad;
        y = (yd - dy) / rad;
    }
}

// One outline point against the predicted outline of its sphere: the point's
// ray (undistorted) is turned, in the plane through the sphere's centre, onto
// the tangent cone (half-angle asin(r / |C|)); the residual is the image of
// that cone point minus the measured point, px: its length is the point's
// distance to the predicted outline, along the outline's normal.
//
// Edge blur: a blurred curved edge is found inside the true one, by b kappa / 2 along the normal (b the
// variance, px^2, of the optics' PSF, the pixel and the edge operator together; kappa the outline's
// curvature, 1/px): to first order for any symmetric PSF. On the 12-20 px outlines of the renders that
// is 0.01-0.02 px, varying along each ellipse with its curvature; left out, it moved the principal point
// by 3 px with unknown positions. b is one parameter per camera, solved with the rest. The curvature is
// the undistorted tangent cone's, at the predicted point, in px through the mean focal length.
struct OutlineCost {
    double u, v, rho;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *Pk,
                    T *res) const
    {
        T x, y;
        undistort(d, k3[0], (T(u) - in[2]) / in[0], (T(v) - in[3]) / in[1], x, y);
        const T rn = ceres::sqrt(x * x + y * y + T(1));
        const T r[3] = {x / rn, y / rn, T(1) / rn};
        T C[3];
        ceres::AngleAxisRotatePoint(aa, Pk, C);
        for (int k = 0; k < 3; k++) C[k] += t[k];
        const T cn = ceres::sqrt(C[0] * C[0] + C[1] * C[1] + C[2] * C[2]);
        const T c[3] = {C[0] / cn, C[1] / cn, C[2] / cn};
        const T cosang = r[0] * c[0] + r[1] * c[1] + r[2] * c[2];
        T e[3] = {c[0] - cosang * r[0], c[1] - cosang * r[1], c[2] - cosang * r[2]};
        const T sinang = ceres::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        const T delta = ceres::atan2(sinang, cosang) - ceres::asin(T(rho) / cn);
        const T cd = ceres::cos(delta), sd = ceres::sin(delta);
        T q[3];
        for (int k = 0; k < 3; k++) q[k] = cd * r[k] + sd * e[k] / sinang;
        // the cone's image F(x, y) = (h.C)^2 - (|C|^2 - rho^2)|h|^2, h = (x, y, 1): F > 0 inside
        T xq = q[0] / q[2], yq = q[1] / q[2];
        const T g = xq * C[0] + yq * C[1] + C[2], a = cn * cn - T(rho * rho);
        const T Fx = T(2) * (g * C[0] - a * xq), Fy = T(2) * (g * C[1] - a * yq);
        const T Fxx = T(2) * (C[0] * C[0] - a), Fyy = T(2) * (C[1] * C[1] - a), Fxy = T(2) * C[0] * C[1];
        const T gn2 = Fx * Fx + Fy * Fy, gn = ceres::sqrt(gn2);
        const T kap = -(Fy * Fy * Fxx - T(2) * Fx * Fy * Fxy + Fx * Fx * Fyy) / (gn2 * gn); // 1 / normalised
        const T fm = T(0.5) * (in[0] + in[1]);
        const T dn = eb[0] * kap / (T(2) * fm * fm); // the inward shift, normalised units
        xq += dn * Fx / gn;
        yq += dn * Fy / gn;
        T xd, yd;
        distort(d, k3[0], xq, yq, xd, yd);
        res[0] = in[0] * xd + in[2] - T(u);
        res[1] = in[1] * yd + in[3] - T(v);
        return true;
    }
};

// Shared by both calibrations: the solver settings, the outlier count over the
// points' distances to their outlines, the parameter names, and the
// projection-uncertainty grid.
ceres::Solver::Summary solve_outlines(ceres::Problem &prob, ceres::LinearSolverType solver, int iterations)
{
    ceres::Solver::Options opt;
    opt.linear_solver_type = solver;
    opt.max_num_iterations = iterations;
    opt.function_tolerance = 1e-12;
    opt.parameter_tolerance = 1e-12;
    ceres::Solver::Summary sum;
    ceres::Solve(opt, &prob, &sum);
    return sum;
}

int count_outliers(const std::vector<double> &dist)
{
    std::vector<double> a = dist;
    std::nth_element(a.begin(), a.begin() + long(a.size() / 2), a.end());
    const double thr = std::max(5 * 1.4826 * a[a.size() / 2], 0.5);
    int n = 0;
    for (double x : dist) n += x > thr;
    return n;
}

void fill_uncertainty_grid(CamCalResult &r); // below, after projection_sigma

// The edge blur's start, px^2: a 0.5 px PSF, the pixel (1/12) and a 3-tap derivative.
constexpr double kEdgeBlurStart = 0.5;

const std::vector<std::string> kParamNames = {"fx", "fy", "cx", "cy", "k1",    "k2",    "p1",
                                              "p2", "rx", "ry", "rz", "tx_mm", "ty_mm", "tz_mm"};

// The image of a sphere's centre (stage point) through a camera and pose.
std::array<double, 2> project_center(const Camera &c, const std::array<double, 3> &rvec,
                                     const std::array<double, 3> &tvec, const std::array<double, 3> &P)
{
    double C[3];
    const double Pd[3] = {P[0], P[1], P[2]};
    ceres::AngleAxisRotatePoint(rvec.data(), Pd, C);
    for (int k = 0; k < 3; k++) C[k] += tvec[size_t(k)];
    double xd, yd;
    const double d[4] = {c.dist[0], c.dist[1], c.dist[2], c.dist[3]};
    distort(d, c.dist[4], C[0] / C[2], C[1] / C[2], xd, yd);
    return {c.fx * xd + c.cx, c.fy * yd + c.cy};
}

// DLT on the ellipse centres (Hartley-normalised), decomposed by RQ into K, R, t.
Camera dlt_init(const std::vector<SphereView> &v, int w, int h, std::array<double, 3> *rvec,
                std::array<double, 3> *tvec, const std::string &name)
{
    const size_t n = v.size();
    if (n < 6) input_error(name, "needs 6 or more spheres for the initial solve, has " + std::to_string(n));
    Eigen::Vector2d mu = Eigen::Vector2d::Zero();
    Eigen::Vector3d mX = Eigen::Vector3d::Zero();
    for (const auto &s : v) {
        mu += Eigen::Vector2d(s.ecx, s.ecy) / double(n);
        mX += Eigen::Vector3d(s.pos_mm[0], s.pos_mm[1], s.pos_mm[2]) / double(n);
    }
    double su = 0, sX = 0;
    for (const auto &s : v) {
        su += (Eigen::Vector2d(s.ecx, s.ecy) - mu).norm() / double(n);
        sX += (Eigen::Vector3d(s.pos_mm[0], s.pos_mm[1], s.pos_mm[2]) - mX).norm() / double(n);
    }
    const double ku = std::sqrt(2.0) / su, kX = std::sqrt(3.0) / sX;
    Eigen::MatrixXd A(long(2 * n), 12);
    for (size_t i = 0; i < n; i++) {
        const double u = (v[i].ecx - mu(0)) * ku, vv = (v[i].ecy - mu(1)) * ku;
        const Eigen::Vector3d X = (Eigen::Vector3d(v[i].pos_mm[0], v[i].pos_mm[1], v[i].pos_mm[2]) - mX) * kX;
        A.row(long(2 * i)) << X(0), X(1), X(2), 1, 0, 0, 0, 0, -u * X(0), -u * X(1), -u * X(2), -u;
        A.row(long(2 * i + 1)) << 0, 0, 0, 0, X(0), X(1), X(2), 1, -vv * X(0), -vv * X(1), -vv * X(2), -vv;
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
    const Eigen::VectorXd p = svd.matrixV().col(11);
    const auto sv = svd.singularValues();
    if (sv(10) < 1e-6 * sv(0))
        input_error(
            name, "the sphere positions are degenerate (coplanar or collinear): move the stage in depth too");
    Eigen::Matrix<double, 3, 4> Pn;
    Pn << p(0), p(1), p(2), p(3), p(4), p(5), p(6), p(7), p(8), p(9), p(10), p(11);
    Eigen::Matrix3d Tu;
    Tu << ku, 0, -ku * mu(0), 0, ku, -ku * mu(1), 0, 0, 1;
    Eigen::Matrix4d TX = Eigen::Matrix4d::Identity();
    TX.topLeftCorner<3, 3>() *= kX;
    TX.topRightCorner<3, 1>() = -kX * mX;
    Eigen::Matrix<double, 3, 4> P = Tu.inverse() * Pn * TX;
    // in front of the camera, right-handed
    if ((P.row(2).head<3>().dot(mX) + P(2, 3)) < 0) P = -P;
    Eigen::Matrix3d M = P.leftCols<3>();
    Eigen::Matrix3d J;
    J << 0, 0, 1, 0, 1, 0, 1, 0, 0;
    Eigen::HouseholderQR<Eigen::Matrix3d> qr((J * M).transpose());
    const Eigen::Matrix3d Q = qr.householderQ();
    const Eigen::Matrix3d Rq = qr.matrixQR().triangularView<Eigen::Upper>();
    Eigen::Matrix3d K = J * Rq.transpose() * J, R = J * Q.transpose();
    for (int i = 0; i < 3; i++)
        if (K(i, i) < 0) {
            K.col(i) *= -1;
            R.row(i) *= -1;
        }
    if (R.determinant() < 0) input_error(name, "the initial solve found a mirrored camera");
    const Eigen::Vector3d t = K.inverse() * P.col(3);
    K /= K(2, 2);
    Camera c;
    c.width = w;
    c.height = h;
    c.fx = K(0, 0);
    c.fy = K(1, 1);
    c.cx = K(0, 2);
    c.cy = K(1, 2);
    double Rc[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Rc[3 * j + i] = R(i, j);
    ceres::RotationMatrixToAngleAxis(Rc, rvec->data());
    *tvec = {t(0), t(1), t(2)};
    return c;
}

// The point conic through a sphere's outline points (algebraic fit, SVD), in the coordinates x = N u
// (no lens model): the points are centred on their mean and scaled
// to unit RMS radius for the fit, then mapped back.
Eigen::Matrix3d fit_outline_conic(const std::vector<std::array<double, 2>> &e, const Eigen::Matrix3d &N)
{
    const long n = long(e.size());
    std::vector<Eigen::Vector2d> x(e.size());
    Eigen::Vector2d m = Eigen::Vector2d::Zero();
    for (size_t i = 0; i < e.size(); i++) {
        const Eigen::Vector3d h = N * Eigen::Vector3d(e[i][0], e[i][1], 1);
        x[i] = h.head<2>() / h(2);
        m += x[i] / double(n);
    }
    double rr = 0;
    for (const auto &q : x) rr += (q - m).squaredNorm() / double(n);
    const double k = 1 / std::sqrt(std::max(rr, 1e-300));
    Eigen::MatrixXd A(n, 6);
    for (long i = 0; i < n; i++) {
        const Eigen::Vector2d q = (x[size_t(i)] - m) * k;
        A.row(i) << q(0) * q(0), q(0) * q(1), q(1) * q(1), q(0), q(1), 1;
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
    const Eigen::VectorXd c = svd.matrixV().col(5);
    Eigen::Matrix3d Cl;
    Cl << c(0), c(1) / 2, c(3) / 2, c(1) / 2, c(2), c(4) / 2, c(3) / 2, c(4) / 2, c(5);
    Eigen::Matrix3d T;
    T << k, 0, -k * m(0), 0, k, -k * m(1), 0, 0, 1;
    const Eigen::Matrix3d C = T.transpose() * Cl * T;
    return C / C.norm();
}

// The degenerate member of the pencil A - mu B that is a pair of real lines (point conics) or of real
// points (dual conics): rank 2, its two eigenvalues of opposite signs. Of the sphere pencils' three
// members, the other two are complex pairs (same signs) or, for the duals of small outlines, nearly rank 1
// (|a| / |b| ~ 1e-4: a tiny sphere's dual conic is nearly the point o o^T); the member sought is a
// difference of two comparable rank-1 terms, so the most balanced one is taken, if |a| / |b| >= 0.01.
// Returns its null vector (unit).
bool real_degenerate_member(const Eigen::Matrix3d &A, const Eigen::Matrix3d &B, Eigen::Vector3d &null)
{
    Eigen::EigenSolver<Eigen::Matrix3d> es(B.inverse() * A, false);
    double best = 0.01;
    bool found = false;
    for (int i = 0; i < 3; i++) {
        const std::complex<double> mu = es.eigenvalues()(i);
        if (std::fabs(mu.imag()) > 1e-9 * std::max(1.0, std::abs(mu))) continue;
        Eigen::Matrix3d M = A - mu.real() * B;
        M /= M.norm();
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> se(M);
        const Eigen::Vector3d ev = se.eigenvalues();
        int z = 0;
        for (int q = 1; q < 3; q++)
            if (std::fabs(ev(q)) < std::fabs(ev(z))) z = q;
        const double a = ev((z + 1) % 3), b = ev((z + 2) % 3);
        const double lo = std::min(std::fabs(a), std::fabs(b)), hi = std::max(std::fabs(a), std::fabs(b));
        if (std::fabs(ev(z)) > 1e-3 * lo || a * b >= 0) continue; // not rank 2, or a complex pair
        if (lo / hi >= best) {
            best = lo / hi;
            null = se.eigenvectors().col(z);
            found = true;
        }
    }
    return found;
}

} // namespace

// The image of the absolute conic omega from the outlines alone. Sphere k's outline is the point conic
// C_k ~ (omega o_k)(omega o_k)^T - s_k omega, its dual C_k* ~ omega* - o_k o_k^T / r^2, where o_k is
// the image of the centre (docs/geometry.md §1 in homogeneous form). For a pair (i, j), the real line pair of
// the point-conic pencil meets at v_ij = omega* (o_i x o_j), and the real point pair of the dual pencil lies
// on the line m_ij = o_i x o_j; so m_ij ~ omega v_ij: two linear equations in omega per pair (Zhang,
// Wong and Zhang 2007; Agrawal and Davis 2003). Zero skew: omega has 5 entries up to scale, so 3
// spheres (3 pairs) determine fx, fy, cx, cy. Lens distortion is ignored here: the bundle adjustment
// takes it from this start. Pairs whose pencil is ambiguous are skipped, then the pairs whose equations
// fit worst (over 3 times the median) are dropped once and omega solved again.
//
// Lens distortion is ignored: tried, a search over a division model does not find it. The outlines fit
// circular cones equally well (0.0233-0.0238 px) from f 1343 to 2920 px with k1 -0.2 in the render of
// docs/camcal.md: f and k1 trade along the outlines, and the bundle adjustment sorts them out only with
// the cameras and the radius together. With strong distortion this start is far off (f +41..+137 % at
// k1 -0.2), which is why f_guess, when given, is the check on it.
IacResult iac_intrinsics(const std::vector<SphereView> &views, int w, int h)
{
    IacResult r;
    const double s = 0.5 * (w + h);
    Eigen::Matrix3d N;
    N << 1 / s, 0, -0.5 * (w - 1) / s, 0, 1 / s, -0.5 * (h - 1) / s, 0, 0, 1;
    std::vector<Eigen::Matrix3d> C, D;
    for (const auto &v : views) {
        if (v.edge.size() < 6) continue;
        C.push_back(fit_outline_conic(v.edge, N));
        D.push_back(C.back().inverse());
        D.back() /= D.back().norm();
    }
    if (C.size() < 3) {
        r.why = "the image of the absolute conic needs 3 or more sphere outlines, " +
                std::to_string(C.size()) + " are usable";
        return r;
    }
    std::vector<Eigen::Matrix<double, 3, 5>> rows;
    for (size_t i = 0; i < C.size(); i++)
        for (size_t j = i + 1; j < C.size(); j++) {
            Eigen::Vector3d v, m;
            if (!real_degenerate_member(C[i], C[j], v) || !real_degenerate_member(D[i], D[j], m)) continue;
            Eigen::Matrix3d mx;
            mx << 0, -m(2), m(1), m(2), 0, -m(0), -m(1), m(0), 0;
            Eigen::Matrix<double, 3, 5> B;
            B << v(0), 0, v(2), 0, 0, 0, v(1), 0, v(2), 0, 0, 0, v(0), v(1), v(2);
            rows.push_back(mx * B);
        }
    r.pairs = int(rows.size());
    if (rows.size() < 3) {
        r.why = "only " + std::to_string(rows.size()) + " sphere pairs give the absolute conic (3 needed)";
        return r;
    }
    auto solve = [&](const std::vector<bool> &use) {
        long n = 0;
        for (bool u : use) n += u;
        Eigen::MatrixXd A(3 * n, 5);
        long k = 0;
        for (size_t i = 0; i < rows.size(); i++)
            if (use[i]) A.middleRows<3>(3 * k++) = rows[i];
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
        return Eigen::Matrix<double, 5, 1>(svd.matrixV().col(4));
    };
    std::vector<bool> use(rows.size(), true);
    Eigen::Matrix<double, 5, 1> wv = solve(use);
    std::vector<double> res(rows.size());
    for (size_t i = 0; i < rows.size(); i++) res[i] = (rows[i] * wv).norm();
    std::vector<double> srt = res;
    std::nth_element(srt.begin(), srt.begin() + long(srt.size() / 2), srt.end());
    const double med = srt[srt.size() / 2];
    int kept = 0;
    for (size_t i = 0; i < rows.size(); i++) kept += (use[i] = res[i] <= 3 * med);
    if (kept >= 3) {
        wv = solve(use);
        r.pairs = kept;
    }
    // omega in pixels: N^T omega_n N, then K from omega = K^-T K^-1 (zero skew)
    Eigen::Matrix3d wn;
    wn << wv(0), 0, wv(2), 0, wv(1), wv(3), wv(2), wv(3), wv(4);
    const Eigen::Matrix3d om = N.transpose() * wn * N;
    const double cx = -om(0, 2) / om(0, 0), cy = -om(1, 2) / om(1, 1);
    const double sc = 1 / (om(2, 2) - om(0, 2) * om(0, 2) / om(0, 0) - om(1, 2) * om(1, 2) / om(1, 1));
    if (!(sc * om(0, 0) > 0) || !(sc * om(1, 1) > 0)) {
        r.why = "the absolute conic from these outlines is not positive definite (too few, too similar or "
                "too distorted outlines)";
        return r;
    }
    r.cam.width = w;
    r.cam.height = h;
    r.cam.fx = 1 / std::sqrt(sc * om(0, 0));
    r.cam.fy = 1 / std::sqrt(sc * om(1, 1));
    r.cam.cx = cx;
    r.cam.cy = cy;
    r.ok = std::isfinite(r.cam.fx) && std::isfinite(r.cam.fy) && std::isfinite(cx) && std::isfinite(cy);
    if (!r.ok) r.why = "the absolute conic from these outlines gives no finite focal length";
    return r;
}

// ---- inputs ------------------------------------------------------------------------------

std::vector<RigFrame> parse_positions_csv(const std::string &text, const std::string &name,
                                          const std::string &dir)
{
    std::vector<RigFrame> out;
    std::istringstream in(text);
    std::string line;
    int ln = 0;
    bool unknown = false;
    while (std::getline(in, line)) {
        ln++;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty() || line[0] == '#') continue;
        if (ln == 1 && line.rfind("image", 0) == 0) { // header
            unknown = line == "image";
            continue;
        }
        std::vector<std::string> f;
        std::stringstream ls(line);
        std::string cell;
        while (std::getline(ls, cell, ',')) f.push_back(cell);
        RigFrame r;
        if (unknown) {
            if (f.size() != 1 || f[0].empty())
                input_error(name, "line " + std::to_string(ln) + ": needs an image name alone");
            r.image = (std::filesystem::path(dir) / f[0]).string();
            r.pos_mm = {NAN, NAN, NAN};
            out.push_back(r);
            if (out.size() > 10000) input_error(name, "more than 10000 positions");
            continue;
        }
        if (f.size() != 4) input_error(name, "line " + std::to_string(ln) + ": needs image,x_mm,y_mm,z_mm");
        r.image = (std::filesystem::path(dir) / f[0]).string();
        for (size_t k = 0; k < 3; k++) {
            char *end = nullptr;
            r.pos_mm[k] = std::strtod(f[k + 1].c_str(), &end);
            if (end == f[k + 1].c_str() || *end != '\0' || !std::isfinite(r.pos_mm[k]) ||
                std::fabs(r.pos_mm[k]) > 1e5)
                input_error(name,
                            "line " + std::to_string(ln) + ": '" + f[k + 1] + "' is not a position in mm");
        }
        out.push_back(r);
        if (out.size() > 10000) input_error(name, "more than 10000 positions");
    }
    if (out.empty()) input_error(name, "no positions");
    return out;
}

Rig parse_rig(const std::string &text, const std::string &path)
{
    json j;
    try {
        j = json::parse(text);
    } catch (const json::exception &e) {
        input_error(path, std::string("not valid JSON: ") + e.what());
    }
    if (!j.is_object()) input_error(path, "must be a JSON object");
    Rig r;
    r.path = path;
    r.radius_mm = json_number(j, "radius_mm", path, 0.1, 1000);
    if (!j.contains("cameras") || !j["cameras"].is_array() || j["cameras"].empty() ||
        j["cameras"].size() > 16)
        input_error(path, "cameras must be an array of 1..16 cameras");
    const std::string dir = std::filesystem::path(path).parent_path().string();
    for (size_t i = 0; i < j["cameras"].size(); i++) {
        const json &c = j["cameras"][i];
        const std::string cn = path + ": cameras[" + std::to_string(i) + "]";
        RigCamera rc;
        if (!c.is_object() || !c.contains("name") || !c["name"].is_string()) input_error(cn, "needs a name");
        if (!c.contains("positions") || !c["positions"].is_string())
            input_error(cn, "needs positions (a CSV file)");
        rc.name = c["name"].get<std::string>();
        rc.width = int(json_number(c, "width", cn, 16, 65535));
        rc.height = int(json_number(c, "height", cn, 16, 65535));
        rc.f_guess = c.contains("f_guess") ? json_number(c, "f_guess", cn, 10, 1e6) : 0;
        const std::string csv = (std::filesystem::path(dir) / c["positions"].get<std::string>()).string();
        rc.frames = parse_positions_csv(read_input_file(csv), csv, dir);
        rc.positions_known = std::isfinite(rc.frames[0].pos_mm[0]);
        if (!r.cameras.empty() && rc.positions_known != r.cameras[0].positions_known)
            input_error(cn, "mixes known and unknown positions with the other cameras");
        if (!rc.positions_known && !r.cameras.empty() && rc.frames.size() != r.cameras[0].frames.size())
            input_error(cn, "has " + std::to_string(rc.frames.size()) + " images, camera " +
                                r.cameras[0].name + " " + std::to_string(r.cameras[0].frames.size()) +
                                " (with unknown positions, row k of every CSV is the same position)");
        r.cameras.push_back(rc);
    }
    return r;
}

Rig load_rig(const std::string &path)
{
    return parse_rig(read_input_file(path), path);
}

std::vector<SphereView> measure_rig_camera(const RigCamera &c)
{
    std::vector<SphereView> out;
    Params dp;
    dp.correction = "none";
    const bc_params bp = to_fixed(dp);
    bc_workspace ws{};
    for (const auto &f : c.frames) {
        const Image img = load_image(f.image);
        if (int(img.width) != c.width || int(img.height) != c.height)
            input_error(f.image, "is " + std::to_string(img.width) + " x " + std::to_string(img.height) +
                                     ", the camera " + c.name + " is " + std::to_string(c.width) + " x " +
                                     std::to_string(c.height));
        const FrameOut fo = detect_float(img, bp, from_fixed(bp), ws);
        std::vector<const SphereOut *> good;
        for (const auto &s : fo.spheres)
            if (!(s.flags & (BC_FLAG_NO_CENTER | BC_FLAG_TRUNCATED | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS)))
                good.push_back(&s);
        if (good.size() != 1)
            input_error(f.image,
                        "shows " + std::to_string(good.size()) +
                            " measurable spheres; one sphere per image is expected (its row in the CSV)");
        SphereView v;
        v.pos_mm = f.pos_mm;
        v.edge = good[0]->edge;
        v.ecx = good[0]->ecx;
        v.ecy = good[0]->ecy;
        v.image = f.image;
        out.push_back(v);
    }
    return out;
}

// ---- the calibration ---------------------------------------------------------------------

CamCalResult calibrate_camera_views(const std::vector<SphereView> &views, double rho, int w, int h,
                                    const std::string &name)
{
    CamCalResult r;
    r.name = name;
    r.spheres = int(views.size());
    std::array<double, 3> rv{}, tv{};
    const Camera c0 = dlt_init(views, w, h, &rv, &tv, name);
    r.init = c0;
    double in[4] = {c0.fx, c0.fy, c0.cx, c0.cy}, d[4] = {0, 0, 0, 0}, k3 = 0, eb = kEdgeBlurStart,
           aa[3] = {rv[0], rv[1], rv[2]}, t[3] = {tv[0], tv[1], tv[2]};
    ceres::Problem prob;
    size_t n = 0;
    std::vector<std::array<double, 3>> Pb(views.size());
    for (size_t k = 0; k < views.size(); k++) {
        Pb[k] = views[k].pos_mm;
        for (const auto &e : views[k].edge) {
            prob.AddResidualBlock(new ceres::AutoDiffCostFunction<OutlineCost, 2, 4, 4, 1, 1, 3, 3, 3>(
                                      new OutlineCost{e[0], e[1], rho}),
                                  new ceres::HuberLoss(1.0), in, d, &k3, &eb, aa, t, Pb[k].data());
            n++;
        }
        prob.SetParameterBlockConstant(Pb[k].data()); // the stage knows where the sphere is
    }
    prob.SetParameterBlockConstant(&k3);
    const ceres::Solver::Summary sum = solve_outlines(prob, ceres::DENSE_QR, 200);
    if (sum.termination_type != ceres::CONVERGENCE) r.warnings.push_back("bundle adjustment: " + sum.message);
    r.cam.width = w;
    r.cam.height = h;
    r.cam.fx = in[0];
    r.cam.fy = in[1];
    r.cam.cx = in[2];
    r.cam.cy = in[3];
    r.cam.dist = {d[0], d[1], d[2], d[3], k3};
    r.rvec = {aa[0], aa[1], aa[2]};
    r.tvec = {t[0], t[1], t[2]};
    r.edge_blur = eb;
    // residuals: the distance of each point to its predicted outline
    std::vector<double> dist;
    double s2 = 0, zbar = 0;
    for (const auto &v : views) {
        for (const auto &e : v.edge) {
            double res[2];
            OutlineCost{e[0], e[1], rho}(in, d, &k3, &eb, aa, t, v.pos_mm.data(), res);
            const double dd = std::hypot(res[0], res[1]);
            dist.push_back(dd);
            s2 += dd * dd;
            r.worst = std::max(r.worst, dd);
        }
        double C[3];
        const double P[3] = {v.pos_mm[0], v.pos_mm[1], v.pos_mm[2]};
        ceres::AngleAxisRotatePoint(aa, P, C);
        zbar += (C[2] + t[2]) / double(views.size());
    }
    r.mean_depth_mm = zbar;
    r.points = int(n);
    r.rms = std::sqrt(s2 / double(n));
    r.outliers = count_outliers(dist);
    // covariance, scaled by the residual variance (one degree of freedom per point: the residual lies
    // along the outline's normal)
    const int p = 14;
    const double s2r = s2 / double(std::max<size_t>(1, n - size_t(p)));
    r.names = kParamNames;
    r.values = {in[0], in[1], in[2], in[3], d[0], d[1], d[2], d[3], aa[0], aa[1], aa[2], t[0], t[1], t[2]};
    r.sigma.assign(size_t(p), NAN);
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance cov(co);
    const std::vector<const double *> blocks = {in, d, aa, t};
    std::vector<std::pair<const double *, const double *>> pairs = {{&eb, &eb}};
    for (size_t i = 0; i < blocks.size(); i++)
        for (size_t j = i; j < blocks.size(); j++) pairs.push_back({blocks[i], blocks[j]});
    Eigen::Matrix<double, 14, 14, Eigen::RowMajor> Cm;
    double veb = NAN;
    if (cov.Compute(pairs, &prob) && cov.GetCovarianceMatrix(blocks, Cm.data()) &&
        cov.GetCovarianceBlock(&eb, &eb, &veb)) {
        Cm *= s2r;
        r.edge_blur_sigma = std::sqrt(std::max(0.0, veb * s2r));
        for (int i = 0; i < p; i++) r.sigma[size_t(i)] = std::sqrt(std::max(0.0, Cm(i, i)));
        r.cov.assign(Cm.data(), Cm.data() + p * p);
        // projection uncertainty of a fixed point at the mean depth, over the image
        fill_uncertainty_grid(r);
    } else
        r.warnings.push_back(
            "covariance is rank-deficient: some parameters are not determined by these spheres");
    if (r.outliers) r.warnings.push_back(std::to_string(r.outliers) + " outline points are outliers");
    return r;
}

namespace
{
// u, v of a stage point through the parameter vector {fx fy cx cy k1 k2 p1 p2 rx ry rz tx ty tz} (k3 given)
void project_q(const double *q, double k3, const double *Xw, double *uv)
{
    double C[3];
    ceres::AngleAxisRotatePoint(q + 8, Xw, C);
    for (int k = 0; k < 3; k++) C[k] += q[11 + k];
    double xd, yd;
    distort(q + 4, k3, C[0] / C[2], C[1] / C[2], xd, yd);
    uv[0] = q[0] * xd + q[2];
    uv[1] = q[1] * yd + q[3];
}
} // namespace

double projection_sigma(const CamCalResult &r, const std::array<double, 3> &X)
{
    if (r.cov.size() != 14 * 14) return NAN;
    const double Xw[3] = {X[0], X[1], X[2]};
    Eigen::Matrix<double, 2, 14> Jm;
    for (int k = 0; k < 14; k++) {
        double a[14], b[14], ua[2], ub[2];
        std::copy(r.values.begin(), r.values.end(), a);
        std::copy(r.values.begin(), r.values.end(), b);
        const double hh = 1e-6 * std::max(1e-3, std::fabs(a[k]));
        a[k] += hh;
        b[k] -= hh;
        project_q(a, r.cam.dist[4], Xw, ua);
        project_q(b, r.cam.dist[4], Xw, ub);
        Jm(0, k) = (ua[0] - ub[0]) / (2 * hh);
        Jm(1, k) = (ua[1] - ub[1]) / (2 * hh);
    }
    const Eigen::Map<const Eigen::Matrix<double, 14, 14, Eigen::RowMajor>> C(r.cov.data());
    const Eigen::Matrix2d S = Jm * C * Jm.transpose();
    return std::sqrt(std::max(0.0, S(0, 0) + S(1, 1)));
}

std::array<double, 3> stage_point_at(const CamCalResult &r, double u, double v, double depth)
{
    const double d[4] = {r.cam.dist[0], r.cam.dist[1], r.cam.dist[2], r.cam.dist[3]};
    double x, y;
    undistort(d, r.cam.dist[4], (u - r.cam.cx) / r.cam.fx, (v - r.cam.cy) / r.cam.fy, x, y);
    double Xc[3] = {x * depth - r.tvec[0], y * depth - r.tvec[1], depth - r.tvec[2]}, Xw[3],
           na[3] = {-r.rvec[0], -r.rvec[1], -r.rvec[2]};
    ceres::AngleAxisRotatePoint(na, Xc, Xw);
    return {Xw[0], Xw[1], Xw[2]};
}

namespace
{
// the 1 sigma of a fixed point at the spheres' mean depth on a 9 x 7 grid over the image
void fill_uncertainty_grid(CamCalResult &r)
{
    r.grid_nx = 9;
    r.grid_ny = 7;
    r.grid_sigma.clear();
    for (int gy = 0; gy < r.grid_ny; gy++)
        for (int gx = 0; gx < r.grid_nx; gx++) {
            const double u = (r.cam.width - 1) * (gx + 0.5) / r.grid_nx,
                         v = (r.cam.height - 1) * (gy + 0.5) / r.grid_ny;
            r.grid_sigma.push_back(projection_sigma(r, stage_point_at(r, u, v, r.mean_depth_mm)));
        }
}
} // namespace

namespace
{
// The start K of a camera with unknown positions: the caller's, else the absolute conic of its outlines,
// checked against f_guess when one is given (within a factor 1.5), else f_guess at the image centre.
Camera start_intrinsics(const std::vector<SphereView> &v, const RigCamera &rc, const Camera *given,
                        std::string &note)
{
    if (given) {
        note = "given";
        return *given;
    }
    const IacResult iac = iac_intrinsics(v, rc.width, rc.height);
    Camera g;
    g.width = rc.width;
    g.height = rc.height;
    g.fx = g.fy = rc.f_guess;
    g.cx = (rc.width - 1) / 2.0;
    g.cy = (rc.height - 1) / 2.0;
    const bool agrees =
        rc.f_guess > 0 ? iac.cam.fx < 1.5 * rc.f_guess && iac.cam.fx > rc.f_guess / 1.5 : true;
    if (iac.ok && agrees) {
        note = "absolute conic (" + std::to_string(iac.pairs) + " sphere pairs)";
        return iac.cam;
    }
    if (!(rc.f_guess > 0))
        input_error(rc.name, "the absolute conic gives no start (" + iac.why +
                                 "); give f_guess, a rough focal length in px, in RIG.json");
    note = iac.ok
               ? "f_guess (the absolute conic's f " + std::to_string(iac.cam.fx) + " px is over 1.5x off it)"
               : "f_guess (" + iac.why + ")";
    return g;
}
} // namespace

std::vector<CamCalResult> calibrate_rig_unknown(const std::vector<std::vector<SphereView>> &views, double rho,
                                                const std::vector<RigCamera> &cams,
                                                const std::vector<Camera> *start)
{
    const size_t N = cams.size(), K = views.empty() ? 0 : views[0].size();
    if (K < 6) throw std::runtime_error("calibrate-camera: unknown positions need 6 or more spheres");
    struct Cam {
        double in[4], d[4] = {0, 0, 0, 0}, k3 = 0, eb = kEdgeBlurStart, aa[3] = {0, 0, 0}, t[3] = {0, 0, 0};
    };
    std::vector<Cam> c(N);
    std::vector<std::vector<Eigen::Vector3d>> C(N, std::vector<Eigen::Vector3d>(K));
    std::vector<Camera> init(N);
    std::vector<std::string> init_note(N);
    for (size_t i = 0; i < N; i++) {
        init[i] = start_intrinsics(views[i], cams[i], start ? &(*start)[i] : nullptr, init_note[i]);
        c[i].in[0] = init[i].fx;
        c[i].in[1] = init[i].fy;
        c[i].in[2] = init[i].cx;
        c[i].in[3] = init[i].cy;
        for (size_t k = 0; k < K; k++) { // the tangent cone with the rough K: direction and distance
            std::vector<double> xs, ys;
            for (const auto &e : views[i][k].edge) {
                xs.push_back((e[0] - c[i].in[2]) / c[i].in[0]);
                ys.push_back((e[1] - c[i].in[3]) / c[i].in[1]);
            }
            double xc, yc, sa;
            std::array<double, 3> dir;
            if (!cone_fit_d(xs, ys, xc, yc, sa, dir) || !(sa > 0))
                input_error(views[i][k].image, "its outline does not fit a sphere's tangent cone");
            C[i][k] = Eigen::Vector3d(dir[0], dir[1], dir[2]) * (rho / sa);
        }
    }
    // relative poses from the cone centres: camera 0 -> camera i
    for (size_t i = 1; i < N; i++) {
        Eigen::Matrix3Xd a(3, long(K)), b(3, long(K));
        for (size_t k = 0; k < K; k++) {
            a.col(long(k)) = C[0][k];
            b.col(long(k)) = C[i][k];
        }
        const Eigen::Matrix4d T = Eigen::umeyama(a, b, false);
        const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
        double Rc[9];
        for (int p = 0; p < 3; p++)
            for (int q = 0; q < 3; q++) Rc[3 * q + p] = R(p, q);
        ceres::RotationMatrixToAngleAxis(Rc, c[i].aa);
        for (int q = 0; q < 3; q++) c[i].t[q] = T(q, 3);
    }
    std::vector<std::array<double, 3>> P(K);
    for (size_t k = 0; k < K; k++) P[k] = {C[0][k](0), C[0][k](1), C[0][k](2)};
    ceres::Problem prob;
    std::vector<size_t> npts(N, 0);
    for (size_t i = 0; i < N; i++) {
        for (size_t k = 0; k < K; k++)
            for (const auto &e : views[i][k].edge) {
                prob.AddResidualBlock(new ceres::AutoDiffCostFunction<OutlineCost, 2, 4, 4, 1, 1, 3, 3, 3>(
                                          new OutlineCost{e[0], e[1], rho}),
                                      new ceres::HuberLoss(1.0), c[i].in, c[i].d, &c[i].k3, &c[i].eb, c[i].aa,
                                      c[i].t, P[k].data());
                npts[i]++;
            }
        prob.SetParameterBlockConstant(&c[i].k3);
    }
    prob.SetParameterBlockConstant(c[0].aa); // camera 0 is the reference frame
    prob.SetParameterBlockConstant(c[0].t);
    const ceres::Solver::Summary sum = solve_outlines(prob, ceres::DENSE_SCHUR, 300);
    // covariance of each camera's 14 parameters (camera 0's pose is fixed: zero)
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double *, const double *>> pairs;
    for (size_t i = 0; i < N; i++) {
        const std::vector<const double *> b = {c[i].in, c[i].d, c[i].aa, c[i].t};
        pairs.push_back({&c[i].eb, &c[i].eb});
        for (size_t p = 0; p < b.size(); p++)
            for (size_t q = p; q < b.size(); q++) pairs.push_back({b[p], b[q]});
    }
    const bool have_cov = cov.Compute(pairs, &prob);
    std::vector<CamCalResult> out;
    for (size_t i = 0; i < N; i++) {
        CamCalResult r;
        r.name = cams[i].name;
        r.spheres = int(K);
        r.points = int(npts[i]);
        Camera &m = r.cam;
        m.width = cams[i].width;
        m.height = cams[i].height;
        m.fx = c[i].in[0];
        m.fy = c[i].in[1];
        m.cx = c[i].in[2];
        m.cy = c[i].in[3];
        m.dist = {c[i].d[0], c[i].d[1], c[i].d[2], c[i].d[3], 0};
        r.init = init[i];
        r.init_note = init_note[i];
        r.rvec = {c[i].aa[0], c[i].aa[1], c[i].aa[2]};
        r.tvec = {c[i].t[0], c[i].t[1], c[i].t[2]};
        r.edge_blur = c[i].eb;
        if (sum.termination_type != ceres::CONVERGENCE)
            r.warnings.push_back("bundle adjustment: " + sum.message);
        r.warnings.push_back(
            "unknown positions: the principal point is held only by the outlines' shapes (1 sigma about 1 px "
            "on the renders of docs/camcal.md, against under 0.1 px with stage-known positions), and it "
            "trades "
            "against a rotation of the whole scene. Use stage-known positions for metrology");
        std::vector<double> dist;
        double s2 = 0, zbar = 0;
        for (size_t k = 0; k < K; k++) {
            for (const auto &e : views[i][k].edge) {
                double res[2];
                OutlineCost{e[0], e[1], rho}(c[i].in, c[i].d, &c[i].k3, &c[i].eb, c[i].aa, c[i].t,
                                             P[k].data(), res);
                const double dd = std::hypot(res[0], res[1]);
                dist.push_back(dd);
                s2 += dd * dd;
                r.worst = std::max(r.worst, dd);
            }
            double X[3];
            ceres::AngleAxisRotatePoint(c[i].aa, P[k].data(), X);
            zbar += (X[2] + c[i].t[2]) / double(K);
        }
        r.mean_depth_mm = zbar;
        r.rms = std::sqrt(s2 / double(npts[i]));
        r.outliers = count_outliers(dist);
        r.names = kParamNames;
        r.values = {c[i].in[0], c[i].in[1], c[i].in[2], c[i].in[3], c[i].d[0], c[i].d[1], c[i].d[2],
                    c[i].d[3],  c[i].aa[0], c[i].aa[1], c[i].aa[2], c[i].t[0], c[i].t[1], c[i].t[2]};
        r.sigma.assign(14, NAN);
        // the residual variance, this camera's points less its parameters and its share of the positions
        const double s2r = s2 / double(std::max<size_t>(1, npts[i] - 14 - 3 * K / N));
        Eigen::Matrix<double, 14, 14, Eigen::RowMajor> Cm;
        const std::vector<const double *> blocks = {c[i].in, c[i].d, c[i].aa, c[i].t};
        double veb = NAN;
        if (have_cov && cov.GetCovarianceMatrix(blocks, Cm.data()) &&
            cov.GetCovarianceBlock(&c[i].eb, &c[i].eb, &veb)) {
            Cm *= s2r;
            r.edge_blur_sigma = std::sqrt(std::max(0.0, veb * s2r));
            for (int q = 0; q < 14; q++) r.sigma[size_t(q)] = std::sqrt(std::max(0.0, Cm(q, q)));
            r.cov.assign(Cm.data(), Cm.data() + 14 * 14);
            fill_uncertainty_grid(r);
        } else
            r.warnings.push_back(
                "covariance is rank-deficient: some parameters are not determined by these spheres");
        out.push_back(r);
    }
    return out;
}

Camera opencv_on_ellipse_centres(const std::vector<SphereView> &views, int w, int h, const Camera &init,
                                 std::array<double, 3> *rvec, std::array<double, 3> *tvec)
{
    std::vector<cv::Point3f> obj;
    std::vector<cv::Point2f> img;
    for (const auto &v : views) {
        obj.emplace_back(float(v.pos_mm[0]), float(v.pos_mm[1]), float(v.pos_mm[2]));
        img.emplace_back(float(v.ecx), float(v.ecy));
    }
    cv::Mat K = (cv::Mat_<double>(3, 3) << init.fx, 0, init.cx, 0, init.fy, init.cy, 0, 0, 1);
    cv::Mat D = cv::Mat::zeros(1, 5, CV_64F);
    std::vector<cv::Mat> rv, tv;
    cv::calibrateCamera(std::vector<std::vector<cv::Point3f>>{obj},
                        std::vector<std::vector<cv::Point2f>>{img}, cv::Size(w, h), K, D, rv, tv,
                        cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_FIX_K3);
    Camera c;
    c.width = w;
    c.height = h;
    c.fx = K.at<double>(0, 0);
    c.fy = K.at<double>(1, 1);
    c.cx = K.at<double>(0, 2);
    c.cy = K.at<double>(1, 2);
    for (int i = 0; i < 5; i++) c.dist[size_t(i)] = D.at<double>(0, i);
    for (int k = 0; k < 3; k++) {
        (*rvec)[size_t(k)] = rv[0].at<double>(k);
        (*tvec)[size_t(k)] = tv[0].at<double>(k);
    }
    return c;
}

// ---- the rig renderer ---------------------------------------------------------------------

namespace
{

struct SimCam {
    bcr_camera cam;
    Eigen::Matrix3d R; // stage -> camera
    Eigen::Vector3d t;
};

SimCam sim_camera(const RigSimSpec &s, int i)
{
    SimCam c{};
    c.cam.width = s.width;
    c.cam.height = s.height;
    c.cam.fx = s.f * (1 + 0.04 * i);
    c.cam.fy = c.cam.fx * 1.0003;
    c.cam.cx = (s.width - 1) / 2.0 + 7.3 - 11.0 * i;
    c.cam.cy = (s.height - 1) / 2.0 - 5.1 + 4.0 * i;
    c.cam.dist[0] = s.k1 * (1 - 0.3 * i);
    c.cam.dist[1] = 0.06;
    c.cam.dist[2] = 0.0004;
    c.cam.dist[3] = -0.0003;
    c.cam.dist[4] = 0;
    const double th = (i - (s.cameras - 1) / 2.0) * s.sep_deg * M_PI / 180;
    const Eigen::Vector3d ctr(-s.distance_mm * std::sin(th), 0,
                              -s.distance_mm * std::cos(th)); // camera centre
    const Eigen::Vector3d z = -ctr.normalized(), y(0, 1, 0), x = y.cross(z);
    c.R.row(0) = x;
    c.R.row(1) = y;
    c.R.row(2) = z;
    c.t = -c.R * ctr;
    return c;
}

// where a stage point's sphere images, and whether all of it (with the rays' margin) is in the frame
bool visible(const SimCam &c, const Eigen::Vector3d &P, double rho, double *u, double *v)
{
    const Eigen::Vector3d X = c.R * P + c.t;
    if (X(2) < 100) return false;
    double xd, yd;
    bcr_distort(&c.cam, X(0) / X(2), X(1) / X(2), &xd, &yd);
    *u = c.cam.fx * xd + c.cam.cx;
    *v = c.cam.fy * yd + c.cam.cy;
    const double rpx = c.cam.fx * rho / X(2) * 1.15 + 12;
    return *u > rpx && *v > rpx && *u < c.cam.width - 1 - rpx && *v < c.cam.height - 1 - rpx;
}

} // namespace

namespace
{
// the cameras and the stage positions every camera sees (positions, then held-out ones)
void rig_layout(const RigSimSpec &s, std::vector<SimCam> &cams, std::vector<Eigen::Vector3d> &pos)
{
    if (s.cameras < 1 || s.cameras > 8) throw std::runtime_error("rig-simulate: 1..8 cameras");
    if (s.positions < 6) throw std::runtime_error("rig-simulate: 6 or more positions");
    for (int i = 0; i < s.cameras; i++) cams.push_back(sim_camera(s, i));
    // stage positions seen by every camera, spread through the volume
    std::mt19937_64 rng(s.seed);
    std::uniform_real_distribution<double> U(-1, 1);
    for (int tries = 0; tries < 200000 && int(pos.size()) < s.positions + s.heldout; tries++) {
        const Eigen::Vector3d P(300 * U(rng), 220 * U(rng), 200 * U(rng));
        bool ok = true;
        for (const auto &c : cams) {
            double u, v;
            ok = ok && visible(c, P, s.radius_mm, &u, &v);
        }
        if (ok) pos.push_back(P);
    }
    if (int(pos.size()) < s.positions + s.heldout)
        throw std::runtime_error(
            "rig-simulate: too few positions are seen by every camera; reduce --separation-deg");
}

bcr_scene frame_scene(const RigSimSpec &s, const SimCam &c, const Eigen::Vector3d &P, uint64_t seed)
{
    bcr_scene sc;
    bcr_scene_default(&sc);
    sc.cam = c.cam;
    sc.noise = s.noise_dn;
    sc.blur = s.blur_px;
    sc.bits = s.bits;
    sc.seed = seed;
    sc.nspheres = 1;
    const Eigen::Vector3d X = c.R * P + c.t;
    sc.s[0] = {{X(0), X(1), X(2)}, s.radius_mm};
    return sc;
}
} // namespace

json simulate_rig(const RigSimSpec &s, const std::string &dir, bool progress)
{
    std::vector<SimCam> cams;
    std::vector<Eigen::Vector3d> pos;
    rig_layout(s, cams, pos);
    std::filesystem::create_directories(dir);
    json rig = {{"radius_mm", s.radius_mm}, {"cameras", json::array()}};
    json truth = {{"cameras", json::array()}, {"radius_mm", s.radius_mm}};
    for (int i = 0; i < s.cameras; i++) {
        const SimCam &c = cams[size_t(i)];
        const std::string name = "cam" + std::to_string(i);
        std::filesystem::create_directories(dir + "/" + name);
        std::ofstream csv(dir + "/" + name + ".csv");
        csv << (s.unknown_positions ? "image\n" : "image,x_mm,y_mm,z_mm\n");
        json held = json::array();
        for (size_t k = 0; k < pos.size(); k++) {
            bcr_scene sc = frame_scene(s, c, pos[k], s.seed * 1000003 + uint64_t(i) * 1009 + k);
            double u, v, uu, vu;
            bcr_truth(&sc, 0, &u, &v, &uu, &vu);
            if (int(k) >= s.positions) { // held out: truth only
                held.push_back({{"stage_mm", {pos[k](0), pos[k](1), pos[k](2)}}, {"u", u}, {"v", v}});
                continue;
            }
            char fn[64];
            std::snprintf(fn, sizeof fn, "%s/p%03zu.pgm", name.c_str(), k);
            save_pgm(dir + "/" + fn, render_image(sc));
            if (s.unknown_positions)
                csv << fn << "\n";
            else
                csv << fn << "," << pos[k](0) << "," << pos[k](1) << "," << pos[k](2) << "\n";
            if (progress && isatty(2)) {
                std::fprintf(stderr, "\r  rig-simulate: %s frame %zu/%d", name.c_str(), k + 1, s.positions);
                std::fflush(stderr);
            }
        }
        Eigen::AngleAxisd aa(c.R);
        const Eigen::Vector3d rv = aa.angle() * aa.axis();
        rig["cameras"].push_back({{"name", name},
                                  {"positions", name + ".csv"},
                                  {"width", s.width},
                                  {"height", s.height},
                                  {"f_guess", std::round(s.f)}});
        truth["cameras"].push_back(
            {{"name", name},
             {"fx", c.cam.fx},
             {"fy", c.cam.fy},
             {"cx", c.cam.cx},
             {"cy", c.cam.cy},
             {"dist", {c.cam.dist[0], c.cam.dist[1], c.cam.dist[2], c.cam.dist[3], c.cam.dist[4]}},
             {"rvec", {rv(0), rv(1), rv(2)}},
             {"tvec", {c.t(0), c.t(1), c.t(2)}},
             {"heldout", held}});
    }
    if (progress && isatty(2)) std::fprintf(stderr, "\n");
    std::ofstream(dir + "/rig.json") << rig.dump(1) << "\n";
    std::ofstream(dir + "/truth.json") << truth.dump(1) << "\n";
    return truth;
}

CamScore score_camera(const Camera &cam, const std::array<double, 3> &rvec, const std::array<double, 3> &tvec,
                      const json &t)
{
    CamScore s;
    s.f_err_pct = 100 * (cam.fx - t["fx"].get<double>()) / t["fx"].get<double>();
    s.fy_err_pct = 100 * (cam.fy - t["fy"].get<double>()) / t["fy"].get<double>();
    s.cx_err = cam.cx - t["cx"].get<double>();
    s.cy_err = cam.cy - t["cy"].get<double>();
    double s2 = 0;
    for (const auto &h : t["heldout"]) {
        const std::array<double, 3> P = {h["stage_mm"][0].get<double>(), h["stage_mm"][1].get<double>(),
                                         h["stage_mm"][2].get<double>()};
        const auto uv = project_center(cam, rvec, tvec, P);
        const double e = std::hypot(uv[0] - h["u"].get<double>(), uv[1] - h["v"].get<double>());
        s2 += e * e;
        s.heldout_worst = std::max(s.heldout_worst, e);
        s.heldout++;
    }
    s.heldout_rms = s.heldout ? std::sqrt(s2 / s.heldout) : 0;
    return s;
}

namespace
{
Eigen::Matrix3d rot_of(const std::array<double, 3> &rv)
{
    double R[9];
    ceres::AngleAxisToRotationMatrix(rv.data(), R); // column-major
    Eigen::Matrix3d M;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M(i, j) = R[3 * j + i];
    return M;
}
double angle_deg(const Eigen::Matrix3d &R)
{
    return Eigen::AngleAxisd(R).angle() * 180 / M_PI;
}
} // namespace

int cmd_calibrate_camera(const std::string &rigp, const std::string &out, const std::string &truthp,
                         bool opencv, bool json_out)
{
    const Rig rig = load_rig(rigp);
    json truth;
    if (!truthp.empty()) {
        try {
            truth = json::parse(read_input_file(truthp));
        } catch (const json::exception &e) {
            input_error(truthp, std::string("not valid JSON: ") + e.what());
        }
    }
    if (!out.empty()) std::filesystem::create_directories(out);
    json jr = {{"rig", rigp}, {"cameras", json::array()}, {"relative_poses", json::array()}};
    std::vector<CamCalResult> res;
    std::vector<std::vector<SphereView>> allviews;
    const bool known = rig.cameras[0].positions_known;
    for (const RigCamera &rc : rig.cameras) {
        if (!json_out && isatty(2))
            std::fprintf(stderr, "  calibrate-camera: measuring %s (%zu frames)\n", rc.name.c_str(),
                         rc.frames.size());
        allviews.push_back(measure_rig_camera(rc));
        if (known)
            res.push_back(
                calibrate_camera_views(allviews.back(), rig.radius_mm, rc.width, rc.height, rc.name));
    }
    if (!known) res = calibrate_rig_unknown(allviews, rig.radius_mm, rig.cameras);
    jr["positions"] = known ? "stage-known" : "unknown (solved, scale from the radius)";
    for (size_t ci = 0; ci < rig.cameras.size(); ci++) {
        const RigCamera &rc = rig.cameras[ci];
        const std::vector<SphereView> &views = allviews[ci];
        CamCalResult &r = res[ci];
        json jc = {
            {"name", rc.name},
            {"fx", r.cam.fx},
            {"fy", r.cam.fy},
            {"cx", r.cam.cx},
            {"cy", r.cam.cy},
            {"dist", r.cam.dist},
            {"rvec_stage_to_camera", r.rvec},
            {"tvec_stage_to_camera_mm", r.tvec},
            {"rms_px", r.rms},
            {"worst_px", r.worst},
            {"points", r.points},
            {"spheres", r.spheres},
            {"outliers", r.outliers},
            {"warnings", r.warnings},
            {"edge_blur_px2", {{"value", r.edge_blur}, {"sigma", r.edge_blur_sigma}}},
            {"initial_solve",
             {{"method", known ? "DLT on the ellipse centres" : r.init_note},
              {"fx", r.init.fx},
              {"fy", r.init.fy},
              {"cx", r.init.cx},
              {"cy", r.init.cy}}},
            {"projection_sigma_px",
             {{"nx", r.grid_nx}, {"ny", r.grid_ny}, {"depth_mm", r.mean_depth_mm}, {"sigma", r.grid_sigma}}}};
        json sg = json::object();
        for (size_t i = 0; i < r.names.size(); i++) sg[r.names[i]] = r.sigma[i];
        jc["sigma"] = sg;
        if (!out.empty()) {
            save_camera_yaml(out + "/" + rc.name + ".yaml", r.cam);
            jc["yaml"] = out + "/" + rc.name + ".yaml";
            if (!r.grid_sigma.empty())
                heatmap_png(out + "/" + rc.name + "_uncertainty.png",
                            rc.name + ": projection 1 sigma at " + std::to_string(int(r.mean_depth_mm)) +
                                " mm, px",
                            r.grid_sigma, r.grid_nx, r.grid_ny, 0, rc.width - 1, 0, rc.height - 1);
        }
        if (!truth.is_null() && ci < truth["cameras"].size()) {
            json tc = truth["cameras"][ci];
            if (!known) { // our frame is camera 0's: carry the held-out stage points there with the truth's
                          // pose
                const json &t0 = truth["cameras"][0];
                const std::array<double, 3> rv0 = {t0["rvec"][0].get<double>(), t0["rvec"][1].get<double>(),
                                                   t0["rvec"][2].get<double>()};
                for (auto &h : tc["heldout"]) {
                    const double P[3] = {h["stage_mm"][0].get<double>(), h["stage_mm"][1].get<double>(),
                                         h["stage_mm"][2].get<double>()};
                    double X[3];
                    ceres::AngleAxisRotatePoint(rv0.data(), P, X);
                    for (int k = 0; k < 3; k++) X[k] += t0["tvec"][size_t(k)].get<double>();
                    h["stage_mm"] = {X[0], X[1], X[2]};
                }
            }
            const CamScore s = score_camera(r.cam, r.rvec, r.tvec, tc);
            jc["truth"] = {{"f_error_percent", s.f_err_pct},
                           {"cx_error_px", s.cx_err},
                           {"cy_error_px", s.cy_err},
                           {"heldout_rms_px", s.heldout_rms},
                           {"heldout_worst_px", s.heldout_worst},
                           {"heldout", s.heldout}};
            if (opencv && known) {
                std::array<double, 3> orv, otv;
                const Camera oc = opencv_on_ellipse_centres(views, rc.width, rc.height, r.init, &orv, &otv);
                const CamScore os = score_camera(oc, orv, otv, tc);
                jc["opencv_ellipse_centres"] = {{"fx", oc.fx},
                                                {"f_error_percent", os.f_err_pct},
                                                {"cx_error_px", os.cx_err},
                                                {"cy_error_px", os.cy_err},
                                                {"heldout_rms_px", os.heldout_rms}};
            }
        }
        if (!json_out) {
            std::printf("%s: %d spheres, %d outline points; rms %.4f px, worst %.4f px, %d outliers\n",
                        rc.name.c_str(), r.spheres, r.points, r.rms, r.worst, r.outliers);
            std::printf("  start (%s): f %.1f %.1f, principal point %.1f %.1f\n",
                        known ? "DLT on the ellipse centres" : r.init_note.c_str(), r.init.fx, r.init.fy,
                        r.init.cx, r.init.cy);
            for (size_t i = 0; i < 8; i++)
                std::printf("  %-4s %14.6f +- %.3g\n", r.names[i].c_str(), r.values[i], r.sigma[i]);
            std::printf(
                "  edge blur %.3f +- %.3g px^2 (the PSF's variance with the pixel and edge operator)\n",
                r.edge_blur, r.edge_blur_sigma);
            if (!r.grid_sigma.empty())
                std::printf(
                    "  projection 1 sigma at %.0f mm: %.4f px at the centre, %.4f px worst over the image\n",
                    r.mean_depth_mm, r.grid_sigma[r.grid_sigma.size() / 2],
                    *std::max_element(r.grid_sigma.begin(), r.grid_sigma.end()));
            if (jc.contains("truth"))
                std::printf(
                    "  against truth: f %+.4f%%, principal point %+.3f, %+.3f px; held-out centres %.4f px "
                    "rms "
                    "(worst %.4f, %d)\n",
                    jc["truth"]["f_error_percent"].get<double>(), jc["truth"]["cx_error_px"].get<double>(),
                    jc["truth"]["cy_error_px"].get<double>(), jc["truth"]["heldout_rms_px"].get<double>(),
                    jc["truth"]["heldout_worst_px"].get<double>(), jc["truth"]["heldout"].get<int>());
            if (jc.contains("opencv_ellipse_centres"))
                std::printf("  OpenCV calibrateCamera on ellipse centres: f %+.4f%%, principal point %+.3f, "
                            "%+.3f px; "
                            "held-out centres %.4f px rms\n",
                            jc["opencv_ellipse_centres"]["f_error_percent"].get<double>(),
                            jc["opencv_ellipse_centres"]["cx_error_px"].get<double>(),
                            jc["opencv_ellipse_centres"]["cy_error_px"].get<double>(),
                            jc["opencv_ellipse_centres"]["heldout_rms_px"].get<double>());
            for (const auto &w : r.warnings) std::printf("  warning: %s\n", w.c_str());
        }
        jr["cameras"].push_back(jc);
    }
    // relative poses: camera i from camera 0, with a 1 sigma of the rotation angle drawn from both poses'
    // covariances
    for (size_t i = 1; i < res.size(); i++) {
        const Eigen::Matrix3d R0 = rot_of(res[0].rvec), Ri = rot_of(res[i].rvec);
        const Eigen::Matrix3d Rrel = Ri * R0.transpose();
        const Eigen::Vector3d t0(res[0].tvec[0], res[0].tvec[1], res[0].tvec[2]),
            ti(res[i].tvec[0], res[i].tvec[1], res[i].tvec[2]);
        const Eigen::Vector3d trel = ti - Rrel * t0;
        double sig = NAN;
        if (!res[0].cov.empty() && !res[i].cov.empty()) {
            std::mt19937_64 rng(7);
            std::normal_distribution<double> g;
            auto draw = [&](const CamCalResult &r) {
                Eigen::Matrix3d C;
                for (int a = 0; a < 3; a++)
                    for (int b = 0; b < 3; b++) C(a, b) = r.cov[size_t((8 + a) * 14 + 8 + b)];
                const Eigen::LLT<Eigen::Matrix3d> L(C);
                const Eigen::Vector3d z(g(rng), g(rng), g(rng));
                const Eigen::Vector3d dv = Eigen::Matrix3d(L.matrixL()) * z;
                return std::array<double, 3>{r.rvec[0] + dv(0), r.rvec[1] + dv(1), r.rvec[2] + dv(2)};
            };
            double s2 = 0;
            const int N = 400;
            for (int k = 0; k < N; k++) {
                const Eigen::Matrix3d Rs = rot_of(draw(res[i])) * rot_of(draw(res[0])).transpose();
                const double a = angle_deg(Rs * Rrel.transpose());
                s2 += a * a / N;
            }
            sig = std::sqrt(s2);
        }
        Eigen::AngleAxisd raa(Rrel);
        json jp = {
            {"from", res[0].name},
            {"to", res[i].name},
            {"rotation_deg", raa.angle() * 180 / M_PI},
            {"rvec", {raa.angle() * raa.axis()(0), raa.angle() * raa.axis()(1), raa.angle() * raa.axis()(2)}},
            {"tvec_mm", {trel(0), trel(1), trel(2)}},
            {"rotation_sigma_deg", sig}};
        if (!truth.is_null() && i < truth["cameras"].size()) {
            auto tr = [&](size_t k) {
                const json &c = truth["cameras"][k]["rvec"];
                return rot_of({c[0].get<double>(), c[1].get<double>(), c[2].get<double>()});
            };
            const Eigen::Matrix3d Rt = tr(i) * tr(0).transpose();
            jp["rotation_error_deg"] = angle_deg(Rrel * Rt.transpose());
        }
        if (!json_out) {
            std::printf("relative pose %s -> %s: rotation %.4f deg +- %.5f, translation %.2f %.2f %.2f mm",
                        res[0].name.c_str(), res[i].name.c_str(), jp["rotation_deg"].get<double>(), sig,
                        trel(0), trel(1), trel(2));
            if (jp.contains("rotation_error_deg"))
                std::printf("; against truth %.5f deg", jp["rotation_error_deg"].get<double>());
            std::printf("\n");
        }
        jr["relative_poses"].push_back(jp);
    }
    if (!out.empty()) std::ofstream(out + "/calibration.json") << jr.dump(1) << "\n";
    if (json_out) std::cout << jr.dump() << "\n";
    return 0;
}

CamMc camcal_monte_carlo(const RigSimSpec &s, int trials, bool progress)
{
    std::vector<SimCam> cams;
    std::vector<Eigen::Vector3d> pos;
    rig_layout(s, cams, pos);
    const SimCam &c = cams[0];
    // noise-free renders once; each trial draws fresh noise over them
    std::vector<bcr_scene> sc;
    std::vector<std::vector<float>> clean;
    const size_t npx = size_t(s.width) * size_t(s.height);
    std::vector<double> work(2 * npx);
    for (int k = 0; k < s.positions; k++) {
        sc.push_back(frame_scene(s, c, pos[size_t(k)], 0));
        if (bcr_render_clean(&sc.back(), work.data()) != 0)
            throw std::runtime_error("monte carlo: render failed");
        clean.emplace_back(work.begin(), work.begin() + long(npx));
    }
    Params dp;
    dp.correction = "none";
    const bc_params bp = to_fixed(dp);
    bc_workspace ws{};
    CamMc r;
    r.trials = trials;
    std::vector<std::vector<double>> est;
    std::vector<double> sig2;
    // two fixed stage points: imaged at the centre and near a corner of the true camera, at the mean depth
    std::array<std::array<double, 3>, 2> X{};
    std::array<std::vector<std::array<double, 2>>, 2> uv;
    std::array<double, 2> psig2{};
    std::vector<uint16_t> px(npx);
    for (int t = 0; t < trials; t++) {
        std::vector<SphereView> views;
        for (int k = 0; k < s.positions; k++) {
            bcr_quantise_f(&sc[size_t(k)], clean[size_t(k)].data(), px.data(),
                           s.seed * 7919 + uint64_t(t) * 104729 + uint64_t(k));
            Image img;
            img.width = uint32_t(s.width);
            img.height = uint32_t(s.height);
            img.bits = uint8_t(s.bits);
            img.data.resize(npx);
            for (size_t i = 0; i < npx; i++) img.data[i] = uint8_t(px[i]);
            const FrameOut fo = detect_float(img, bp, from_fixed(bp), ws);
            if (fo.spheres.size() != 1) continue;
            SphereView v;
            v.pos_mm = {pos[size_t(k)](0), pos[size_t(k)](1), pos[size_t(k)](2)};
            v.edge = fo.spheres[0].edge;
            v.ecx = fo.spheres[0].ecx;
            v.ecy = fo.spheres[0].ecy;
            views.push_back(v);
        }
        const CamCalResult cr = calibrate_camera_views(views, s.radius_mm, s.width, s.height, "mc");
        if (t == 0) {
            r.names.assign(cr.names.begin(), cr.names.begin() + 8);
            est.assign(8, {});
            sig2.assign(8, 0.0);
            // the truth's stage points at the image centre and at (15 %, 15 %) of the frame
            CamCalResult tr = cr;
            tr.cam.fx = c.cam.fx;
            tr.cam.fy = c.cam.fy;
            tr.cam.cx = c.cam.cx;
            tr.cam.cy = c.cam.cy;
            for (int q = 0; q < 5; q++) tr.cam.dist[size_t(q)] = c.cam.dist[q];
            Eigen::AngleAxisd aa(c.R);
            const Eigen::Vector3d rv = aa.angle() * aa.axis();
            tr.rvec = {rv(0), rv(1), rv(2)};
            tr.tvec = {c.t(0), c.t(1), c.t(2)};
            X[0] = stage_point_at(tr, 0.5 * (s.width - 1), 0.5 * (s.height - 1), cr.mean_depth_mm);
            X[1] = stage_point_at(tr, 0.15 * (s.width - 1), 0.15 * (s.height - 1), cr.mean_depth_mm);
        }
        for (size_t i = 0; i < 8; i++) {
            est[i].push_back(cr.values[i]);
            sig2[i] += cr.sigma[i] * cr.sigma[i] / trials;
        }
        for (int q = 0; q < 2; q++) {
            uv[size_t(q)].push_back(project_center(cr.cam, cr.rvec, cr.tvec, X[size_t(q)]));
            const double ps = projection_sigma(cr, X[size_t(q)]);
            psig2[size_t(q)] += ps * ps / trials;
        }
        if (progress && isatty(2)) {
            std::fprintf(stderr, "\r  monte carlo: trial %d/%d", t + 1, trials);
            std::fflush(stderr);
        }
    }
    if (progress && isatty(2)) std::fprintf(stderr, "\n");
    auto sd = [](const std::vector<double> &v) {
        double m = 0, q = 0;
        for (double x : v) m += x / double(v.size());
        for (double x : v) q += (x - m) * (x - m) / double(v.size() - 1);
        return std::sqrt(q);
    };
    for (size_t i = 0; i < 8; i++) {
        r.observed.push_back(sd(est[i]));
        r.predicted.push_back(std::sqrt(sig2[i]));
    }
    for (int q = 0; q < 2; q++) {
        std::vector<double> a, b;
        for (const auto &p : uv[size_t(q)]) {
            a.push_back(p[0]);
            b.push_back(p[1]);
        }
        r.proj_observed[size_t(q)] = std::hypot(sd(a), sd(b));
        r.proj_predicted[size_t(q)] = std::sqrt(psig2[size_t(q)]);
    }
    return r;
}

int cmd_rig_study(const RigSimSpec &s, int trials, bool json_out)
{
    const CamMc r = camcal_monte_carlo(s, trials, !json_out);
    json rows = json::array();
    for (size_t i = 0; i < r.names.size(); i++)
        rows.push_back(
            {{"param", r.names[i]}, {"predicted_sigma", r.predicted[i]}, {"observed_sigma", r.observed[i]}});
    const json j = {
        {"trials", trials},
        {"rows", rows},
        {"projection_centre", {{"predicted_px", r.proj_predicted[0]}, {"observed_px", r.proj_observed[0]}}},
        {"projection_corner", {{"predicted_px", r.proj_predicted[1]}, {"observed_px", r.proj_observed[1]}}}};
    if (json_out) {
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf("calibrate-camera monte carlo: %d renders of camera 0 (f %.0f, k1 %.2f, %d positions, %.1f "
                "DN noise)\n"
                "  %-6s %12s %12s %7s\n",
                trials, s.f, s.k1, s.positions, s.noise_dn, "param", "predicted", "observed", "ratio");
    for (size_t i = 0; i < r.names.size(); i++)
        std::printf("  %-6s %12.4g %12.4g %7.3f\n", r.names[i].c_str(), r.predicted[i], r.observed[i],
                    r.predicted[i] / r.observed[i]);
    const char *lab[2] = {"centre", "corner"};
    for (int q = 0; q < 2; q++)
        std::printf(
            "  projection of a fixed point at the %s: predicted %.5f px, observed %.5f px (ratio %.3f)\n",
            lab[q], r.proj_predicted[size_t(q)], r.proj_observed[size_t(q)],
            r.proj_predicted[size_t(q)] / r.proj_observed[size_t(q)]);
    return 0;
}

int cmd_rig_simulate(const RigSimSpec &s, const std::string &dir, bool json_out)
{
    const json t = simulate_rig(s, dir, !json_out);
    if (json_out)
        std::cout << json({{"dir", dir},
                           {"rig", dir + "/rig.json"},
                           {"truth", dir + "/truth.json"},
                           {"cameras", s.cameras}})
                         .dump()
                  << "\n";
    else
        std::printf("rig-simulate: %d camera(s) %.0f deg apart, %d positions (+%d held out) of a %.1f mm "
                    "sphere in %s "
                    "(rig.json, truth.json)\n",
                    s.cameras, s.sep_deg, s.positions, s.heldout, s.radius_mm, dir.c_str());
    return 0;
}

} // namespace ballcal
