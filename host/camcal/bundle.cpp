// The bundle adjustment on outline points (docs/camcal.md): known positions (one camera at a time)
// and unknown positions (all cameras and positions together), covariance, projection uncertainty,
// and OpenCV's calibrateCamera on the ellipse centres for comparison.
#include "camcal/camcal.h"
#include "camcal/outline.h"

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

#include "sphere/engine.h"
#include "common/rotation.h"
#include "common/image_io.h"
#include "common/stats.h"
#include "common/input.h"
#include "common/lens.h"
#include "common/solver.h"
#include "common/linalg.h"
#include "common/plot.h"

namespace ballcal
{

using nlohmann::json;
using namespace bundle;

namespace
{

// The same with the sphere's radius free (one parameter block, mm): the radius check of
// calibrate_camera_views.
struct OutlineCostFreeRadius {
    double u, v;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *Pk,
                    const T *radius, T *res) const
    {
        return OutlineCost{u, v, 0}.eval(radius[0], in, d, k3, eb, aa, t, Pk, res);
    }
};

void fill_uncertainty_grid(CamCalResult &result); // below, after projection_sigma

// Each outline point's distance to the outline that the camera (in, d, k3, eb, aa, t) predicts for sphere k
// at P[k]: the distances, their sum of squares, the worst, each view's rms, and the spheres' mean depth in
// the camera.
struct Residuals {
    std::vector<double> dist, view_rms;
    double s2 = 0, worst = 0, zbar = 0;
};
Residuals outline_residuals(const std::vector<SphereView> &views, const std::vector<std::array<double, 3>> &P,
                            double radius_mm, const double *in, const double *d, const double *k3, const double *eb,
                            const double *aa, const double *t)
{
    Residuals r;
    for (size_t k = 0; k < views.size(); k++) {
        double sv = 0;
        for (const auto &e : views[k].edge) {
            double res[2];
            OutlineCost{e[0], e[1], radius_mm}(in, d, k3, eb, aa, t, P[k].data(), res);
            const double dd = std::hypot(res[0], res[1]);
            r.dist.push_back(dd);
            r.s2 += dd * dd;
            sv += dd * dd;
            r.worst = std::max(r.worst, dd);
        }
        r.view_rms.push_back(std::sqrt(sv / double(std::max<size_t>(1, views[k].edge.size()))));
        double X[3];
        ceres::AngleAxisRotatePoint(aa, P[k].data(), X);
        r.zbar += (X[2] + t[2]) / double(views.size());
    }
    return r;
}

// Each view's outline rms by image, and the outline residuals over the image with where the spheres were
// seen.
void fill_coverage(CamCalResult &result, const std::vector<SphereView> &views, const Residuals &res, int w,
                   int h)
{
    size_t q = 0;
    result.view_rms.clear();
    result.coverage = Coverage{};
    for (size_t k = 0; k < views.size(); k++) {
        for (const auto &e : views[k].edge) result.coverage.add(e[0], e[1], res.dist[q++], w, h);
        result.coverage.seen.push_back({views[k].ecx, views[k].ecy});
        result.view_rms.push_back({views[k].image, res.view_rms[k]});
    }
    const std::string cw = result.coverage.finish("sphere", "move the sphere there too");
    if (!cw.empty()) result.warnings.push_back(cw);
}

// The radius the outlines ask for: the known-positions solve again from its solution, with the radius
// free. Run only when the solve with the stated radius fails its check, to say what to fix.
double fitted_radius(const std::vector<SphereView> &views, double radius_mm, const double *in0, const double *d0,
                     double k3, double eb, const double *aa0, const double *t0, double *rms)
{
    double in[4], d[4], aa[3], t[3], radius = radius_mm;
    std::copy(in0, in0 + 4, in);
    std::copy(d0, d0 + 4, d);
    std::copy(aa0, aa0 + 3, aa);
    std::copy(t0, t0 + 3, t);
    ceres::Problem prob;
    std::vector<std::array<double, 3>> Pb(views.size());
    for (size_t k = 0; k < views.size(); k++) {
        Pb[k] = views[k].pos_mm;
        for (const auto &e : views[k].edge)
            prob.AddResidualBlock(
                new ceres::AutoDiffCostFunction<OutlineCostFreeRadius, 2, 4, 4, 1, 1, 3, 3, 3, 1>(
                    new OutlineCostFreeRadius{e[0], e[1]}),
                new ceres::HuberLoss(1.0), in, d, &k3, &eb, aa, t, Pb[k].data(), &radius);
        prob.SetParameterBlockConstant(Pb[k].data());
    }
    prob.SetParameterBlockConstant(&k3);
    prob.SetParameterLowerBound(&radius, 0, 1e-3 * radius_mm);
    solve_outlines(prob, ceres::DENSE_QR, 200);
    const Residuals res = outline_residuals(views, Pb, radius, in, d, &k3, &eb, aa, t);
    *rms = std::sqrt(res.s2 / double(std::max<size_t>(res.dist.size(), 1)));
    return radius;
}

} // namespace

