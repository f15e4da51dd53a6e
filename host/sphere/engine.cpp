#include "sphere/engine.h"
#include "sphere/engine_checks.h"
#include "sphere/engine_edge.h"

#include "common/lens.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

namespace ballcal
{
using detail::EdgeD;
using detail::levels_d;
using detail::ray_edge_d;
using detail::self_check_d;
using detail::shading_d;

std::vector<std::string> flag_names(uint32_t f)
{
    static const char *names[BC_FLAG_COUNT] = {"truncated", "merged",     "low_contrast",   "partial_arc",
                                               "poor_fit",  "few_points", "saturated",      "no_center",
                                               "occluded",  "shaded",     "model_mismatch", "imprecise"};
    std::vector<std::string> out;
    for (int i = 0; i < BC_FLAG_COUNT; i++)
        if (f & (1u << i)) out.push_back(names[i]);
    return out;
}

std::vector<std::string> flag_reasons(const SphereOut &sphere, int min_contrast, const bc_params *fixed)
{
    std::vector<std::string> r;
    const uint32_t f = sphere.flags;
    if (f & BC_FLAG_TRUNCATED) r.push_back("truncated: the outline leaves the frame or ROI");
    if (f & BC_FLAG_MERGED)
        r.push_back("merged: the blob is not one sphere (touching or overlapping objects)");
    if (f & BC_FLAG_LOW_CONTRAST)
        r.push_back("low_contrast: median edge contrast " + std::to_string(sphere.contrast) +
                    " DN (8-bit scale) is below min_contrast " + std::to_string(min_contrast) +
                    " (--min-contrast; for 16-bit files check --bits)");
    if (f & BC_FLAG_PARTIAL_ARC)
        r.push_back("partial_arc: outline seen over " + std::to_string(sphere.arc_deg) + " deg, below 300");
    if (f & BC_FLAG_POOR_FIT) r.push_back("poor_fit: outline residual above 0.25 px");
    if (f & BC_FLAG_FEW_POINTS)
        r.push_back("few_points: " + std::to_string(sphere.edge_points) + " outline points, below 16");
    if (f & BC_FLAG_SATURATED) r.push_back("saturated: the sphere's inside is clipped at full scale");
    if (f & BC_FLAG_NO_CENTER) {
        // the core's NORM_LIMIT (bc_fit.c): the outline's extreme on the normalised plane, before the lens
        const bool wide =
            fixed && fixed->has_camera &&
            (std::fabs(sphere.ecx - fixed->cam.cx / 65536.0) + sphere.ea > 1.5 * fixed->cam.fx / 65536.0 ||
             std::fabs(sphere.ecy - fixed->cam.cy / 65536.0) + sphere.ea > 1.5 * fixed->cam.fy / 65536.0);
        r.push_back(
            wide ? "no_center: the outline reaches beyond the fixed-point core's field (|x|, |y| <= 1.5 "
                   "on the normalised plane: 56 deg off the axis per axis); --engine float measures it"
                 : "no_center: the outline fit was refused");
    }
    if (f & BC_FLAG_SHADED)
        r.push_back(
            "shaded: the edge's interior rise changes around the outline, or its outlines at 20 % and 80 % "
            "of the contrast are not concentric (a lamp's shading pulls the outline); light from behind, or "
            "let the host refine it (a camera, and refine auto or "
            "photometric)");
    if (f & BC_FLAG_MODEL_MISMATCH)
        r.push_back("model_mismatch: the pixels fit worse than their noise explains");
    if (f & BC_FLAG_IMPRECISE)
        r.push_back(
            "imprecise: the centre's 1 sigma exceeds 0.005 px, so the core cannot trust it to 0.02 px "
            "(a small, dim or blurred sphere); --refine auto refines it, or states its 1 sigma "
            "with the shading its test cannot exclude");
    return r;
}

static double q16(int64_t v)
{
    return std::ldexp(double(v), -16);
}

FrameOut detect_fixed(const Image &img, const bc_params &params, bc_workspace &ws)
{
    return detect_fixed(img.frame(), params, ws);
}

FrameOut detect_fixed(const bc_frame &frame, const bc_params &params, bc_workspace &ws)
{
    FrameOut out;
    static_assert(sizeof(bc_result) < 64 * 1024, "bc_result fits on the stack");
    bc_result r;
    const int err = bc_detect_spheres(&frame, &params, &ws, &r);
    if (err) throw std::runtime_error(std::string("core: ") + bc_strerror(err));
    out.threshold = r.threshold;
    out.polarity = r.polarity;
    out.other_polarity = r.other_polarity != 0;
    out.blobs = r.blobs;
    out.too_small = r.too_small;
    out.too_large = r.too_large;
    out.dropped = r.dropped;
    out.flat = r.flat != 0;
    out.label_overflow = r.label_overflow != 0;
    out.noise_dn = r.noise / 256.0;
    out.min_contrast = int(bc_min_contrast(&params, &ws));
    for (uint32_t i = 0; i < r.count; i++) {
        const bc_sphere &s = r.s[i];
        SphereOut o;
        o.u = q16(s.u);
        o.v = q16(s.v);
        o.u_und = q16(s.u_und);
        o.v_und = q16(s.v_und);
        o.ecx = q16(s.ellipse.cx);
        o.ecy = q16(s.ellipse.cy);
        o.ea = q16(s.ellipse.a);
        o.eb = q16(s.ellipse.b);
        o.eangle = q16(s.ellipse.angle_deg);
        o.fit_rms = q16(s.fit_rms_px);
        o.edge_points = s.edge_points;
        o.rays = s.rays;
        o.arc_deg = s.arc_deg;
        o.contrast = s.contrast;
        o.has_3d = s.has_3d != 0;
        for (int k = 0; k < 3; k++) o.center_mm[size_t(k)] = q16(s.center_mm[k]);
        o.shade = {q16(s.shade[0]), q16(s.shade[1])};
        o.shade_noise = q16(s.shade_noise);
        o.shade_mean = q16(s.shade_mean);
        o.level_shift = {q16(s.level_shift[0]), q16(s.level_shift[1])};
        o.level_noise = q16(s.level_noise);
        o.fit_pred = q16(s.fit_pred_px);
        if (s.center_sigma[0] != INT32_MAX && s.center_sigma[1] != INT32_MAX) {
            const double su = q16(s.center_sigma[0]), sv = q16(s.center_sigma[1]);
            o.has_cov = true;
            o.center_cov = {su * su, std::ldexp(double(s.center_rho), -30) * su * sv, sv * sv};
        }
        o.flags = s.flags;
        o.polarity = s.polarity;
        if (i < ws.nfound) {
            o.blob_polarity = ws.found[i].polarity;
            o.blob_thr = ws.found[i].thr;
        }
        out.spheres.push_back(o);
    }
    return out;
}

// ---- double-precision reference -----------------------------------------

void poly_correct_d(const Poly &p, double ud, double vd, double &u, double &v)
{
    const double du = ud - p.u0, dv = vd - p.v0, au = std::fabs(du), av = std::fabs(dv);
    const double m[6] = {au * au, au * av, av * av, au, av, 1};
    double su = 0, sv = 0;
    for (size_t i = 0; i < 6; i++) {
        su += p.a[i] * m[i];
        sv += p.b[i] * m[i];
    }
    u = ud + (du >= 0 ? su : -su);
    v = vd + (dv >= 0 ? sv : -sv);
}

bool fit_ellipse_d(const std::vector<double> &px, const std::vector<double> &py, const std::vector<char> &use,
                   EllipseD &e, double &rms, std::vector<double> &resid)
{
    const size_t n = px.size();
    double mx = 0, my = 0;
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (use[i]) {
            mx += px[i];
            my += py[i];
            m++;
        }
    if (m < 5) return false;
    mx /= double(m);
    my /= double(m);
    double maxd = 0;
    for (size_t i = 0; i < n; i++)
        if (use[i]) maxd = std::max({maxd, std::fabs(px[i] - mx), std::fabs(py[i] - my)});
    if (maxd < 0.25) return false;
    const double S = std::exp2(std::ceil(std::log2(maxd)));
    Eigen::Matrix<double, 5, 5> M = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> b = Eigen::Matrix<double, 5, 1>::Zero();
    for (size_t i = 0; i < n; i++) {
        if (!use[i]) continue;
        const double x = (px[i] - mx) / S, y = (py[i] - my) / S;
        Eigen::Matrix<double, 5, 1> mo;
        mo << x * x, x * y, y * y, x, y;
        M += mo * mo.transpose();
        b += mo;
    }
    M /= double(m);
    b /= double(m);
    Eigen::LDLT<Eigen::Matrix<double, 5, 5>> ldl(M);
    if (ldl.info() != Eigen::Success || ldl.vectorD().minCoeff() <= 0) return false;
    const Eigen::Matrix<double, 5, 1> th = ldl.solve(b);
    const double A = th(0), B = th(1), C = th(2), D = th(3), E = th(4);
    const double den = 4 * A * C - B * B;
    if (den <= 0) return false;
    const double x0 = (B * E - 2 * C * D) / den, y0 = (B * D - 2 * A * E) / den;
    const double Fp = 1 - (D * x0 + E * y0) / 2;
    const double root = std::sqrt((A - C) * (A - C) / 4 + B * B / 4);
    const double lmin = (A + C) / 2 - root, lmax = (A + C) / 2 + root;
    if (Fp <= 0 || lmin <= 0) return false;
    e.cx = mx + x0 * S;
    e.cy = my + y0 * S;
    e.a = std::sqrt(Fp / lmin) * S;
    e.b = std::sqrt(Fp / lmax) * S;
    e.angle_deg = 0.5 * std::atan2(-B, C - A) * 180 / M_PI;
    if (e.angle_deg <= -90) e.angle_deg += 180;
    resid.assign(n, 0);
    double ss = 0;
    for (size_t i = 0; i < n; i++) {
        const double x = (px[i] - mx) / S, y = (py[i] - my) / S;
        const double qv = A * x * x + B * x * y + C * y * y + D * x + E * y - 1;
        const double gx = 2 * A * x + B * y + D, gy = B * x + 2 * C * y + E;
        const double g = std::hypot(gx, gy);
        resid[i] = g > 0 ? qv / g * S : 1e9;
        if (use[i]) ss += std::min(resid[i] * resid[i], 256.0 * 256.0);
    }
    rms = std::sqrt(ss / double(m));
    return true;
}

bool cone_fit_d(const std::vector<double> &xs, const std::vector<double> &ys, double &xc, double &yc,
                double &sin_alpha, std::array<double, 3> &dir)
{
    const size_t n = xs.size();
    if (n < 5) return false;
    std::vector<double> nn(n);
    double mx = 0, my = 0, mn = 0;
    for (size_t i = 0; i < n; i++) {
        nn[i] = std::sqrt(1 + xs[i] * xs[i] + ys[i] * ys[i]);
        mx += xs[i];
        my += ys[i];
        mn += nn[i];
    }
    mx /= double(n);
    my /= double(n);
    mn /= double(n);
    Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
    Eigen::Vector2d r = Eigen::Vector2d::Zero();
    for (size_t i = 0; i < n; i++) {
        Eigen::Vector2d d(xs[i] - mx, ys[i] - my);
        M += d * d.transpose();
        r += d * (nn[i] - mn);
    }
    const double det = M.determinant();
    if (!(det > M(0, 0) * M(1, 1) * 1e-6)) return false;
    const Eigen::Vector2d pq = M.inverse() * r;
    const double s = mn - pq(0) * mx - pq(1) * my;
    if (s <= 0) return false;
    // as the core (bc_cone_fit): no visible sphere's cone has a component of w = dir / cos(alpha) over 4
    if (std::fabs(pq(0)) >= 4 || std::fabs(pq(1)) >= 4 || s >= 4) return false;
    xc = pq(0) / s;
    yc = pq(1) / s;
    const double w2 = pq.squaredNorm() + s * s;
    if (w2 <= 1) return false;
    sin_alpha = std::sqrt((w2 - 1) / w2);
    const double wn = std::sqrt(w2);
    dir = {pq(0) / wn, pq(1) / wn, s / wn};
    return true;
}

bool center_cov_d(const std::vector<double> &x, const std::vector<double> &y, const std::vector<char> &use,
                  double cx, double cy, bool free_shape, double sigma, std::array<double, 3> &cov)
{
    const int np = free_shape ? 5 : 3;
    Eigen::Matrix<double, 5, 5> M = Eigen::Matrix<double, 5, 5>::Zero();
    size_t m = 0, meff = 0, prev = x.size();
    for (size_t i = 0; i < x.size(); i++) {
        if (!use[i]) continue;
        const double dx = x[i] - cx, dy = y[i] - cy, r = std::hypot(dx, dy);
        if (r < 1) continue;
        const double c = dx / r, s = dy / r;
        Eigen::Matrix<double, 5, 1> j;
        j << c, s, 1, c * c - s * s, 2 * c * s;
        M.topLeftCorner(np, np) += j.head(np) * j.head(np).transpose();
        m++;
        // the same pixel row (or column) as the point before: its pixels again
        const bool same = prev < x.size() && ((y[prev] == y[i] && y[i] == std::floor(y[i])) ||
                                              (x[prev] == x[i] && x[i] == std::floor(x[i])));
        if (!same) meff++;
        prev = i;
    }
    if (m < size_t(np) + 2 || meff < size_t(np) + 1) return false;
    const Eigen::MatrixXd Mn = M.topLeftCorner(np, np) / double(m);
    Eigen::LDLT<Eigen::MatrixXd> ldlt(Mn);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > Mn.diagonal().maxCoeff() * 0x1p-24))
        return false;
    const Eigen::MatrixXd inv = ldlt.solve(Eigen::MatrixXd::Identity(np, np));
    const double k = sigma * sigma / double(meff);
    cov = {k * inv(0, 0), k * inv(0, 1), k * inv(1, 1)};
    return true;
}

