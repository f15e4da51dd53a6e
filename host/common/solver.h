// The Ceres options of every nonlinear solve in the host (the photometric fit, the camera bundle, the
// line-scan refinement): a dense linear solver, an iteration bound, tolerances, and a time bound. The time
// bound is a safety net that real work never reaches (docs/robustness.md): it bounds what any input can cost,
// and a solve it stops is reported as not converged.
#pragma once
#include <ceres/ceres.h>

namespace ballcal
{
// gradient_tol < 0 keeps Ceres's default.
inline ceres::Solver::Options bounded_solver(ceres::LinearSolverType solver, int iterations, double seconds,
                                             double tol, double gradient_tol = -1)
{
    ceres::Solver::Options opt;
    opt.linear_solver_type = solver;
    opt.max_num_iterations = iterations;
    opt.max_solver_time_in_seconds = seconds;
    opt.function_tolerance = tol;
    opt.parameter_tolerance = tol;
    if (gradient_tol >= 0) opt.gradient_tolerance = gradient_tol;
    opt.num_threads = 1;
    return opt;
}

} // namespace ballcal