namespace bundle
{

const std::vector<std::string> kParamNames = {"fx", "fy",     "cx",     "cy",     "k1",    "k2",    "p1",
                                              "p2", "rx_rad", "ry_rad", "rz_rad", "tx_mm", "ty_mm", "tz_mm"};

// Shared by both calibrations: the solver settings, the outlier count over the
// points' distances to their outlines, the parameter names, and the
// projection-uncertainty grid.
ceres::Solver::Summary solve_outlines(ceres::Problem &prob, ceres::LinearSolverType solver, int iterations)
{
    // seconds for 8 cameras of real work; 600 s bounds any input
    const ceres::Solver::Options opt = bounded_solver(solver, iterations, 600, 1e-12);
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

// The covariance of the variable parameters of prob at its solution, (J'J)^-1 with the loss applied, in
// the order of `blocks` (each block's columns in turn). J's columns are scaled to unit norm first: the
// parameters' units (px, radians, mm, k1) differ by 10^4 and more, and Ceres's unscaled test (the smallest
// over the largest singular value of J under 1e-7) refused rigs of two cameras that the solve determines to
// 0.05 % in f. Returns an empty matrix when the scaled J'J's reciprocal condition is under 1e-14 (J's
// under 1e-7, Ceres's bound, now free of the units).
Eigen::MatrixXd scaled_covariance(ceres::Problem &prob, const std::vector<double *> &blocks)
{
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = blocks;
    ceres::CRSMatrix J;
    if (!prob.Evaluate(eo, nullptr, nullptr, nullptr, &J)) return {};
    Eigen::MatrixXd JtJ = Eigen::MatrixXd::Zero(J.num_cols, J.num_cols);
    for (int r = 0; r < J.num_rows; r++)
        for (int a = J.rows[size_t(r)]; a < J.rows[size_t(r) + 1]; a++)
            for (int b = J.rows[size_t(r)]; b < J.rows[size_t(r) + 1]; b++)
                JtJ(J.cols[size_t(a)], J.cols[size_t(b)]) += J.values[size_t(a)] * J.values[size_t(b)];
    Eigen::VectorXd sc(J.num_cols);
    for (int q = 0; q < J.num_cols; q++) {
        if (!(JtJ(q, q) > 0)) return {}; // a parameter no residual depends on
        sc[q] = 1 / std::sqrt(JtJ(q, q));
    }
    return scaled_inverse(sc.asDiagonal() * JtJ * sc.asDiagonal(), sc);
}

Eigen::MatrixXd scaled_inverse(const Eigen::MatrixXd &A, const Eigen::VectorXd &sc)
{
    const linalg::SymmetricEigenX es = linalg::symmetric_eigen(A);
    if (!es.ok) return {};
    const Eigen::VectorXd &l = es.values;
    if (!(l.minCoeff() > 1e-14 * l.maxCoeff())) return {};
    const Eigen::MatrixXd Ai = es.vectors * l.cwiseInverse().asDiagonal() * es.vectors.transpose();
    return sc.asDiagonal() * Ai * sc.asDiagonal();
}

// One camera's 14 x 14 block {fx fy cx cy k1 k2 p1 p2 rx ry rz tx ty tz} and its edge blur's variance, from
// the covariance of scaled_covariance; at: the first column of the camera's in, d, eb, aa, t blocks there
// (-1: a constant block, whose rows stay zero).
void camera_block(const Eigen::MatrixXd &cov, const std::array<long, 5> &at,
                  Eigen::Matrix<double, 14, 14> &c14, double &var_eb)
{
    const long col[4] = {at[0], at[1], at[3], at[4]}, len[4] = {4, 4, 3, 3}, off[4] = {0, 4, 8, 11};
    c14.setZero();
    for (int p = 0; p < 4; p++)
        for (int q = 0; q < 4; q++)
            if (col[p] >= 0 && col[q] >= 0)
                c14.block(off[p], off[q], len[p], len[q]) = cov.block(col[p], col[q], len[p], len[q]);
    var_eb = at[2] >= 0 ? cov(at[2], at[2]) : NAN; // -1: no edge blur in the solve
}

// A camera's 1 sigma from its covariance block and its edge blur's variance, both scaled by the residual
// variance s2r: sigma, cov and the projection-uncertainty grid of r.
void set_uncertainty(CamCalResult &result, const Eigen::Matrix<double, 14, 14> &c14, double var_eb,
                     double s2r)
{
    const Eigen::Matrix<double, 14, 14, Eigen::RowMajor> Cm = c14 * s2r;
    result.edge_blur_sigma = std::sqrt(std::max(0.0, var_eb * s2r));
    result.sigma.assign(14, NAN);
    for (int q = 0; q < 14; q++) result.sigma[size_t(q)] = std::sqrt(std::max(0.0, Cm(q, q)));
    result.cov.assign(Cm.data(), Cm.data() + 14 * 14);
    fill_uncertainty_grid(
        result); // projection uncertainty of a fixed point at the mean depth, over the image
}

} // namespace bundle

// ---- the calibration ---------------------------------------------------------------------

namespace
{
// Positions that span less than the sphere's radius are not a calibration (and positions written in metres
// look exactly like that): refused, naming the units.
void check_units(const std::vector<SphereView> &views, double radius_mm, const std::string &name)
{
    double span = 0;
    for (size_t a = 0; a < 3 && views.size() >= 2; a++) {
        double lo = INFINITY, hi = -INFINITY;
        for (const auto &v : views) lo = std::min(lo, v.pos_mm[a]), hi = std::max(hi, v.pos_mm[a]);
        span = std::max(span, hi - lo);
    }
    if (views.size() >= 2 && span < radius_mm)
        input_error(name, "the stage positions span " + sig3(span) + " mm, less than the sphere's radius (" +
                              sig3(radius_mm) + " mm): are they in metres? Positions and radius_mm are in mm");
}

// One bundle adjustment on these views; each view's outline rms goes to view_rms.
CamCalResult solve_views(const std::vector<SphereView> &views, double radius_mm, int w, int h,
                         const std::string &name, std::vector<double> &view_rms)
{
    CamCalResult r;
    r.name = name;
    r.spheres = int(views.size());
    // Units: stage positions and the radius are both in mm.
    check_units(views, radius_mm, name);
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
                                      new OutlineCost{e[0], e[1], radius_mm}),
                                  new ceres::HuberLoss(1.0), in, d, &k3, &eb, aa, t, Pb[k].data());
            n++;
        }
        prob.SetParameterBlockConstant(Pb[k].data()); // the stage knows where the sphere is
    }
    prob.SetParameterBlockConstant(&k3);
    const ceres::Solver::Summary sum = solve_outlines(prob, ceres::DENSE_QR, 200);
    if (sum.termination_type != ceres::CONVERGENCE) r.warnings.push_back("bundle adjustment: " + sum.message);
    bool finite = in[0] > 0 && in[1] > 0;
    for (const double v :
         {in[0], in[1], in[2], in[3], d[0], d[1], d[2], d[3], aa[0], aa[1], aa[2], t[0], t[1], t[2]})
        finite = finite && std::isfinite(v);
    if (!finite)
        input_error(name, "the bundle adjustment diverged (a parameter is not finite, or a focal length not "
                          "positive): check the positions, their units (mm) and radius_mm");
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
    const Residuals res = outline_residuals(views, Pb, radius_mm, in, d, &k3, &eb, aa, t);
    const double s2 = res.s2;
    view_rms = res.view_rms;
    fill_coverage(r, views, res, w, h);
    r.worst = res.worst;
    r.mean_depth_mm = res.zbar;
    r.points = int(n);
    r.rms = std::sqrt(s2 / double(n));
    r.outliers = count_outliers(res.dist);
    // covariance, scaled by the residual variance (one degree of freedom per point: the residual lies
    // along the outline's normal)
    const int p = 14;
    const double s2r = s2 / double(std::max<size_t>(1, n - size_t(p)));
    r.names = kParamNames;
    r.values = {in[0], in[1], in[2], in[3], d[0], d[1], d[2], d[3], aa[0], aa[1], aa[2], t[0], t[1], t[2]};
    r.sigma.assign(size_t(p), NAN);
    const Eigen::MatrixXd cov = scaled_covariance(prob, {in, d, &eb, aa, t});
    if (cov.size()) {
        Eigen::Matrix<double, 14, 14> c14;
        double veb;
        camera_block(cov, {0, 4, 8, 9, 12}, c14, veb);
        set_uncertainty(r, c14, veb, s2r);
    } // else r.cov stays empty: calibrate_camera_views refuses the solve (a camera these spheres do not
      // determine)
    if (r.outliers) r.warnings.push_back(std::to_string(r.outliers) + " outline points are outliers");
    return r;
}
} // namespace