double cov_sigma_max(const std::array<double, 3> &c)
{
    const double h = (c[0] + c[2]) / 2, d = std::hypot((c[0] - c[2]) / 2, c[1]);
    return std::sqrt(std::max(0.0, h + d));
}

namespace
{
// The fit with rejection: up to `passes` fits, each followed by dropping the points over 3.5 robust sigmas
// (and 0.1 px) of the last fit's residual. Returns whether the last fit succeeded.
bool fit_with_rejection(const std::vector<double> &px, const std::vector<double> &py, std::vector<char> &use,
                        int passes, EllipseD &el, double &rms)
{
    const size_t n = px.size();
    std::vector<double> resid;
    bool ok = false;
    for (int iter = 0; iter < passes; iter++) {
        ok = fit_ellipse_d(px, py, use, el, rms, resid);
        if (!ok || iter == passes - 1) break;
        std::vector<double> ar;
        for (size_t i = 0; i < n; i++)
            if (use[i]) ar.push_back(std::fabs(resid[i]));
        if (ar.size() < 5) break;
        const double thr = std::max(3.5 * 1.4826 * median(ar, 0), 0.1);
        bool changed = false;
        for (size_t i = 0; i < n; i++)
            if (use[i] && std::fabs(resid[i]) > thr) {
                use[i] = 0;
                changed = true;
            }
        if (!changed) break;
    }
    return ok;
}

// Arc coverage as the core measures it: 360 degrees minus the largest empty gap of 5-degree bins around
// (acx, acy), over the points in use and those seen (weak edges over the sphere's own background, which
// are not fitted). kept: the points in use.
int arc_coverage_deg(const std::vector<double> &px, const std::vector<double> &py,
                     const std::vector<char> &use, const std::vector<char> &seen, double acx, double acy,
                     int &kept)
{
    kept = 0;
    bool bins[72] = {};
    for (size_t i = 0; i < px.size(); i++)
        if (use[i] || seen[i]) {
            kept += use[i];
            double ang = std::atan2(py[i] - acy, px[i] - acx) * 180 / M_PI;
            if (ang < 0) ang += 360;
            bins[size_t(std::min(71.0, std::floor(ang / 5)))] = true;
        }
    int run = 0, best = 0;
    for (int k = 0; k < 144; k++) {
        if (bins[k % 72])
            run = 0;
        else
            best = std::max(best, ++run);
    }
    return best >= 72 ? 0 : 5 * (72 - best);
}

// Stage 6 in double: the centre by the exact cone model (the outline points through the lens, the 3D centre
// when the radius is known), or the ellipse centre undistorted and corrected by the polynomial. False when
// the cone fit fails.
bool centre_d(const bc_params &params, const Params &dp, const std::vector<double> &px,
              const std::vector<double> &py, const std::vector<char> &use, const EllipseD &el,
              SphereOut &sphere)
{
    const Camera cam = dp.camera ? *dp.camera : Camera{};
    if (params.correction == BC_CORR_EXACT) {
        std::vector<double> xs, ys;
        for (size_t i = 0; i < px.size(); i++) {
            if (!use[i]) continue;
            double x, y;
            lens::unproject(cam, px[i], py[i], x, y);
            xs.push_back(x);
            ys.push_back(y);
        }
        double xc, yc, sa;
        std::array<double, 3> dir;
        if (!cone_fit_d(xs, ys, xc, yc, sa, dir)) return false;
        {
            // the core's sphere_aspect(): the ellipse's axis ratio within 1.25 x a sphere image's
            const double c2 = 1 / (1 + xc * xc + yc * yc), s2 = sa * sa;
            if (c2 - s2 > 0 && el.a * el.a * (c2 - s2) > 1.5625 * el.b * el.b * (1 - s2))
                sphere.flags |= BC_FLAG_MODEL_MISMATCH;
        }
        double xd, yd;
        lens::distort(cam, xc, yc, xd, yd);
        // the core's coaxial(): the inliers moved out by 32 m^2 px (at most 4) and the cone fitted again
        const double dl = std::min(32 * sphere.shade_mean * sphere.shade_mean, 4.0);
        if (sphere.shade_mean > 0 && dl >= 1.0 / 256) {
            double mx = 0, my = 0;
            for (size_t i = 0; i < xs.size(); i++) {
                mx += xs[i];
                my += ys[i];
            }
            mx /= double(xs.size());
            my /= double(ys.size());
            for (size_t i = 0; i < xs.size(); i++) {
                const double r = std::hypot(xs[i] - mx, ys[i] - my);
                if (r <= 0) continue;
                xs[i] += dl / cam.fx * (xs[i] - mx) / r;
                ys[i] += dl / cam.fy * (ys[i] - my) / r;
            }
            const double u0 = cam.fx * xd + cam.cx, v0 = cam.fy * yd + cam.cy;
            if (!cone_fit_d(xs, ys, xc, yc, sa, dir)) return false;
            lens::distort(cam, xc, yc, xd, yd);
            if (std::hypot(cam.fx * xd + cam.cx - u0, cam.fy * yd + cam.cy - v0) > 3277 / 65536.0)
                sphere.flags |= BC_FLAG_SHADED;
        }
        sphere.u = cam.fx * xd + cam.cx;
        sphere.v = cam.fy * yd + cam.cy;
        sphere.u_und = cam.fx * xc + cam.cx;
        sphere.v_und = cam.fy * yc + cam.cy;
        if (dp.radius_mm > 0) {
            const double dist = dp.radius_mm / sa;
            for (size_t k = 0; k < 3; k++) sphere.center_mm[k] = dist * dir[k];
            sphere.has_3d = true;
        }
        return true;
    }
    double uu = el.cx, vu = el.cy;
    if (dp.camera) {
        double x, y;
        lens::unproject(cam, el.cx, el.cy, x, y);
        uu = cam.fx * x + cam.cx;
        vu = cam.fy * y + cam.cy;
    }
    if (params.correction == BC_CORR_POLY && dp.poly) poly_correct_d(*dp.poly, uu, vu, uu, vu);
    sphere.u_und = uu;
    sphere.v_und = vu;
    if (dp.camera) {
        double xd, yd;
        lens::distort(cam, (uu - cam.cx) / cam.fx, (vu - cam.cy) / cam.fy, xd, yd);
        sphere.u = cam.fx * xd + cam.cx;
        sphere.v = cam.fy * yd + cam.cy;
    } else {
        sphere.u = uu;
        sphere.v = vu;
    }
    return true;
}

// The core's weak_seen: of the weak points (seen[] on entry), those whose outer plateau is within
// max(4 sigma, cmed / 8) of the fitted points' median and whose contrast is at least 3 sigma (sigma: the
// points' median dn x 268 / 256) stay seen.
static void weak_seen_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, double cmed,
                        std::vector<char> &seen)
{
    std::vector<double> lo, dn;
    for (size_t i = 0; i < pts.size(); i++) {
        if (use[i]) lo.push_back(pts[i].lout);
        if (use[i] || seen[i]) dn.push_back(pts[i].dn);
    }
    if (lo.empty()) {
        std::fill(seen.begin(), seen.end(), 0);
        return;
    }
    const double lmed = median(lo, 0), sig = median(dn, 0) * 268 / 256, tol = std::max(4 * sig, cmed / 8);
    for (size_t i = 0; i < pts.size(); i++)
        if (seen[i] && (std::fabs(pts[i].lout - lmed) > tol || pts[i].contrast < 3 * sig)) seen[i] = 0;
}

