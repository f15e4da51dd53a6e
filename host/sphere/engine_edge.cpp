// The double reference's edge locator (bc_ray_edge in double, common/src/bc_outline.c), internal to
// sphere/engine.cpp: split from it along the reference's own layers (the edge, the outline, the fit).
#include "sphere/engine_edge.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace ballcal::detail
{

namespace
{
double pix(const Image &img, int x, int y)
{
    return double(img.at(uint32_t(x), uint32_t(y)));
}

// The core's cross_t: where sm crosses level between samples j and j + 1, t in [0, 1] on the cubic through
// sm[j - 1 .. j + 2], two Newton steps from the linear estimate.
double cross_t_d(const std::vector<double> &sm, int j, double level)
{
    const double w0 = sm[size_t(j - 1)] - level, w1 = sm[size_t(j)] - level, w2 = sm[size_t(j + 1)] - level,
                 w3 = sm[size_t(j + 2)] - level;
    double t = w1 / (w1 - w2);
    for (int it = 0; it < 2; it++) {
        const double t2 = t * t, t3 = t2 * t;
        const double P = w0 * (-(t3 - 3 * t2 + 2 * t) / 6) + w1 * ((t3 - 2 * t2 - t + 2) / 2) +
                         w2 * (-(t3 - t2 - 2 * t) / 2) + w3 * ((t3 - t) / 6);
        const double D = w0 * (-(3 * t2 - 6 * t + 2) / 6) + w1 * ((3 * t2 - 4 * t - 1) / 2) +
                         w2 * (-(3 * t2 - 2 * t - 2) / 2) + w3 * ((3 * t2 - 1) / 6);
        if (D == 0) break;
        t = std::clamp(t - P / D, 0.0, 1.0);
    }
    return t;
}

} // namespace

// Same algorithm as bc_ray_edge, in double: the pixel row or column
// through the coarse crossing, Gaussian smoothing (sigma 0.8 px, the same
// 7 taps), the 50% crossing between local plateaus on the cubic through
// four samples (two Newton steps from the linear estimate). One function, as bc_ray_edge is: the differential
// tests compare the two step for step.
// (Over 80 lines for that reason.)
bool ray_edge_d(const Image &img, const bc_ray &r, int pol, EdgeD &e)
{
    static const double ks[4] = {2044 / 4096.0, 935 / 4096.0, 90 / 4096.0, 2 / 4096.0};
    const int W = BC_EDGE_WIN, H = W / 2, sign = pol == BC_POL_DARK ? -1 : 1;
    const int64_t xcq = int64_t(r.ox) + int64_t(r.n / 2) * r.dx,
                  ycq = int64_t(r.oy) + int64_t(r.n / 2) * r.dy;
    const bool horiz = std::abs(r.dx) >= std::abs(r.dy);
    const int step = horiz ? (r.dx >= 0 ? 1 : -1) : (r.dy >= 0 ? 1 : -1);
    int ic = int(((horiz ? xcq : ycq) + 32768) >> 16);
    const int line = int(((horiz ? ycq : xcq) + 32768) >> 16);
    const int len = int(horiz ? img.width : img.height), other = int(horiz ? img.height : img.width);
    if (line < 0 || line >= other) return false;
    std::vector<double> v(static_cast<size_t>(W)), sm(static_cast<size_t>(W));
    int jb = 0;
    double gb = 0;
    for (int pass = 0; pass < 2; pass++) {
        if (ic - H < 0 || ic + H >= len) return false;
        for (int j = 0; j < W; j++) {
            const int q = ic + step * (j - H);
            v[size_t(j)] = horiz ? pix(img, q, line) : pix(img, line, q);
        }
        for (int j = 3; j < W - 3; j++) {
            double acc = ks[0] * v[size_t(j)];
            for (int k = 1; k <= 3; k++) acc += ks[k] * (v[size_t(j - k)] + v[size_t(j + k)]);
            sm[size_t(j)] = acc;
        }
        jb = 0;
        gb = 0;
        for (int j = 4; j < W - 4; j++) {
            const double g = sign * (sm[size_t(j - 1)] - sm[size_t(j + 1)]);
            if (g > gb) {
                gb = g;
                jb = j;
            }
        }
        if (gb <= 0) return false;
        if (pass == 0 && (jb - H > 1 || jb - H < -1)) {
            ic += step * (jb - H);
            continue;
        }
        break;
    }
    if (jb < 5 || jb > W - 6) return false;
    // the core's plateaus: 4-6 px in and out of the window's centre along the ray, bilinearly
    double lin = 0, lout = 0;
    {
        const int64_t wx = int64_t(horiz ? ic : line) * 65536, wy = int64_t(horiz ? line : ic) * 65536;
        const int64_t ux = 2 * int64_t(r.dx), uy = 2 * int64_t(r.dy);
        const auto at = [&](int64_t x, int64_t y) {
            const int x0 = int(x >> 16), y0 = int(y >> 16);
            const double fx = double(x & 0xFFFF) / 65536, fy = double(y & 0xFFFF) / 65536;
            return (1 - fy) * ((1 - fx) * pix(img, x0, y0) + fx * pix(img, x0 + 1, y0)) +
                   fy * ((1 - fx) * pix(img, x0, y0 + 1) + fx * pix(img, x0 + 1, y0 + 1));
        };
        for (int64_t d = 4; d <= 6; d++) {
            lin += at(wx - d * ux, wy - d * uy) / 3;
            lout += at(wx + d * ux, wy + d * uy) / 3;
        }
    }
    const double mid = (lin + lout) / 2;
    int kb = -1;
    for (int j = jb - 1; j <= jb; j++) {
        const double a = sm[size_t(j)] - mid, b = sm[size_t(j + 1)] - mid;
        if ((sign > 0 && a >= 0 && b < 0) || (sign < 0 && a <= 0 && b > 0)) {
            kb = j;
            break;
        }
    }
    if (kb < 0) return false;
    const double t = cross_t_d(sm, kb, mid);
    const double along = ic + step * (kb - H + t);
    e.x = horiz ? along : line;
    e.y = horiz ? line : along;
    e.grad = gb;
    e.contrast = sign * (lin - lout);
    {
        // the core's interior rise: 5-6 px inside the crossing against 2-3 px inside
        const int jd = std::max(0, kb - 6), jn = std::max(jd + 2, kb - 3);
        e.slope = sign * ((v[size_t(jd)] + v[size_t(jd + 1)]) - (v[size_t(jn)] + v[size_t(jn + 1)])) / 2;
        // its mirror outside, the blur's share: 2-4 px out against 5-7 px out
        const int jf = std::min(kb + 6, W - 2), jm = std::min(kb + 3, jf - 2);
        e.fall = sign * ((v[size_t(jm)] + v[size_t(jm + 1)]) - (v[size_t(jf)] + v[size_t(jf + 1)])) / 2;
    }
    {
        // the core's distances to the 80 % (in) and 20 % (out) crossings along the line (0: not crossed)
        const double l80 = lin - (lin - lout) / 5, l20 = lout + (lin - lout) / 5, p50 = kb + t;
        double p80 = -1, p20 = -1;
        for (int j = kb; j >= 4 && p80 < 0; j--)
            if (sign * (sm[size_t(j)] - l80) >= 0 && sign * (sm[size_t(j + 1)] - l80) < 0)
                p80 = j + cross_t_d(sm, j, l80);
        for (int j = kb; j <= W - 6 && p20 < 0; j++)
            if (sign * (sm[size_t(j)] - l20) > 0 && sign * (sm[size_t(j + 1)] - l20) <= 0)
                p20 = j + cross_t_d(sm, j, l20);
        if (p80 >= 0 && p20 > p50 && p50 > p80) {
            e.lv_in = p50 - p80;
            e.lv_out = p20 - p50;
        }
    }
    e.lout = lout;
    // the core's ramp: (0.6 D - 0.9) / (0.7 gb / 2) px per DN/px, D the outer plateau's distance from the
    // crossing along the line (the plateau is 5 px from the window's centre along the ray)
    const double share = std::max(0.5, std::fabs(2.0 * (horiz ? r.dx : r.dy) / 65536.0));
    e.ramp = -sign * (0.6 * (5 / share - (kb - H + t)) - 0.9) * (2 / 0.7) / gb;
    e.dn = std::fabs(v[size_t(W - 2)] - v[size_t(W - 3)]); // the core's noise sample
    e.ray = r.index;
    const double full = std::ldexp(1.0, img.bits) - 1; // saturation at the data's depth
    e.sat = pol == BC_POL_DARK ? v[1] <= 0 : v[1] >= full;
    return true;
}
} // namespace ballcal::detail