// The robust solve: a view (one image) whose outline stands out from the others' is left out and named, and
// the solve repeated without it, up to a fifth of the views; then the acceptance check on what is left.
CamCalResult calibrate_camera_views(const std::vector<SphereView> &all, double radius_mm, int w, int h,
                                    const std::string &name, double max_rms_px)
{
    std::vector<SphereView> views = all;
    std::vector<double> vr;
    std::vector<std::pair<std::string, std::string>> rejected;
    CamCalResult r;
    for (;;) {
        r = solve_views(views, radius_mm, w, h, name, vr);
        double med = 0;
        const long k = standout(vr, 0.5, 10, &med);
        if (k < 0) break;
        const size_t worst = size_t(k);
        char why[200];
        std::snprintf(
            why, sizeof why,
            "its outline is %.3g px rms from the predicted one, %.3g times the median image's (%.3g px): "
            "its stage position or its sphere disagree with the other images",
            vr[worst], vr[worst] / std::max(med, 1e-12), med);
        rejected.push_back({views[worst].image, why});
        if (double(rejected.size()) > 0.2 * double(all.size())) {
            std::string list;
            for (const auto &x : rejected) list += "\n  " + x.first + ": " + x.second;
            input_error(name, std::to_string(rejected.size()) + " of " + std::to_string(all.size()) +
                                  " images disagree with the rest, more than 20 %: check the positions CSV "
                                  "(mm, and which image is which row) and radius_mm" +
                                  list);
        }
        views.erase(views.begin() + long(worst));
    }
    r.rejected = rejected;
    // Acceptance: outlines that this camera, these positions and this radius do not explain are refused;
    // the radius the outlines ask for is measured to say what to fix.
    if (!(r.rms <= max_rms_px) || r.outliers > r.points / 10) {
        const double in[4] = {r.cam.fx, r.cam.fy, r.cam.cx, r.cam.cy},
                     d[4] = {r.cam.dist[0], r.cam.dist[1], r.cam.dist[2], r.cam.dist[3]};
        double rms_free = NAN;
        const double rfit = fitted_radius(views, radius_mm, in, d, r.cam.dist[4], r.edge_blur, r.rvec.data(),
                                          r.tvec.data(), &rms_free);
        char msg[600];
        std::snprintf(msg, sizeof msg,
                      "the outlines do not fit spheres of radius_mm %.4g at these positions (%.3g px rms, "
                      "worst %.3g px, %d of %d points outliers; at most %.3g px rms and 10 %% outliers); "
                      "with the radius free they fit %.3f mm at %.3g px rms: %s",
                      radius_mm, r.rms, r.worst, r.outliers, r.points, max_rms_px, rfit, rms_free,
                      rms_free <= max_rms_px && std::fabs(rfit - radius_mm) > 0.01 * radius_mm
                          ? "check radius_mm in RIG.json"
                          : "check the positions (mm, and which image is which row) and the frames");
        input_error(name, msg);
    }
    if (r.cov.empty())
        input_error(name,
                    "these spheres do not determine the camera (the covariance of the solve is "
                    "rank-deficient): spread the positions over the whole image and in depth (stage z)");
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
    lens::distort(q + 4, k3, C[0] / C[2], C[1] / C[2], xd, yd);
    uv[0] = q[0] * xd + q[2];
    uv[1] = q[1] * yd + q[3];
}
} // namespace