// Stages 4-5 in double, as the core's fit_outline: weak-edge rejection, fit,
// reject, refit, flags, correction. `s` holds the blob's flags.
SphereOut fit_outline_d(const bc_params &params, const Params &dp, const bc_blob_info &b,
                        const std::vector<EdgeD> &pts, int off, double scale8, int passes, int min_contrast,
                        SphereOut s)
{
    if (off) s.flags |= BC_FLAG_TRUNCATED;
    const size_t n = pts.size();
    size_t ncand = 0;
    for (size_t i = 0; i < n; i++) ncand += pts[i].inlier;
    if (ncand < 5) {
        s.flags |= BC_FLAG_FEW_POINTS | BC_FLAG_NO_CENTER;
        return s;
    }
    std::vector<double> gr, ct, px(n), py(n);
    std::vector<char> use(n, 0);
    size_t sat = 0;
    for (size_t i = 0; i < n; i++) {
        px[i] = pts[i].x;
        py[i] = pts[i].y;
        if (!pts[i].inlier) continue;
        use[i] = 1;
        gr.push_back(pts[i].grad);
        ct.push_back(pts[i].contrast);
        sat += pts[i].sat;
    }
    const double gmed = median(gr, 0);
    std::vector<char> seen(n, 0);
    for (size_t i = 0; i < n; i++)
        if (use[i] && pts[i].grad * 5 < gmed * 2) {
            use[i] = 0;
            seen[i] = 1;
        }
    const double cmed = std::max(0.0, median(ct, 0));
    weak_seen_d(pts, use, cmed, seen);
    s.contrast = int(cmed * scale8);
    if (s.contrast < min_contrast) s.flags |= BC_FLAG_LOW_CONTRAST;
    if (sat * 4 > ncand) s.flags |= BC_FLAG_SATURATED;
    EllipseD el{};
    double rms = 0;
    const bool ok = fit_with_rejection(px, py, use, passes, el, rms);
    int kept = 0;
    s.arc_deg = arc_coverage_deg(px, py, use, seen, ok ? el.cx : q16(b.cx), ok ? el.cy : q16(b.cy), kept);
    s.edge_points = kept;
    for (size_t i = 0; i < n; i++)
        if (use[i]) s.edge.push_back({px[i], py[i]});
    if (kept < 16) s.flags |= BC_FLAG_FEW_POINTS;
    if (s.arc_deg < 300) s.flags |= BC_FLAG_PARTIAL_ARC;
    if (!ok) {
        s.flags |= BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT;
        return s;
    }
    s.ecx = el.cx;
    s.ecy = el.cy;
    s.ea = el.a;
    s.eb = el.b;
    s.eangle = el.angle_deg;
    s.fit_rms = rms;
    if (rms > 0.25) s.flags |= BC_FLAG_POOR_FIT;
    shading_d(pts, use, s);
    levels_d(pts, use, s.ecx, s.ecy, s);
    self_check_d(pts, use, s);
    if (!centre_d(params, dp, px, py, use, el, s)) {
        s.flags |= BC_FLAG_NO_CENTER;
        s.u = s.u_und = el.cx;
        s.v = s.v_und = el.cy;
        return s;
    }
    // the core's center_sigma: the larger of the residual (to kept - 5 degrees of freedom) and the noise's
    // prediction, through the ellipse's model (none, poly) or the cone's (exact)
    const double sig = std::hypot(
        std::max(kept > 5 ? std::min(rms, 256.0) * std::sqrt(double(kept) / double(kept - 5)) : 256.0,
                 s.fit_pred),
        655 / 65536.0); // the locator's own 0.01 px (LOCATOR_Q16 in bc_sphere.c)
    s.has_cov = center_cov_d(px, py, use, el.cx, el.cy, params.correction != BC_CORR_EXACT,
                             std::min(sig, 256.0), s.center_cov);
    // a lit outline is trusted with a 1 sigma within 0.01 px only (LIT_MEAN_Q16, LIT_SIGMA_Q16)
    // the larger of the 1 sigma along u and v (the core's test: per axis); none known: above any bound
    const double axis_sigma = s.has_cov ? std::sqrt(std::max(s.center_cov[0], s.center_cov[2])) : HUGE_VAL;
    if (s.shade_mean >= 3277 / 65536.0 && axis_sigma > 655 / 65536.0) s.flags |= BC_FLAG_SHADED;
    if (axis_sigma > BC_TRUST_SIGMA_Q16 / 65536.0) s.flags |= BC_FLAG_IMPRECISE;
    return s;
}

