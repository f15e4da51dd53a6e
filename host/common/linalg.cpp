#include "common/linalg.h"

#include <Eigen/Dense>

namespace ballcal::linalg
{

Svd svd(const Eigen::MatrixXd &A)
{
    Eigen::JacobiSVD<Eigen::MatrixXd> d(A, Eigen::ComputeFullV);
    return {d.singularValues(), d.matrixV()};
}

Eigen::VectorXd singular_values(const Eigen::MatrixXd &A)
{
    return Eigen::JacobiSVD<Eigen::MatrixXd>(A).singularValues();
}

Eigen::VectorXd null_vector(const Eigen::MatrixXd &A)
{
    const Svd d = svd(A);
    return d.V.col(d.V.cols() - 1);
}

Eigen::MatrixXd least_squares(const Eigen::MatrixXd &A, const Eigen::MatrixXd &B, double threshold,
                              long *rank)
{
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(A);
    if (threshold > 0) qr.setThreshold(threshold);
    if (rank) *rank = long(qr.rank());
    return qr.solve(B);
}

Qr3 qr(const Eigen::Matrix3d &M)
{
    const Eigen::HouseholderQR<Eigen::Matrix3d> d(M);
    return {d.householderQ(), d.matrixQR().triangularView<Eigen::Upper>()};
}

Eigen::Vector3cd eigenvalues(const Eigen::Matrix3d &M)
{
    return Eigen::EigenSolver<Eigen::Matrix3d>(M, false).eigenvalues();
}

Eigen::Vector2d symmetric_eigenvalues(const Eigen::Matrix2d &M)
{
    return Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(M, Eigen::EigenvaluesOnly).eigenvalues();
}

SymmetricEigen3 symmetric_eigen(const Eigen::Matrix3d &M)
{
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> e(M);
    return {e.eigenvalues(), e.eigenvectors()};
}

SymmetricEigenX symmetric_eigen(const Eigen::MatrixXd &M)
{
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(M);
    SymmetricEigenX r;
    r.ok = es.info() == Eigen::Success;
    if (r.ok) {
        r.values = es.eigenvalues();
        r.vectors = es.eigenvectors();
    }
    return r;
}

} // namespace ballcal::linalg