double projection_sigma(const CamCalResult &result, const std::array<double, 3> &X)
{
    if (result.cov.size() != 14 * 14) return NAN;
    const double Xw[3] = {X[0], X[1], X[2]};
    Eigen::Matrix<double, 2, 14> Jm;
    for (int k = 0; k < 14; k++) {
        double a[14], b[14], ua[2], ub[2];
        std::copy(result.values.begin(), result.values.end(), a);
        std::copy(result.values.begin(), result.values.end(), b);
        const double hh = 1e-6 * std::max(1e-3, std::fabs(a[k]));
        a[k] += hh;
        b[k] -= hh;
        project_q(a, result.cam.dist[4], Xw, ua);
        project_q(b, result.cam.dist[4], Xw, ub);
        Jm(0, k) = (ua[0] - ub[0]) / (2 * hh);
        Jm(1, k) = (ua[1] - ub[1]) / (2 * hh);
    }
    const Eigen::Map<const Eigen::Matrix<double, 14, 14, Eigen::RowMajor>> C(result.cov.data());
    const Eigen::Matrix2d S = Jm * C * Jm.transpose();
    return std::sqrt(std::max(0.0, S(0, 0) + S(1, 1)));
}

std::array<double, 3> stage_point_at(const CamCalResult &result, double u, double v, double depth)
{
    const double d[4] = {result.cam.dist[0], result.cam.dist[1], result.cam.dist[2], result.cam.dist[3]};
    double x, y;
    lens::undistort(d, result.cam.dist[4], (u - result.cam.cx) / result.cam.fx,
                    (v - result.cam.cy) / result.cam.fy, x, y);
    double Xc[3] = {x * depth - result.tvec[0], y * depth - result.tvec[1], depth - result.tvec[2]}, Xw[3],
           na[3] = {-result.rvec[0], -result.rvec[1], -result.rvec[2]};
    ceres::AngleAxisRotatePoint(na, Xc, Xw);
    return {Xw[0], Xw[1], Xw[2]};
}