// Edge points of nr rays whose windows `setup(k, ray)` sets up (bc_ray_setup or
// bc_ray_setup_out); rays that leave the frame are counted in off.
template <class Setup>
std::vector<EdgeD> collect_d(const Image &img, bc_workspace &ws, int pol, uint32_t nr, int &off, Setup setup)
{
    std::vector<EdgeD> pts;
    bc_ray_dirs(&ws, nr);
    for (uint32_t k = 0; k < nr; k++) {
        bc_ray r;
        const int e = setup(k, r);
        if (e == BC_ERR_BOUNDS) {
            off++;
            continue;
        }
        if (e) continue;
        EdgeD ed;
        if (ray_edge_d(img, r, pol, ed)) pts.push_back(ed);
    }
    return pts;
}

std::vector<EdgeD> collect_inward_d(const Image &img, const bc_frame &frame, bc_workspace &ws,
                                    const bc_blob_info &b, int &off)
{
    return collect_d(img, ws, BC_POL_OF(b.polarity) ? BC_POL_OF(b.polarity) : ws.polarity, b.nrays, off,
                     [&](uint32_t k, bc_ray &r) { return bc_ray_setup(&frame, &ws, &b, k, &r); });
}

// The core's gate_disc: every point taken again, then those outside [0.7, 1.4] x the median
// distance from (cx, cy) or below 3/4 of the median contrast left out.
void gate_disc_d(std::vector<EdgeD> &pts, double cx, double cy)
{
    if (pts.empty()) return;
    std::vector<double> r2, ct;
    for (auto &e : pts) {
        // the core's Q4 offsets, so that both gates see the same distances
        const double dx = std::trunc((e.x - cx) * 16) / 16, dy = std::trunc((e.y - cy) * 16) / 16;
        r2.push_back(dx * dx + dy * dy);
        ct.push_back(e.contrast);
        e.inlier = true;
    }
    const std::vector<double> r2s = r2;
    const double med = median(r2, 0), mc = median(ct, 0);
    for (size_t i = 0; i < pts.size(); i++)
        if (r2s[i] < 0.49 * med || r2s[i] > 1.96 * med || pts[i].contrast * 4 < mc * 3) pts[i].inlier = false;
}

