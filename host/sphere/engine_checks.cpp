// The double reference's outline self-checks (engine_checks.h).
#include "sphere/engine_checks.h"

#include <algorithm>
#include <cmath>

namespace ballcal::detail
{

// The core's shading(): the first harmonic of slope / contrast around the outline over the
// used points (ray k of s.rays at angle 2 pi k / rays), SHADED beyond 3 sigma and 0.007.
void shading_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, SphereOut &sphere)
{
    std::vector<double> r, c, sn;
    double fall = 0;
    for (size_t i = 0; i < pts.size(); i++) {
        if (!use[i] || pts[i].contrast <= 0) continue;
        r.push_back(std::clamp(pts[i].slope / pts[i].contrast, -4.0, 4.0));
        fall += std::clamp(pts[i].fall / pts[i].contrast, -4.0, 4.0);
        const double a = 2 * M_PI * pts[i].ray / std::max(1, sphere.rays);
        c.push_back(std::cos(a));
        sn.push_back(std::sin(a));
    }
    if (r.size() < 8) return;
    double m = 0, scc = 0, sss = 0, a = 0, b = 0, var = 0;
    for (double x : r) m += x;
    m /= double(r.size());
    for (size_t i = 0; i < r.size(); i++) {
        a += (r[i] - m) * c[i];
        b += (r[i] - m) * sn[i];
        scc += c[i] * c[i];
        sss += sn[i] * sn[i];
        var += (r[i] - m) * (r[i] - m);
    }
    if (scc <= 0 || sss <= 0) return;
    sphere.shade = {a / scc, b / sss};
    sphere.shade_mean = m - fall / double(r.size()); // the rise beyond the blur's symmetric share
    sphere.shade_noise = std::sqrt(var / double(r.size()) / (std::floor(scc) + 1));
    if (std::hypot(sphere.shade[0], sphere.shade[1]) > std::max(3 * sphere.shade_noise, 459 / 65536.0))
        sphere.flags |= BC_FLAG_SHADED;
}

