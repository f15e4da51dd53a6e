// Relative poses between calibrated cameras, with their rotation's 1 sigma (docs/camcal.md).
#include "camcal/camcal.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include "common/rotation.h"

namespace ballcal
{

namespace
{
double angle_deg(const Eigen::Matrix3d &R)
{
    return Eigen::AngleAxisd(R).angle() * 180 / M_PI;
}
// The relative pose's rotation vector through Eigen's angle-axis, not rotation_vector (Ceres's): the two
// differ in the last bit, and calibration.json's and the stereo YAML's published rvec stay as they were.
std::array<double, 3> rvec_of(const Eigen::Matrix3d &R)
{
    const Eigen::AngleAxisd a(R);
    return {a.angle() * a.axis()(0), a.angle() * a.axis()(1), a.angle() * a.axis()(2)};
}
} // namespace

RelativePose relative_pose(const CamCalResult &from, const CamCalResult &to)
{
    const Eigen::Matrix3d R0 = rotation_matrix(from.rvec), Ri = rotation_matrix(to.rvec);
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
        auto draw = [&](const CamCalResult &result) {
            Eigen::Matrix3d C;
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 3; b++) C(a, b) = result.cov[size_t((8 + a) * 14 + 8 + b)];
            const Eigen::LLT<Eigen::Matrix3d> L(C);
            const Eigen::Vector3d z(g(rng), g(rng), g(rng));
            const Eigen::Vector3d dv = Eigen::Matrix3d(L.matrixL()) * z;
            return std::array<double, 3>{result.rvec[0] + dv(0), result.rvec[1] + dv(1),
                                         result.rvec[2] + dv(2)};
        };
        double s2 = 0;
        const int N = 400;
        for (int k = 0; k < N; k++) {
            const Eigen::Matrix3d Rs = rotation_matrix(draw(to)) * rotation_matrix(draw(from)).transpose();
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
    const Eigen::Matrix3d Rt = rotation_matrix(rvec_to) * rotation_matrix(rvec_from).transpose();
    return angle_deg(rotation_matrix(p.rvec) * Rt.transpose());
}

} // namespace ballcal