// The core's duplicate guard (bc_detect_spheres): an occluded disc within 2 px
// of another measured sphere is marked merged.
void mark_duplicates(FrameOut &out)
{
    auto &v = out.spheres;
    for (size_t i = 0; i < v.size(); i++) {
        if (!(v[i].flags & BC_FLAG_OCCLUDED)) continue;
        for (size_t j = 0; j < v.size(); j++) {
            if (j == i || (v[j].flags & BC_FLAG_NO_CENTER)) continue;
            if (std::hypot(v[i].ecx - v[j].ecx, v[i].ecy - v[j].ecy) < 2.0 &&
                (!(v[j].flags & BC_FLAG_OCCLUDED) || j < i))
                v[i].flags |= BC_FLAG_MERGED;
        }
    }
    // the core's side-by-side rule: outlines within BC_NEAR_PX of each other, both merged
    for (size_t i = 0; i < v.size(); i++)
        for (size_t j = i + 1; j < v.size(); j++) {
            if ((v[i].flags | v[j].flags) & BC_FLAG_NO_CENTER) continue;
            const double d = std::hypot(v[i].ecx - v[j].ecx, v[i].ecy - v[j].ecy);
            if (d < 2.0 || d < std::max(v[i].ea, v[j].ea) || d >= v[i].ea + v[j].ea + BC_NEAR_PX) continue;
            // the core's outlines_near: no gap between their extents along the line joining the centres
            const double ux = (v[j].ecx - v[i].ecx) / d, uy = (v[j].ecy - v[i].ecy) / d;
            auto extent = [&](const SphereOut &e) {
                const double c = std::cos(e.eangle * M_PI / 180), s = std::sin(e.eangle * M_PI / 180);
                return std::hypot(e.ea * (ux * c + uy * s), e.eb * (uy * c - ux * s));
            };
            if (d >= extent(v[i]) + extent(v[j]) + BC_NEAR_PX) continue;
            v[i].flags |= BC_FLAG_MERGED;
            v[j].flags |= BC_FLAG_MERGED;
        }
}