namespace
{
// the 1 sigma of a fixed point at the spheres' mean depth on a 9 x 7 grid over the image
void fill_uncertainty_grid(CamCalResult &result)
{
    result.grid_nx = 9;
    result.grid_ny = 7;
    result.grid_sigma.clear();
    for (int gy = 0; gy < result.grid_ny; gy++)
        for (int gx = 0; gx < result.grid_nx; gx++) {
            const double u = (result.cam.width - 1) * (gx + 0.5) / result.grid_nx,
                         v = (result.cam.height - 1) * (gy + 0.5) / result.grid_ny;
            result.grid_sigma.push_back(
                projection_sigma(result, stage_point_at(result, u, v, result.mean_depth_mm)));
        }
}
} // namespace

namespace
{
// The start K of a camera with unknown positions: the caller's, else the absolute conic of its outlines,
// checked against f_guess when one is given (within a factor 1.5), else f_guess at the image centre.
Camera start_intrinsics(const std::vector<SphereView> &v, const RigCamera &rig_cam, const Camera *given,
                        std::string &note)
{
    if (given) {
        note = "given";
        return *given;
    }
    const IacResult iac = iac_intrinsics(v, rig_cam.width, rig_cam.height);
    Camera g;
    g.width = rig_cam.width;
    g.height = rig_cam.height;
    g.fx = g.fy = rig_cam.f_guess;
    g.cx = (rig_cam.width - 1) / 2.0;
    g.cy = (rig_cam.height - 1) / 2.0;
    const bool agrees =
        rig_cam.f_guess > 0 ? iac.cam.fx < 1.5 * rig_cam.f_guess && iac.cam.fx > rig_cam.f_guess / 1.5 : true;
    if (iac.ok && agrees) {
        note = "absolute conic (" + std::to_string(iac.pairs) + " sphere pairs)";
        return iac.cam;
    }
    if (!(rig_cam.f_guess > 0))
        input_error(rig_cam.name, "the absolute conic gives no start (" + iac.why +
                                      "); give f_guess, a rough focal length in px, in RIG.json");
    note = iac.ok ? "f_guess (the absolute conic's f " + sig3(iac.cam.fx) + " px is over 1.5x off it)"
                  : "f_guess (" + iac.why + ")";
    return g;
}
} // namespace