// The core's levels(): the first harmonic of the radial 80 %-20 % width (the along-line width, less what the
// background's gradient along the line makes of it, times the larger of |dx|, |dy| over |d| of the point from
// the ellipse centre) from the differences of opposite rays
// (k and k + rays / 2), its 1 sigma from their residual scatter, SHADED beyond 4 sigma and 0.012 px.
void levels_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, double cx, double cy,
              SphereOut &sphere)
{
    const int nr = sphere.rays, half = nr / 2;
    if (nr < 16 || nr > int(BC_MAX_EDGE_POINTS)) return;
    // the background's gradient: a plane through the outer plateaus over the outline
    double mx = 0, my = 0, sxl = 0, syl = 0, sxx = 0, syy = 0, g[2] = {0, 0};
    int cnt = 0;
    for (size_t i = 0; i < pts.size(); i++)
        if (use[i] && pts[i].lv_in > 0) {
            mx += pts[i].x;
            my += pts[i].y;
            cnt++;
        }
    if (cnt < 8) return;
    mx /= cnt;
    my /= cnt;
    for (size_t i = 0; i < pts.size(); i++)
        if (use[i] && pts[i].lv_in > 0) {
            sxl += (pts[i].x - mx) * pts[i].lout;
            syl += (pts[i].y - my) * pts[i].lout;
            sxx += (pts[i].x - mx) * (pts[i].x - mx);
            syy += (pts[i].y - my) * (pts[i].y - my);
        }
    if (sxx > 0) g[0] = sxl / sxx;
    if (syy > 0) g[1] = syl / syy;
    std::vector<double> wr(size_t(nr), -1);
    for (size_t i = 0; i < pts.size(); i++) {
        if (!use[i] || pts[i].lv_in <= 0 || pts[i].ray >= nr) continue;
        const double a = 2 * M_PI * pts[i].ray / nr, c = std::cos(a), sn = std::sin(a);
        const bool horiz = std::fabs(c) >= std::fabs(sn);
        const double along = ((horiz ? c : sn) >= 0 ? 1 : -1) * g[horiz ? 0 : 1];
        const double w = std::max(0.0, pts[i].lv_in + pts[i].lv_out - pts[i].ramp * along);
        const double dx = std::fabs(pts[i].x - cx), dy = std::fabs(pts[i].y - cy), d = std::hypot(dx, dy);
        if (d > 0) wr[size_t(pts[i].ray)] = w * std::max(dx, dy) / d;
    }
    double sdc = 0, sds = 0, scc = 0, sss = 0, var = 0;
    int np = 0;
    auto dir = [&](int k) { return 2 * M_PI * k / nr; };
    for (int k = 0; k < half; k++) {
        if (wr[size_t(k)] < 0 || wr[size_t(k + half)] < 0) continue;
        const double d = wr[size_t(k)] - wr[size_t(k + half)], c = std::cos(dir(k)), sn = std::sin(dir(k));
        sdc += d * c;
        sds += d * sn;
        scc += c * c;
        sss += sn * sn;
        np++;
    }
    if (np < 8 || scc <= 0 || sss <= 0) return;
    const double a = sdc / (2 * scc), b = sds / (2 * sss);
    // the residuals' correlation from one pair to the next (neighbouring rays share pixels): the larger of an
    // AR(1) chain's (1 + rho1) / (1 - rho1) and 1 + 2 (rho1 + rho2) times the variance of the mean, capped at
    // 16, over np - 4 (the third harmonic taken out first: a lamp's width pattern has one); the core's
    // level_var
    double lag1 = 0, lag2 = 0, prev = 0, prev2 = 0, s3c = 0, s3s = 0, q3c = 0, q3s = 0;
    for (int k = 0; k < half; k++) {
        if (wr[size_t(k)] < 0 || wr[size_t(k + half)] < 0) continue;
        const double d =
            wr[size_t(k)] - wr[size_t(k + half)] - 2 * (a * std::cos(dir(k)) + b * std::sin(dir(k)));
        s3c += d * std::cos(3 * dir(k));
        s3s += d * std::sin(3 * dir(k));
        q3c += std::cos(3 * dir(k)) * std::cos(3 * dir(k));
        q3s += std::sin(3 * dir(k)) * std::sin(3 * dir(k));
    }
    const double a3 = q3c > 0 ? s3c / q3c : 0, b3 = q3s > 0 ? s3s / q3s : 0;
    int have = 0;
    for (int k = 0; k < half; k++) {
        if (wr[size_t(k)] < 0 || wr[size_t(k + half)] < 0) {
            have = 0;
            continue;
        }
        const double d = wr[size_t(k)] - wr[size_t(k + half)] -
                         2 * (a * std::cos(dir(k)) + b * std::sin(dir(k))) -
                         (a3 * std::cos(3 * dir(k)) + b3 * std::sin(3 * dir(k)));
        var += d * d;
        if (have >= 1) lag1 += d * prev;
        if (have >= 2) lag2 += d * prev2;
        prev2 = prev;
        prev = d;
        have = std::min(have + 1, 2);
    }
    const double rho = var > 0 ? std::clamp(lag1 / var, 0.0, 15.0 / 17) : 0;
    const double f2 = var > 0 ? 1 + 2 * (lag1 + lag2) / var : 1;
    var = var / (np > 8 ? np - 4 : np) * std::min(std::max((1 + rho) / (1 - rho), f2), 16.0) * 1.21;
    sphere.level_shift = {a, b};
    sphere.level_noise = std::sqrt(var / (4 * (std::floor(scc) + 1)));
    if (std::hypot(a, b) > std::max(4 * sphere.level_noise, 786 / 65536.0)) sphere.flags |= BC_FLAG_SHADED;
}

// The core's self_check: the outline RMS the noise explains, 0.72 x 1.048 x 2 med(dn) / med(grad) px (grad
// per 2 px), MODEL_MISMATCH beyond 3 of it + 0.03 px.
void self_check_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, SphereOut &sphere)
{
    std::vector<double> dn, gr;
    for (size_t i = 0; i < pts.size(); i++)
        if (use[i]) {
            dn.push_back(pts[i].dn);
            gr.push_back(pts[i].grad);
        }
    if (dn.size() < 5) return;
    const double mg = median(gr, 0);
    if (mg <= 0) return;
    sphere.fit_pred = 386.0 / 256.0 * median(dn, 0) / mg;
    if (sphere.fit_rms > 3 * sphere.fit_pred + 0.03) sphere.flags |= BC_FLAG_MODEL_MISMATCH;
}

} // namespace ballcal::detail
