// The bundle adjustments' shared pieces (internal to host/camcal): the outline cost of the exact sphere
// model, the solver, the outlier count, the scaled covariance and a camera's uncertainty from it. Used by
// the stage and unknown-positions solves (bundle.cpp) and the wand solve (wand_cal.cpp).
#pragma once
#include <array>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "camcal/camcal.h"
#include "common/lens.h"

namespace ballcal::bundle
{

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
    double u, v, radius_mm;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *Pk,
                    T *res) const
    {
        return eval(T(radius_mm), in, d, k3, eb, aa, t, Pk, res);
    }
    template <class T>
    bool eval(const T &radius, const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t,
              const T *Pk, T *res) const
    {
        T x, y;
        lens::undistort(d, k3[0], (T(u) - in[2]) / in[0], (T(v) - in[3]) / in[1], x, y);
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
        const T delta = ceres::atan2(sinang, cosang) - ceres::asin(radius / cn);
        const T cd = ceres::cos(delta), sd = ceres::sin(delta);
        T q[3];
        for (int k = 0; k < 3; k++) q[k] = cd * r[k] + sd * e[k] / sinang;
        // the cone's image F(x, y) = (h.C)^2 - (|C|^2 - radius_mm^2)|h|^2, h = (x, y, 1): F > 0 inside
        T xq = q[0] / q[2], yq = q[1] / q[2];
        const T g = xq * C[0] + yq * C[1] + C[2], a = cn * cn - radius * radius;
        const T Fx = T(2) * (g * C[0] - a * xq), Fy = T(2) * (g * C[1] - a * yq);
        const T Fxx = T(2) * (C[0] * C[0] - a), Fyy = T(2) * (C[1] * C[1] - a), Fxy = T(2) * C[0] * C[1];
        const T gn2 = Fx * Fx + Fy * Fy, gn = ceres::sqrt(gn2);
        const T kap = -(Fy * Fy * Fxx - T(2) * Fx * Fy * Fxy + Fx * Fx * Fyy) / (gn2 * gn); // 1 / normalised
        const T fm = T(0.5) * (in[0] + in[1]);
        const T dn = eb[0] * kap / (T(2) * fm * fm); // the inward shift, normalised units
        xq += dn * Fx / gn;
        yq += dn * Fy / gn;
        T xd, yd;
        lens::distort(d, k3[0], xq, yq, xd, yd);
        res[0] = in[0] * xd + in[2] - T(u);
        res[1] = in[1] * yd + in[3] - T(v);
        return true;
    }
};

// The edge blur's start, px^2: a 0.5 px PSF, the pixel (1/12) and a 3-tap derivative.
constexpr double kEdgeBlurStart = 0.5;
// The 14 parameters of a camera's covariance block, in order.
extern const std::vector<std::string> kParamNames;

ceres::Solver::Summary solve_outlines(ceres::Problem &prob, ceres::LinearSolverType solver, int iterations);
// The points over 5 times the distances' robust sigma (and 0.5 px).
int count_outliers(const std::vector<double> &dist);
Eigen::MatrixXd scaled_covariance(ceres::Problem &prob, const std::vector<double *> &blocks);
// sc A^-1 sc for A = sc J'J sc (columns scaled to unit norm): empty when A's reciprocal condition is under
// 1e-14.
Eigen::MatrixXd scaled_inverse(const Eigen::MatrixXd &A, const Eigen::VectorXd &sc);
void camera_block(const Eigen::MatrixXd &cov, const std::array<long, 5> &at,
                  Eigen::Matrix<double, 14, 14> &c14, double &var_eb);
void set_uncertainty(CamCalResult &result, const Eigen::Matrix<double, 14, 14> &c14, double var_eb,
                     double s2r);

} // namespace ballcal::bundle
