#include "sphere/photometric_model.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "sphere/photometric.h"

namespace ballcal
{
namespace photo
{

// 12-point Gauss-Legendre rule on [-1, 1].
constexpr int kQ = 12;
const double kGx[kQ] = {-0.9815606342467192, -0.9041172563704749, -0.7699026741943047, -0.5873179542866175,
                        -0.3678314989981802, -0.1252334085114689, 0.1252334085114689,  0.3678314989981802,
                        0.5873179542866175,  0.7699026741943047,  0.9041172563704749,  0.9815606342467192};
const double kGw[kQ] = {0.0471753363865118, 0.1069393259953184, 0.1600783285433462, 0.2031674267230659,
                        0.2334925365383548, 0.2491470458134028, 0.2491470458134028, 0.2334925365383548,
                        0.2031674267230659, 0.1600783285433462, 0.1069393259953184, 0.0471753363865118};

Geometry geometry(const Start &st, const Vec &p)
{
    Geometry g;
    const Eigen::Vector3d m = st.w0 + p[G0] * st.e1 + p[G1] * st.e2;
    const double mn = m.norm();
    g.w = m / mn;
    g.dw[0] = (st.e1 - g.w.dot(st.e1) * g.w) / mn;
    g.dw[1] = (st.e2 - g.w.dot(st.e2) * g.w) / mn;
    g.l = Eigen::Vector3d(p[L0], p[L1], p[L2]);
    g.alpha = p[ALPHA];
    g.sa = std::sin(g.alpha);
    g.ca = std::cos(g.alpha);
    g.D = 1.0 / g.sa;
    g.dD = -g.D * g.ca / g.sa;
    g.sigma = p[SIGMA];
    for (int k = 0; k < kQuad; k++) g.q[k] = p[Q0 + k];
    g.quad = st.quad;
    return g;
}

// One pixel's model value and, when J is given, its derivatives by the 11 parameters.
//
//   P = B + integral_0^(delta + 4 sigma) g_sigma(delta - s) (A - B + max(0, l . n(s))) ds
//
// n(s) = a(s) w + b(s) e: the unit normal of the surface point seen s px inside the outline along the
// pixel's direction e from the axis (a = lambda cos(theta_s) - D, b = lambda sin(theta_s), theta_s =
// alpha - s / k, D = 1 / sin(alpha), lambda the ray's distance to the point in sphere radii). The integral
// is the 12-point Gauss-Legendre rule in tau = sqrt(s) over [0, sqrt(S)], S = delta + 4 sigma (the
// substitution takes the limb's sqrt(s) rise): nodes s_j = S c_j^2, weights W_j = w_j S c_j. The
// derivatives are those of that sum, exactly (the nodes move with S): through the Gaussian, through S, and
// through l . n (by alpha, l, w and e).
double model(const BandPixel &px, const Geometry &g, const Vec &p, double *J)
{
    const Eigen::Vector3d &u = px.u;
    const double c = u.dot(g.w);
    Eigen::Vector3d e = u - c * g.w;
    const double sn = std::sqrt(e.squaredNorm() + 1e-30);
    e /= sn;
    const double theta = std::atan2(sn, c), k = px.k;
    const double delta = (g.alpha - theta) * k, sigma = g.sigma;
    const double B = p[B0] + p[B1] * px.x + p[B2] * px.y, A = p[AMB];
    if (J) std::fill(J, J + kParams, 0.0);
    const double S = delta + kSpread * sigma;
    if (!(S > 0)) {
        if (J) {
            J[B0] = 1;
            J[B1] = px.x;
            J[B2] = px.y;
        }
        return B;
    }
    const double Lw = g.l.dot(g.w), Le = g.l.dot(e);
    const double smax = 0.999 * g.alpha * k, norm = kInvSqrt2Pi / sigma;
    // sums over the nodes: Gs = sum W g, Ia/Ib = sum W g [F > 0] a/b, Pd / Ps = sum W g H dln g/d delta,
    // sigma, T = d/dS of the sum through the nodes, Ial = sum W g [F > 0] dF/d alpha
    double Gs = 0, Ia = 0, Ib = 0, acc = 0, Pd = 0, Ps = 0, T = 0, Ial = 0, Iq[kQuad] = {0, 0, 0, 0, 0};
    Eigen::Vector3d SA(0, 0, 0), SB(0, 0, 0); // sum W g a gQ, sum W g b gQ
    for (int q = 0; q < kQ; q++) {
        const double cq = 0.5 * (kGx[q] + 1.0);
        double s = S * cq * cq;
        const double W = kGw[q] * S * cq;
        const bool clamped = s > smax;
        if (clamped) s = smax;
        // cos and sin of theta_s = alpha - eps from the half-angle's (eps = s / k is below 0.1 rad)
        const double eps = s / k, e2 = eps * eps;
        const double ce = 1 - e2 * (0.5 - e2 * (1.0 / 24 - e2 / 720)),
                     se = eps * (1 - e2 * (1.0 / 6 - e2 * (1.0 / 120 - e2 / 5040)));
        const double ct = g.ca * ce + g.sa * se, st = g.sa * ce - g.ca * se;
        double disc = 1.0 - g.D * g.D * st * st;
        if (disc < 1e-12) disc = 1e-12;
        const double qq = std::sqrt(disc);
        const double lam = g.D * ct - qq;
        const double a = lam * ct - g.D, b = lam * st;
        const double F = a * Lw + b * Le, lit = F > 0 ? F : 0.0;
        // the quadratic (order-2 harmonic) shading terms at n = a w + b e: Q = sum q_k Y_k(n), its gradient
        // by n gQ, and gQ's parts along w and e
        double Y[kQuad] = {0, 0, 0, 0, 0}, Qv = 0, Qw = 0, Qe = 0;
        Eigen::Vector3d gQ(0, 0, 0);
        if (g.quad) {
            const Eigen::Vector3d n = a * g.w + b * e;
            Y[0] = n[0] * n[1];
            Y[1] = n[1] * n[2];
            Y[2] = n[0] * n[2];
            Y[3] = n[0] * n[0] - n[1] * n[1];
            Y[4] = 3 * n[2] * n[2] - 1;
            for (int m = 0; m < kQuad; m++) Qv += g.q[m] * Y[m];
            gQ = Eigen::Vector3d(g.q[0] * n[1] + g.q[2] * n[2] + 2 * g.q[3] * n[0],
                                 g.q[0] * n[0] + g.q[1] * n[2] - 2 * g.q[3] * n[1],
                                 g.q[1] * n[1] + g.q[2] * n[0] + 6 * g.q[4] * n[2]);
            Qw = gQ.dot(g.w);
            Qe = gQ.dot(e);
        }
        const double z = (delta - s) / sigma;
        const double gq = norm * std::exp(-0.5 * z * z), wg = W * gq;
        const double H = A - B + lit + Qv;
        acc += wg * H;
        if (!J) continue;
        Gs += wg;
        const double gd = -z / sigma, gs = (z * z - 1) / sigma; // d ln g / d delta, d ln g / d sigma
        Pd += wg * H * gd;
        Ps += wg * H * gs;
        double dFds = 0, dFda = 0;
        if (F > 0 || g.quad) {
            // a and b by theta_s (at fixed D) and by D (at fixed theta_s)
            const double dqt = -g.D * g.D * st * ct / qq, dqD = -g.D * st * st / qq;
            const double dlt = -g.D * st - dqt, dlD = ct - dqD;
            const double dat = dlt * ct - lam * st, dbt = dlt * st + lam * ct;
            const double daD = dlD * ct - 1, dbD = dlD * st;
            // the shading's gradient by n, along w and e: the light's where it is lit, and the quadratic's
            const double Gw = (F > 0 ? Lw : 0.0) + Qw, Ge = (F > 0 ? Le : 0.0) + Qe;
            const double Ft = dat * Gw + dbt * Ge, FD = daD * Gw + dbD * Ge;
            if (F > 0) {
                Ia += wg * a;
                Ib += wg * b;
            }
            if (g.quad) {
                for (int m = 0; m < kQuad; m++) Iq[m] += wg * Y[m];
                SA += wg * a * gQ;
                SB += wg * b * gQ;
            }
            dFds = clamped ? 0.0 : -Ft / k;
            dFda = Ft + FD * g.dD;
            Ial += wg * dFda;
        }
        // the node s_j = S c^2 and its weight W_j = w S c move with S: dW/dS = W / S, ds/dS = s / S
        T += wg / S * (H + (clamped ? 0.0 : s * (-gd * H + dFds)));
    }
    const double P = B + acc;
    if (J) {
        const double dPdd = Pd + T; // by delta, through the Gaussian and through S
        J[SIGMA] = Ps + kSpread * T;
        J[ALPHA] = k * dPdd + Ial;
        const double r = c / sn;
        for (int j = 0; j < 2; j++) {
            const Eigen::Vector3d &dw = g.dw[j];
            const double edw = e.dot(dw);
            const Eigen::Vector3d de = -edw * g.w - r * (dw - edw * e);
            J[G0 + j] = k * edw * dPdd + Ia * g.l.dot(dw) + Ib * g.l.dot(de) + SA.dot(dw) + SB.dot(de);
        }
        for (int i = 0; i < 3; i++) J[L0 + i] = Ia * g.w[i] + Ib * e[i];
        for (int m = 0; m < kQuad; m++) J[Q0 + m] = Iq[m];
        J[AMB] = Gs;
        J[B0] = 1 - Gs;
        J[B1] = (1 - Gs) * px.x;
        J[B2] = (1 - Gs) * px.y;
    }
    return P;
}

} // namespace photo

double photometric_derivative_check(int n, uint64_t seed)
{
    using namespace photo;
    // a sphere of 0.02 rad half-angle (40 px at 2000 px per radian) near the axis, pixels within 4 px of its
    // outline, parameters drawn at random; half the draws with the order-2 terms free
    uint64_t x = seed * 0x9E3779B97F4A7C15ull + 1;
    const auto U = [&x] { // xorshift64*, uniform in [-1, 1)
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        return double((x * 0x2545F4914F6CDD1Dull) >> 11) / double(1ull << 52) - 1.0;
    };
    double worst = 0;
    for (int t = 0; t < n; t++) {
        Start st;
        st.w0 = Eigen::Vector3d(0.1 * U(), 0.1 * U(), 1).normalized();
        st.e1 = st.w0.unitOrthogonal();
        st.e2 = st.w0.cross(st.e1);
        st.alpha0 = 0.02;
        st.quad = t % 2;
        Vec p = Vec::Zero();
        p[G0] = 1e-4 * U();
        p[G1] = 1e-4 * U();
        p[ALPHA] = 0.02 * (1 + 0.01 * U());
        p[SIGMA] = 1 + 0.5 * U();
        for (int i = 0; i < 3; i++) p[L0 + i] = 40 * U();
        p[AMB] = 50;
        p[B0] = 20;
        p[B1] = 3;
        p[B2] = -2;
        if (st.quad)
            for (int m = 0; m < kQuad; m++) p[Q0 + m] = 20 * U();
        const double k = 2000, th = 0.02 + 4.0 / k * U(), ph = M_PI * U();
        const Eigen::Vector3d e = st.e1 * std::cos(ph) + st.e2 * std::sin(ph);
        BandPixel px{(st.w0 * std::cos(th) + e * std::sin(th)).normalized(), 0, 0, k, 0.3, -0.2, 0, 0, 0};
        double J[kParams];
        model(px, geometry(st, p), p, J);
        for (int i = 0; i < kParams; i++) {
            if (!st.quad && i >= Q0) continue;
            const double h = (i == G0 || i == G1) ? 1e-8 : (i == ALPHA ? 1e-9 : 1e-5);
            Vec a = p, b = p;
            a[i] += h;
            b[i] -= h;
            const double fd =
                (model(px, geometry(st, a), a, nullptr) - model(px, geometry(st, b), b, nullptr)) / (2 * h);
            // relative to the derivative's size, with a floor of 1e-3 DN per unit (per 80000 DN a radian for
            // the axis offsets, whose derivatives are k x 40 DN of contrast)
            const double scale = std::fabs(fd) + (i <= G1 ? 1e-3 * k * 40 : 1e-3);
            worst = std::max(worst, std::fabs(fd - J[i]) / scale);
        }
    }
    return worst;
}

} // namespace ballcal
