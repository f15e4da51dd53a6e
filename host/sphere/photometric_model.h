// The photometric refinement's model (photometric.h): the parameters, a band pixel, and each pixel's value
// with its derivatives by the 16 parameters. photometric.cpp collects the band and fits it.
#pragma once
#include <Eigen/Dense>

namespace ballcal
{
namespace photo
{

constexpr double kSpread = 4.0; // the edge spread's Gaussian is integrated over +-4 sigma
constexpr int kParams = 16;     // g0 g1 alpha sigma | l0 l1 l2 A | b0 b1 b2 | q0-q4
constexpr double kInvSqrt2Pi = 0.3989422804014327;

struct BandPixel {
    Eigen::Vector3d u; // unit ray of the pixel centre (undistorted)
    int px, py;        // the pixel
    double k;          // px per radian of angle from the cone axis, at this pixel
    double x, y;       // position relative to the band's centre, 100 px units
    double val;        // DN
    double delta0;     // depth inside the starting outline, px
    int sector;
};

// The model's parameters: the cone's axis w = normalise(w0 + g0 e1 + g1 e2) and half-angle alpha, the
// edge spread sigma, the light l (albedo x direction), the ambient A and the background plane b.
using Vec = Eigen::Matrix<double, kParams, 1>;
using Mat = Eigen::Matrix<double, kParams, kParams>;
enum { G0 = 0, G1, ALPHA, SIGMA, L0, L1, L2, AMB, B0, B1, B2, Q0, Q1, Q2, Q3, Q4 };
constexpr int kQuad = 5; // the order-2 harmonic terms q0-q4

struct Start {
    Eigen::Vector3d w0, e1, e2;
    double alpha0 = 0;
    bool quad = false;
};

// What the model needs of the parameters once per evaluation.
struct Geometry {
    Eigen::Vector3d w, dw[2], l;
    double alpha, sa, ca, D, dD, sigma;
    double q[kQuad];
    bool quad;
};

Geometry geometry(const Start &st, const Vec &p);
// One pixel's model value and, when J is given, its derivatives by the parameters (photometric_model.cpp).
double model(const BandPixel &px, const Geometry &g, const Vec &p, double *J);

} // namespace photo
} // namespace ballcal
