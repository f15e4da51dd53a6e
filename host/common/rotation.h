// Rotations and rigid motions, one of each (issue 37): the rotation vector (angle-axis, OpenCV's rvec and
// Ceres's) to a matrix and back, and the rigid motion that best maps one set of matched points onto another
// (Umeyama 1991, as Eigen implements it). Every calibration uses these; none writes its own.
#pragma once
#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Geometry>
#include <ceres/rotation.h>

namespace ballcal
{

// The rotation matrix of rotation vector rv (its direction the axis, its length the angle in radians).
inline Eigen::Matrix3d rotation_matrix(const double *rv)
{
    double R[9];
    ceres::AngleAxisToRotationMatrix(rv, R); // column-major
    Eigen::Matrix3d M;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M(i, j) = R[3 * j + i];
    return M;
}
inline Eigen::Matrix3d rotation_matrix(const std::array<double, 3> &rv)
{
    return rotation_matrix(rv.data());
}

// The rotation vector of rotation matrix R, into rv[3].
inline void rotation_vector(const Eigen::Matrix3d &R, double *rv)
{
    double Rc[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Rc[3 * j + i] = R(i, j);
    ceres::RotationMatrixToAngleAxis(Rc, rv);
}

// X_to = R X_from + t, fitted to matched points by least squares (with scale: R holds it, s R).
struct RigidMotion {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    double rms = 0; // of |R X_from + t - X_to| over the points, in their unit
};
inline RigidMotion fit_rigid_motion(const std::vector<Eigen::Vector3d> &from, const std::vector<Eigen::Vector3d> &to,
                                    bool with_scale = false)
{
    Eigen::Matrix3Xd A(3, long(from.size())), B(3, long(to.size()));
    for (size_t k = 0; k < from.size(); k++) A.col(long(k)) = from[k];
    for (size_t k = 0; k < to.size(); k++) B.col(long(k)) = to[k];
    const Eigen::Matrix4d T = Eigen::umeyama(A, B, with_scale);
    RigidMotion m;
    m.R = T.topLeftCorner<3, 3>();
    m.t = T.topRightCorner<3, 1>();
    double ss = 0;
    for (size_t k = 0; k < from.size() && k < to.size(); k++) ss += (m.R * from[k] + m.t - to[k]).squaredNorm();
    m.rms = std::sqrt(ss / double(from.empty() ? 1 : from.size()));
    return m;
}

} // namespace ballcal
