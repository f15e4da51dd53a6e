// Relative poses between calibrated cameras, with their rotation's 1 sigma (docs/camcal.md).
#include "camcal/camcal.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <ceres/rotation.h>

namespace ballcal
{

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
std::array<double, 3> rvec_of(const Eigen::Matrix3d &R)
{
    const Eigen::AngleAxisd a(R);
    return {a.angle() * a.axis()(0), a.angle() * a.axis()(1), a.angle() * a.axis()(2)};
}
} // namespace

RelativePose relative_pose(const CamCalResult &from, const CamCalResult &to)
{
    const Eigen::Matrix3d R0 = rot_of(from.rvec), Ri = rot_of(to.rvec);
    const Eigen::Matrix3d Rrel = Ri * R0.transpose();
    const Eigen::Vector3d t0(from.tvec[0], from.tvec[1], from.tvec[2]),
        ti(to.tvec[0], to.tvec[1], to.tvec[2]);
    const Eigen::Vector3d trel = ti - Rrel * t0;
    RelativePose p;
    p.rvec = rvec_of(Rrel);
    p.tvec_mm = {trel(0), trel(1), trel(2)};
    p.rotation_deg = angle_deg(Rrel);
    // 1 sigma of the rotation angle: 400 draws of both rotations from their covariances (fixed seed)
    if (!from.cov.empty() && !to.cov.empty()) {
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
            const Eigen::Matrix3d Rs = rot_of(draw(to)) * rot_of(draw(from)).transpose();
            const double a = angle_deg(Rs * Rrel.transpose());
            s2 += a * a / N;
        }
        p.rotation_sigma_deg = std::sqrt(s2);
    }
    return p;
}

double rotation_error_deg(const RelativePose &p, const std::array<double, 3> &rvec_from,
                          const std::array<double, 3> &rvec_to)
{
    const Eigen::Matrix3d Rt = rot_of(rvec_to) * rot_of(rvec_from).transpose();
    return angle_deg(rot_of(p.rvec) * Rt.transpose());
}

} // namespace ballcal