namespace
{
// One camera's blocks in the unknown-positions bundle.
struct UnknownCam {
    double in[4], d[4] = {0, 0, 0, 0}, k3 = 0, eb = kEdgeBlurStart, aa[3] = {0, 0, 0}, t[3] = {0, 0, 0};
};

// Each sphere's centre in camera i's frame from its tangent cone under the starting K: the direction, and the
// distance from the radius radius_mm.
std::vector<Eigen::Vector3d> cone_centres(const std::vector<SphereView> &views, const UnknownCam &c,
                                          double radius_mm)
{
    std::vector<Eigen::Vector3d> C(views.size());
    for (size_t k = 0; k < views.size(); k++) {
        std::vector<double> xs, ys;
        for (const auto &e : views[k].edge) {
            xs.push_back((e[0] - c.in[2]) / c.in[0]);
            ys.push_back((e[1] - c.in[3]) / c.in[1]);
        }
        double xc, yc, sa;
        std::array<double, 3> dir;
        if (!cone_fit_d(xs, ys, xc, yc, sa, dir) || !(sa > 0))
            input_error(views[k].image, "its outline does not fit a sphere's tangent cone");
        C[k] = Eigen::Vector3d(dir[0], dir[1], dir[2]) * (radius_mm / sa);
    }
    return C;
}

// Camera 0 -> camera i from the two sets of cone centres (Umeyama, no scale), into c.aa and c.t.
void relative_pose(const std::vector<Eigen::Vector3d> &C0, const std::vector<Eigen::Vector3d> &Ci,
                   UnknownCam &c)
{
    const RigidMotion m = fit_rigid_motion(C0, Ci);
    rotation_vector(m.R, c.aa);
    for (int q = 0; q < 3; q++) c.t[q] = m.t(q);
}

// Camera i's result after the solve: K, distortion, pose, residuals, and its 14 parameters' covariance
// (refused by name when the solve's covariance is rank-deficient).
CamCalResult unknown_result(const UnknownCam &c, const RigCamera &cam, const std::vector<SphereView> &views,
                            const std::vector<std::array<double, 3>> &P, double radius_mm, size_t npts, size_t N,
                            const Eigen::Matrix<double, 14, 14> *cov14, double var_eb)
{
    const size_t K = views.size();
    CamCalResult r;
    r.name = cam.name;
    r.spheres = int(K);
    r.points = int(npts);
    Camera &m = r.cam;
    m.width = cam.width;
    m.height = cam.height;
    m.fx = c.in[0];
    m.fy = c.in[1];
    m.cx = c.in[2];
    m.cy = c.in[3];
    m.dist = {c.d[0], c.d[1], c.d[2], c.d[3], 0};
    r.rvec = {c.aa[0], c.aa[1], c.aa[2]};
    r.tvec = {c.t[0], c.t[1], c.t[2]};
    r.edge_blur = c.eb;
    r.warnings.push_back(
        "unknown positions: the principal point is held only by the outlines' shapes (1 sigma about 1 px "
        "on the renders of docs/camcal.md, against under 0.1 px with stage-known positions), and it "
        "trades "
        "against a rotation of the whole scene. Use stage-known positions for metrology");
    const Residuals res = outline_residuals(views, P, radius_mm, c.in, c.d, &c.k3, &c.eb, c.aa, c.t);
    fill_coverage(r, views, res, cam.width, cam.height);
    const double s2 = res.s2;
    r.worst = res.worst;
    r.mean_depth_mm = res.zbar;
    r.rms = std::sqrt(s2 / double(npts));
    r.outliers = count_outliers(res.dist);
    r.names = kParamNames;
    r.values = {c.in[0], c.in[1], c.in[2], c.in[3], c.d[0], c.d[1], c.d[2],
                c.d[3],  c.aa[0], c.aa[1], c.aa[2], c.t[0], c.t[1], c.t[2]};
    r.sigma.assign(14, NAN);
    // the residual variance, this camera's points less its parameters and its share of the positions
    const double s2r = s2 / double(std::max<size_t>(1, npts - 14 - 3 * K / N));
    if (cov14) set_uncertainty(r, *cov14, var_eb, s2r);
    // Acceptance: a covariance, and f to 1 % (1 sigma). One camera's f and k1 trade along the outlines.
    const std::string why = N == 1
                                ? "with one camera and unknown positions the focal length and k1 trade along "
                                  "the outlines (docs/camcal.md, Unknown positions): add a second camera or "
                                  "use stage-known positions"
                                : "spread the positions over every camera's image and in depth, or add "
                                  "positions";
    if (!cov14)
        input_error(cam.name, "these spheres do not determine the camera (the covariance of the solve is "
                              "rank-deficient): " +
                                  why);
    if (!(r.sigma[0] <= 0.01 * m.fx)) {
        char msg[200];
        std::snprintf(msg, sizeof msg,
                      "these spheres determine the focal length only to %.3g px (1 sigma, %.2g %% of f; at "
                      "most 1 %%): ",
                      r.sigma[0], 100 * r.sigma[0] / m.fx);
        input_error(cam.name, msg + why);
    }
    return r;
}
} // namespace

