// The one lens model of the host: OpenCV's radial-tangential distortion (k1 k2 p1 p2 k3) on
// normalised coordinates, its inverse, and the pinhole between normalised coordinates and pixels
// (docs/geometry.md, §1). Templates, so that the calibrations run them on Ceres Jets and get their
// Jacobians by automatic differentiation; the engines and the studies run them on doubles.
//
// The renderer (sim/bc_render.c) is C and keeps its own copy of the same formulas, bcr_distort and
// bcr_undistort; tests/host/test_lens.cpp holds the two to the same numbers.
#pragma once
#include <array>
#include <cmath>

#include "common/camera.h"

namespace ballcal::lens
{

// The value part of a scalar or of a Ceres Jet (its member `a`), for convergence tests.
inline double value_of(double v)
{
    return v;
}
template <class J> double value_of(const J &j)
{
    return j.a;
}

// d = {k1, k2, p1, p2}; k3 apart, because the calibrations may hold it constant on its own.
template <class T> void distort(const T *d, const T &k3, const T &x, const T &y, T &xd, T &yd)
{
    const T r2 = x * x + y * y;
    const T rad = T(1) + d[0] * r2 + d[1] * r2 * r2 + k3 * r2 * r2 * r2;
    xd = x * rad + T(2) * d[2] * x * y + d[3] * (r2 + T(2) * x * x);
    yd = y * rad + d[2] * (r2 + T(2) * y * y) + T(2) * d[3] * x * y;
}

// The Jacobian of distort with respect to (x, y) at a point (doubles): symmetric,
// [jxx jxy; jxy jyy].
inline void distort_jacobian(const double *d, double k3, double x, double y, double &jxx, double &jxy,
                             double &jyy)
{
    const double r2 = x * x + y * y;
    const double rad = 1 + d[0] * r2 + d[1] * r2 * r2 + k3 * r2 * r2 * r2;
    const double drad = d[0] + 2 * d[1] * r2 + 3 * k3 * r2 * r2; // d rad / d r2
    jxx = rad + 2 * x * x * drad + 2 * d[2] * y + 6 * d[3] * x;
    jxy = 2 * x * y * drad + 2 * d[2] * x + 2 * d[3] * y;
    jyy = rad + 2 * y * y * drad + 6 * d[2] * y + 2 * d[3] * x;
}

// The inverse, by the fixed-point iteration p <- p - (distort(p) - pd) from p = pd: it converges
// where the distortion's Jacobian stays within 1 +- 1 of the identity (|k1| r^2 below about 0.3
// inside the image, every lens this project meets), to 1e-15 in at most 50 steps (the renderer's
// bound; strong barrel lenses need about 40 steps in the corners).
//
// On Jets the iteration runs on the values alone (doubles), and the derivatives come from one Newton
// step from the converged point p0 with the Jacobian J there: p = p0 - J^-1 (distort(p0) - pd), the
// implicit function theorem's dp = -J^-1 d(distort - pd). The same first derivatives as iterating the
// Jets to convergence, for one distortion evaluation on Jets instead of up to 50.
inline void undistort(const double *d, const double &k3, const double &xd, const double &yd, double &x,
                      double &y)
{
    x = xd;
    y = yd;
    for (int it = 0; it < 50; it++) {
        double fx, fy;
        distort(d, k3, x, y, fx, fy);
        const double ex = fx - xd, ey = fy - yd;
        x -= ex;
        y -= ey;
        if (std::fabs(ex) < 1e-15 && std::fabs(ey) < 1e-15) break;
    }
}
template <class T> void undistort(const T *d, const T &k3, const T &xd, const T &yd, T &x, T &y)
{
    const double dv[4] = {value_of(d[0]), value_of(d[1]), value_of(d[2]), value_of(d[3])}, k3v = value_of(k3);
    double x0, y0;
    undistort(dv, k3v, value_of(xd), value_of(yd), x0, y0);
    double jxx, jxy, jyy;
    distort_jacobian(dv, k3v, x0, y0, jxx, jxy, jyy);
    const double det = jxx * jyy - jxy * jxy, ixx = jyy / det, ixy = -jxy / det, iyy = jxx / det;
    T fx, fy;
    distort(d, k3, T(x0), T(y0), fx, fy);
    const T ex = fx - xd, ey = fy - yd;
    x = T(x0) - (ixx * ex + ixy * ey);
    y = T(y0) - (ixy * ex + iyy * ey);
}

// On a Camera, doubles.
inline void distort(const Camera &cam, double x, double y, double &xd, double &yd)
{
    distort(cam.dist.data(), cam.dist[4], x, y, xd, yd);
}
// The normalised undistorted coordinates of pixel (u, v).
inline void unproject(const Camera &cam, double u, double v, double &x, double &y)
{
    const double xd = (u - cam.cx) / cam.fx, yd = (v - cam.cy) / cam.fy;
    if (cam.dist == std::array<double, 5>{}) {
        x = xd;
        y = yd;
        return;
    }
    undistort(cam.dist.data(), cam.dist[4], xd, yd, x, y);
}
// The pixel of normalised undistorted coordinates (x, y).
inline std::array<double, 2> project(const Camera &cam, double x, double y)
{
    double xd, yd;
    distort(cam, x, y, xd, yd);
    return {cam.fx * xd + cam.cx, cam.fy * yd + cam.cy};
}

} // namespace ballcal::lens
