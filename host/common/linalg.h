// Dense decompositions the host's solvers share, instantiated once (linalg.cpp). Eigen 3.4's
// JacobiSVD, ColPivHouseholderQR and EigenSolver cost 14-26 s of compile each in every translation unit
// that instantiates them, and the DLT, conic, correction and line-scan solvers all use them.
#pragma once
#include <Eigen/Core>

namespace ballcal::linalg
{

// Singular values of A, descending, and the right singular vectors (V: cols x cols, so that a
// system with fewer rows than columns still gets its null space). Jacobi SVD, full V.
struct Svd {
    Eigen::VectorXd s;
    Eigen::MatrixXd V;
};
Svd svd(const Eigen::MatrixXd &A);

// The singular values alone (conditioning, rank).
Eigen::VectorXd singular_values(const Eigen::MatrixXd &A);

// The unit x minimising |A x|: V's last column.
Eigen::VectorXd null_vector(const Eigen::MatrixXd &A);

// The least-squares solution of A X = B (column-pivoting Householder QR). threshold > 0 sets the
// pivot threshold under which a column counts as dependent (Eigen's default otherwise); rank, when
// given, receives the rank the QR found.
Eigen::MatrixXd least_squares(const Eigen::MatrixXd &A, const Eigen::MatrixXd &B, double threshold = 0,
                              long *rank = nullptr);
inline Eigen::VectorXd least_squares(const Eigen::MatrixXd &A, const Eigen::VectorXd &b)
{
    return least_squares(A, Eigen::MatrixXd(b)).col(0);
}

// M = Q R with Q orthogonal and R upper-triangular (Householder QR of a 3 x 3 matrix).
struct Qr3 {
    Eigen::Matrix3d Q, R;
};
Qr3 qr(const Eigen::Matrix3d &M);

// The eigenvalues of a real 3 x 3 matrix (complex in general).
Eigen::Vector3cd eigenvalues(const Eigen::Matrix3d &M);

// The eigenvalues of a symmetric matrix, ascending, and (3 x 3) the unit eigenvectors as columns in
// the same order (Eigen's SelfAdjointEigenSolver, iterative).
Eigen::Vector2d symmetric_eigenvalues(const Eigen::Matrix2d &M);
struct SymmetricEigen3 {
    Eigen::Vector3d values;
    Eigen::Matrix3d vectors;
};
SymmetricEigen3 symmetric_eigen(const Eigen::Matrix3d &M);
// The same for a symmetric matrix of any size (the calibrations' covariances); ok false when the solver
// fails.
struct SymmetricEigenX {
    Eigen::VectorXd values;
    Eigen::MatrixXd vectors;
    bool ok = false;
};
SymmetricEigenX symmetric_eigen(const Eigen::MatrixXd &M);

} // namespace ballcal::linalg
