// Starts for the bundle adjustment (docs/camcal.md): the image of a sphere's centre, the DLT on the
// ellipse centres, and the intrinsics from the absolute conic of the outlines alone.
#include "camcal/camcal.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/rotation.h>

#include "common/rotation.h"
#include "common/input.h"
#include "common/lens.h"
#include "common/linalg.h"

namespace ballcal
{

using nlohmann::json;

// The image of a sphere's centre (stage point) through a camera and pose.
std::array<double, 2> project_center(const Camera &cam, const std::array<double, 3> &rvec,
                                     const std::array<double, 3> &tvec, const std::array<double, 3> &P)
{
    double C[3];
    const double Pd[3] = {P[0], P[1], P[2]};
    ceres::AngleAxisRotatePoint(rvec.data(), Pd, C);
    for (int k = 0; k < 3; k++) C[k] += tvec[size_t(k)];
    double xd, yd;
    const double d[4] = {cam.dist[0], cam.dist[1], cam.dist[2], cam.dist[3]};
    lens::distort(d, cam.dist[4], C[0] / C[2], C[1] / C[2], xd, yd);
    return {cam.fx * xd + cam.cx, cam.fy * yd + cam.cy};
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
    const linalg::Svd svd = linalg::svd(A);
    const Eigen::VectorXd p = svd.V.col(11);
    const Eigen::VectorXd &sv = svd.s;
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
    const linalg::Qr3 qr = linalg::qr((J * M).transpose());
    const Eigen::Matrix3d &Q = qr.Q, &Rq = qr.R;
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
    rotation_vector(R, rvec->data());
    *tvec = {t(0), t(1), t(2)};
    return c;
}

namespace
{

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
    const Eigen::VectorXd c = linalg::null_vector(A);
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
    const Eigen::Vector3cd mus = linalg::eigenvalues(B.inverse() * A);
    double best = 0.01;
    bool found = false;
    for (int i = 0; i < 3; i++) {
        const std::complex<double> mu = mus(i);
        if (std::fabs(mu.imag()) > 1e-9 * std::max(1.0, std::abs(mu))) continue;
        Eigen::Matrix3d M = A - mu.real() * B;
        M /= M.norm();
        const linalg::SymmetricEigen3 se = linalg::symmetric_eigen(M);
        const Eigen::Vector3d &ev = se.values;
        int z = 0;
        for (int q = 1; q < 3; q++)
            if (std::fabs(ev(q)) < std::fabs(ev(z))) z = q;
        const double a = ev((z + 1) % 3), b = ev((z + 2) % 3);
        const double lo = std::min(std::fabs(a), std::fabs(b)), hi = std::max(std::fabs(a), std::fabs(b));
        if (std::fabs(ev(z)) > 1e-3 * lo || a * b >= 0) continue; // not rank 2, or a complex pair
        if (lo / hi >= best) {
            best = lo / hi;
            null = se.vectors.col(z);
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
        return Eigen::Matrix<double, 5, 1>(linalg::null_vector(A));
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

} // namespace ballcal