int popcount(uint32_t v)
{
    int c = 0;
    for (; v; v &= v - 1) c++;
    return c;
}
} // namespace

// The core's per-frame job in double (stages 1-5 of bc_detect_spheres, docs/architecture.md) on the
// core's own threshold and blobs. Over 80 lines on purpose: the stages in the core's order, so that the
// differential tests compare them stage by stage.
FrameOut detect_float(const Image &img, const bc_params &params, const Params &dp, bc_workspace &ws)
{
    FrameOut out;
    bc_frame f = img.frame();
    int err = bc_find_blobs(&f, &params, &ws);
    if (err) throw std::runtime_error(std::string("core: ") + bc_strerror(err));
    // The frame's summary as detect_fixed copies it from bc_result, here from the workspace that
    // bc_find_blobs fills: the float engine runs stages 1-2 of the core but not bc_detect_spheres.
    out.threshold = ws.threshold;
    out.polarity = ws.polarity;
    out.other_polarity = ws.other != 0;
    out.blobs = ws.nblobs;
    out.too_small = ws.nsmall;
    out.too_large = ws.nlarge;
    out.dropped = ws.ndropped;
    out.flat = ws.flat != 0;
    out.label_overflow = ws.label_overflow != 0;
    out.noise_dn = ws.noise_q8 / 256.0;
    out.min_contrast = int(bc_min_contrast(&params, &ws));
    const double scale8 = std::ldexp(1.0, -(int(img.bits) - 8));
    uint32_t disc_tries = 0; // the core's per-frame bound (BC_MAX_DISC_TRIES)
    for (uint32_t bi = 0; bi < ws.nfound; bi++) {
        const bc_blob_info &b = ws.found[bi];
        SphereOut s0;
        s0.flags = b.flags;
        s0.polarity = BC_POL_OF(b.polarity) ? BC_POL_OF(b.polarity) : ws.polarity;
        s0.rays = b.nrays;
        s0.blob_polarity = b.polarity;
        s0.blob_thr = b.thr;
        s0.u = s0.u_und = s0.ecx = q16(b.cx);
        s0.v = s0.v_und = s0.ecy = q16(b.cy);
        int off = 0;
        SphereOut s = fit_outline_d(params, dp, b, collect_inward_d(img, f, ws, b, off), off, scale8,
                                    int(BC_FIT_PASSES), out.min_contrast, s0);
        // the core's decision (bc_hollow_is_one) on this outline: merged for its area alone, the outline one
        // clean, whole ellipse holding the blob's area, the hole not the background: one sphere
        bc_sphere hs{};
        hs.flags = s.flags;
        hs.contrast = uint16_t(std::clamp(s.contrast, 0, 65535));
        hs.ellipse.cx = bc_q16_t(std::llround(s.ecx * 65536));
        hs.ellipse.cy = bc_q16_t(std::llround(s.ecy * 65536));
        hs.ellipse.a = bc_q16_t(std::llround(std::min(s.ea, 30000.0) * 65536));
        hs.ellipse.b = bc_q16_t(std::llround(std::min(s.eb, 30000.0) * 65536));
        if (bc_hollow_is_one(&f, &b, &hs)) {
            s.flags &= ~uint32_t(BC_FLAG_MERGED);
            out.spheres.push_back(s);
            continue;
        }
        // the core's measure_disc, same gates
        bc_disc d;
        const bool try_disc =
            ((b.flags & BC_FLAG_MERGED) || (s.flags & BC_FLAGS_TRY_DISC)) && disc_tries < BC_MAX_DISC_TRIES;
        if (try_disc) disc_tries++;
        if (try_disc && bc_disc_seed(&f, &ws, &b, &d) == BC_OK && d.r_px >= BC_MIN_RADIUS_PX &&
            d.second_q8 < 154) {
            const uint32_t nr = std::clamp<uint32_t>(uint32_t(d.r_px) * 25u / 4u, 32u, BC_MAX_EDGE_POINTS);
            SphereOut t0 = s0;
            t0.flags = b.flags & ~uint32_t(BC_FLAG_MERGED | BC_FLAG_TRUNCATED);
            t0.rays = int(nr);
            int toff = 0;
            std::vector<EdgeD> pts =
                collect_d(img, ws, BC_POL_OF(d.polarity), nr, toff,
                          [&](uint32_t k, bc_ray &r) { return bc_ray_setup_out(&f, &ws, &d, k, nr, &r); });
            gate_disc_d(pts, q16(d.cx), q16(d.cy));
            SphereOut t = fit_outline_d(params, dp, b, pts, toff, scale8, int(BC_FIT_PASSES_DISC),
                                        out.min_contrast, t0);
            if (!(t.flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS))) {
                // the core's second gate, about the fitted centre (its Q16 value)
                gate_disc_d(pts, q16(int64_t(std::llround(t.ecx * 65536))),
                            q16(int64_t(std::llround(t.ecy * 65536))));
                t = fit_outline_d(params, dp, b, pts, toff, scale8, int(BC_FIT_PASSES_DISC), out.min_contrast,
                                  t0);
            }
            const double lo = std::floor(d.r_px * 7 / 10.0) - 2.0 * d.cell,
                         hi = std::floor(d.r_px * 14 / 10.0) + 2.0 * d.cell;
            // the core's: rays that left the frame ran along a stem when the outline is whole in the frame
            if ((t.flags & BC_FLAG_TRUNCATED) && t.ecx - t.ea >= 0 && t.ecy - t.ea >= 0 &&
                t.ecx + t.ea <= double(img.width) - 1 && t.ecy + t.ea <= double(img.height) - 1)
                t.flags &= ~uint32_t(BC_FLAG_TRUNCATED);
            if (!(t.flags & (BC_FLAG_NO_CENTER | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS)) && t.ea >= lo &&
                t.ea <= hi &&
                ((b.flags & BC_FLAG_MERGED) || popcount(t.flags) < popcount(s.flags & ~BC_FLAGS_INFO))) {
                t.flags |= BC_FLAG_OCCLUDED;
                s = t;
            }
        }
        out.spheres.push_back(s);
    }
    mark_duplicates(out);
    return out;
}

} // namespace ballcal