// Starts (the absolute conic or f_guess, cone centres, Umeyama poses), one bundle over every camera and
// position with camera 0 fixed as the reference frame, then each camera's result.
std::vector<CamCalResult> calibrate_rig_unknown(const std::vector<std::vector<SphereView>> &views, double radius_mm,
                                                const std::vector<RigCamera> &cams,
                                                const std::vector<Camera> *start)
{
    const size_t N = cams.size(), K = views.empty() ? 0 : views[0].size();
    if (K < 6) throw std::runtime_error("calibrate-camera: unknown positions need 6 or more spheres");
    std::vector<UnknownCam> c(N);
    std::vector<std::vector<Eigen::Vector3d>> C(N);
    std::vector<Camera> init(N);
    std::vector<std::string> init_note(N);
    for (size_t i = 0; i < N; i++) {
        init[i] = start_intrinsics(views[i], cams[i], start ? &(*start)[i] : nullptr, init_note[i]);
        c[i].in[0] = init[i].fx;
        c[i].in[1] = init[i].fy;
        c[i].in[2] = init[i].cx;
        c[i].in[3] = init[i].cy;
        C[i] = cone_centres(views[i], c[i], radius_mm);
    }
    for (size_t i = 1; i < N; i++) relative_pose(C[0], C[i], c[i]);
    std::vector<std::array<double, 3>> P(K);
    for (size_t k = 0; k < K; k++) P[k] = {C[0][k](0), C[0][k](1), C[0][k](2)};
    ceres::Problem prob;
    std::vector<size_t> npts(N, 0);
    for (size_t i = 0; i < N; i++) {
        for (size_t k = 0; k < K; k++)
            for (const auto &e : views[i][k].edge) {
                prob.AddResidualBlock(new ceres::AutoDiffCostFunction<OutlineCost, 2, 4, 4, 1, 1, 3, 3, 3>(
                                          new OutlineCost{e[0], e[1], radius_mm}),
                                      new ceres::HuberLoss(1.0), c[i].in, c[i].d, &c[i].k3, &c[i].eb, c[i].aa,
                                      c[i].t, P[k].data());
                npts[i]++;
            }
        prob.SetParameterBlockConstant(&c[i].k3);
    }
    prob.SetParameterBlockConstant(c[0].aa); // camera 0 is the reference frame
    prob.SetParameterBlockConstant(c[0].t);
    const ceres::Solver::Summary sum = solve_outlines(prob, ceres::DENSE_SCHUR, 300);
    // covariance of each camera's 14 parameters (camera 0's pose is fixed: zero) and its edge blur
    std::vector<double *> blocks;
    std::vector<std::array<long, 5>> col(N); // first column of in, d, eb, aa, t (-1: constant)
    long nc = 0;
    for (size_t i = 0; i < N; i++) {
        double *b[5] = {c[i].in, c[i].d, &c[i].eb, c[i].aa, c[i].t};
        const long sz[5] = {4, 4, 1, 3, 3};
        for (int q = 0; q < 5; q++) {
            col[i][size_t(q)] = (i == 0 && q >= 3) ? -1 : nc;
            if (col[i][size_t(q)] < 0) continue;
            blocks.push_back(b[q]);
            nc += sz[q];
        }
    }
    for (size_t k = 0; k < K; k++) blocks.push_back(P[k].data());
    const Eigen::MatrixXd cov = scaled_covariance(prob, blocks);
    std::vector<CamCalResult> out;
    for (size_t i = 0; i < N; i++) {
        Eigen::Matrix<double, 14, 14> c14 = Eigen::Matrix<double, 14, 14>::Zero();
        double veb = NAN;
        if (cov.size()) camera_block(cov, col[i], c14, veb);
        CamCalResult r =
            unknown_result(c[i], cams[i], views[i], P, radius_mm, npts[i], N, cov.size() ? &c14 : nullptr, veb);
        r.init = init[i];
        r.init_note = init_note[i];
        if (sum.termination_type != ceres::CONVERGENCE)
            r.warnings.insert(r.warnings.begin(), "bundle adjustment: " + sum.message);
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

} // namespace ballcal
