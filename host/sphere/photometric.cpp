#include "sphere/photometric.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Dense>

#include "common/lens.h"
#include "common/linalg.h"
#include "sphere/photometric_model.h"

namespace ballcal
{

// The lighting model's error as a share of the correction it makes: a fit can explain the pixels to their
// noise and still be a model away from the truth (three lamps at finite distance are not one directional
// light: 0.05-0.10 px off at a stated 0.008-0.014 on the randomized bench, 0.35-0.65 of the move). 0.15 of
// the move brings the refined centres beyond 3 sigma from 3.8 % to 2.0 % there (1.3 -> 0.0 % and 5.7 -> 3.6 %
// on its even and odd seeds), trusted-but-wrong 9 -> 3.
constexpr double kModelShare = 0.15;
// and a floor under it: the model against POV-Ray's renders of flat and backlit discs, where the fit moves
// the centre little and states 0.002-0.004 px, is 0.006-0.013 px off (four such on the randomized bench
// beyond 3 sigma); 0.004 px is the refinement's RMS on the bench sets (docs/accuracy.md).
constexpr double kModelFloorPx = 0.004;

namespace photo
{

constexpr double kBand = 5.0;     // half-width of the band around the outline, px
constexpr int kSectors = 36;      // 10-degree sectors for dropping occluded parts
constexpr double kBgScale = 0.01; // background plane coordinates: 100 px units

Eigen::Vector3d ray_of(const Camera &cam, double u, double v)
{
    double x, y;
    lens::unproject(cam, u, v, x, y);
    return Eigen::Vector3d(x, y, 1.0).normalized();
}

double angle(const Eigen::Vector3d &a, const Eigen::Vector3d &b)
{
    return std::atan2(a.cross(b).norm(), a.dot(b));
}

// The sphere's frame for the fit: the core's centre direction w0, the cone's half-angle from the fitted
// ellipse's outline (36 points), and two axes e1, e2 across w0. False when the start is unusable.
bool start_cone(const Camera &cam, const SphereOut &sphere, Start &st)
{
    st.w0 =
        Eigen::Vector3d((sphere.u_und - cam.cx) / cam.fx, (sphere.v_und - cam.cy) / cam.fy, 1.0).normalized();
    const double ca = std::cos(sphere.eangle * M_PI / 180), sa = std::sin(sphere.eangle * M_PI / 180);
    for (int i = 0; i < 36; i++) {
        const double t = 2 * M_PI * i / 36, ex = sphere.ea * std::cos(t), ey = sphere.eb * std::sin(t);
        st.alpha0 +=
            angle(ray_of(cam, sphere.ecx + ca * ex - sa * ey, sphere.ecy + sa * ex + ca * ey), st.w0) / 36;
    }
    if (!(st.alpha0 > 0) || st.alpha0 > 1.2) return false;
    st.e1 = st.w0.unitOrthogonal();
    st.e2 = st.w0.cross(st.e1);
    return true;
}

// The pixel's distance outside the fitted ellipse, px (negative inside): the normalised radius's excess
// times the mean semi-axis. Cheap, for choosing pixels before their rays are computed.
double ellipse_excess(const SphereOut &sphere, double x, double y)
{
    const double ca = std::cos(sphere.eangle * M_PI / 180), sa = std::sin(sphere.eangle * M_PI / 180);
    const double dx = x - sphere.ecx, dy = y - sphere.ecy, xr = ca * dx + sa * dy, yr = -sa * dx + ca * dy;
    return (std::hypot(xr / sphere.ea, yr / std::max(sphere.eb, 1e-9)) - 1) * 0.5 * (sphere.ea + sphere.eb);
}

// The band: pixels within kBand px of the starting outline (the angular depth from the cone, k from the
// rays of the neighbouring pixels).
std::vector<BandPixel> collect_band(const Image &img, const Camera &cam, const SphereOut &sphere,
                                    const Start &st)
{
    std::vector<BandPixel> band;
    const Eigen::Vector3d &w0 = st.w0;
    const double alpha0 = st.alpha0;
    const int x0 = std::max(1, int(std::floor(sphere.ecx - sphere.ea - kBand - 2))),
              x1 = std::min(int(img.width) - 2, int(std::ceil(sphere.ecx + sphere.ea + kBand + 2)));
    const int y0 = std::max(1, int(std::floor(sphere.ecy - sphere.ea - kBand - 2))),
              y1 = std::min(int(img.height) - 2, int(std::ceil(sphere.ecy + sphere.ea + kBand + 2)));
    if (x1 < x0 || y1 < y0) return band;
    // the angle from w0 of every pixel of the box and one more around it, near the outline only
    const int bw = x1 - x0 + 3, bh = y1 - y0 + 3;
    std::vector<double> th(size_t(bw) * size_t(bh), -1.0);
    std::vector<Eigen::Vector3d> ray(th.size());
    const auto at = [&](int x, int y) { return size_t(y - y0 + 1) * size_t(bw) + size_t(x - x0 + 1); };
    for (int y = y0 - 1; y <= y1 + 1; y++)
        for (int x = x0 - 1; x <= x1 + 1; x++) {
            if (std::fabs(ellipse_excess(sphere, x, y)) > kBand + 3) continue;
            ray[at(x, y)] = ray_of(cam, x, y);
            th[at(x, y)] = angle(ray[at(x, y)], w0);
        }
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            const double t = th[at(x, y)], l = th[at(x - 1, y)], r = th[at(x + 1, y)], d = th[at(x, y - 1)],
                         u = th[at(x, y + 1)];
            if (t < 0 || l < 0 || r < 0 || d < 0 || u < 0) continue;
            const double gn = 0.5 * std::hypot(r - l, u - d);
            if (!(gn > 0)) continue;
            const double k = 1.0 / gn, d0 = (alpha0 - t) * k;
            if (std::fabs(d0) > kBand) continue;
            double a = std::atan2(y - sphere.ecy, x - sphere.ecx);
            if (a < 0) a += 2 * M_PI;
            band.push_back({ray[at(x, y)], x, y, k, (x - sphere.ecx) * kBgScale, (y - sphere.ecy) * kBgScale,
                            double(img.at(uint32_t(x), uint32_t(y))), d0,
                            std::min(kSectors - 1, int(a / (2 * M_PI) * kSectors))});
        }
    return band;
}

// What a pixel near sphere s is: its ground, or part of another object. A pixel on the sphere's own side of
// its threshold (a hole's own, else the frame's or the other polarity's, never the dim ones: the sphere's
// blur skirt stands above those a few px out) is another object: a neighbour, a stem. One on the opposite
// side is one too, unless most of the band's outside is: then the sphere stands on it (a dark sphere on a
// lit panel, a hole in a card), and it is the ground.
struct Ground {
    const bc_workspace &ws;
    int pol;      // the blob's (bc_blob_info.polarity)
    uint32_t thr; // a hole's own threshold
    bool opposite_is_ground = false;
    bool own(uint32_t v, int x, int y) const
    {
        if (uint32_t(pol) & BC_POL_HOLE) return bc_is_fg_blob(&ws, v, x, y, pol, thr);
        return bc_is_fg_pol(&ws, v, x, y, int(BC_POL_OF(uint32_t(pol))));
    }
    bool opposite(uint32_t v, int x, int y) const
    {
        return bc_is_fg_pol(&ws, v, x, y, BC_POL_OTHER(int(BC_POL_OF(uint32_t(pol)))));
    }
    bool off(uint32_t v, int x, int y) const
    {
        return own(v, x, y) || (!opposite_is_ground && opposite(v, x, y));
    }
};

Ground ground_of(const bc_workspace &ws, const SphereOut &sphere, const std::vector<BandPixel> &band)
{
    Ground g{ws, sphere.blob_polarity ? sphere.blob_polarity : sphere.polarity, sphere.blob_thr};
    size_t out = 0, opp = 0;
    for (const auto &b : band)
        if (b.delta0 < -2.0) {
            out++;
            opp += g.opposite(uint32_t(b.val), b.px, b.py) ? 1u : 0u;
        }
    g.opposite_is_ground = out > 0 && 2 * opp > out;
    return g;
}

// The background's noise, DN, where no object is: the differences of horizontally and vertically
// neighbouring pixels in an annulus 6-14 px outside the outline, both of the pair outside every blob
// (the workspace's foreground test), robustly (their RMS within 3.5 sigmas of the median, from the MAD,
// over sqrt 2: a gradient or vignetting cancels, an unthresholded object's edges are outliers). Never the
// band being fitted. Widened to 40 px when the annulus has fewer than 60 pairs; false when even that has too
// few.
bool background_noise(const Image &img, const Ground &gr, const SphereOut &sphere, double &noise)
{
    for (double outer : {14.0, 40.0}) {
        std::vector<double> d;
        const double inner = kBand + 1;
        const int x0 = std::max(0, int(std::floor(sphere.ecx - sphere.ea - outer - 1))),
                  x1 = std::min(int(img.width) - 2, int(std::ceil(sphere.ecx + sphere.ea + outer + 1)));
        const int y0 = std::max(0, int(std::floor(sphere.ecy - sphere.ea - outer - 1))),
                  y1 = std::min(int(img.height) - 2, int(std::ceil(sphere.ecy + sphere.ea + outer + 1)));
        for (int y = y0; y <= y1; y++)
            for (int x = x0; x <= x1; x++) {
                const double ex = ellipse_excess(sphere, x, y);
                if (ex < inner || ex > outer) continue;
                const uint32_t v = img.at(uint32_t(x), uint32_t(y));
                if (gr.off(v, x, y)) continue;
                const uint32_t r = img.at(uint32_t(x + 1), uint32_t(y)),
                               b = img.at(uint32_t(x), uint32_t(y + 1));
                if (!gr.off(r, x + 1, y)) d.push_back(double(r) - double(v));
                if (!gr.off(b, x, y + 1)) d.push_back(double(b) - double(v));
            }
        if (d.size() < 60) continue;
        // the MAD of whole-DN differences is itself whole: it starts a clipped RMS (3.5 sigmas) instead
        const double m = median(d, 0);
        std::vector<double> a(d.size());
        for (size_t i = 0; i < d.size(); i++) a[i] = std::fabs(d[i] - m);
        double sd = std::max(1.4826 * median(a, 0), 0.5);
        for (int it = 0; it < 3; it++) {
            double ss = 0;
            size_t n = 0;
            for (double x : a)
                if (x <= 3.5 * sd) {
                    ss += x * x;
                    n++;
                }
            sd = std::sqrt(ss / double(std::max<size_t>(n, 1)) / 0.9977); // a normal clipped at 3.5 sigma
        }
        noise = sd / M_SQRT2;
        return true;
    }
    return false;
}

// Sectors where the outside of the outline is foreground (a stem, a rod, a neighbour) are not the sphere's
// edge: dropped (use[i] = 0), with one sector on either side. Returns the sectors dropped.
int drop_occluded_sectors(const std::vector<BandPixel> &band, const Ground &gr, std::vector<char> &use)
{
    std::vector<char> occ(kSectors, 0);
    for (const auto &b : band) {
        const bool fg = gr.off(uint32_t(b.val), b.px, b.py);
        if (b.delta0 < -2.0 && fg) occ[size_t(b.sector)] = 1;
    }
    std::vector<char> drop(kSectors, 0);
    for (int k = 0; k < kSectors; k++)
        if (occ[size_t(k)])
            for (int d = -1; d <= 1; d++) drop[size_t((k + d + kSectors) % kSectors)] = 1;
    for (size_t i = 0; i < band.size(); i++)
        if (drop[size_t(band[i].sector)]) use[i] = 0;
    int n = 0;
    for (int k = 0; k < kSectors; k++) n += drop[size_t(k)];
    return n;
}

// The starting background plane (from the pixels over 2.5 px outside, robustly: least squares, then again
// without the pixels beyond 3 noise sigmas, a dim stem below the threshold or a neighbour's halo) and
// shading (from the pixels over 2.5 px inside: a Lambertian light and ambient, or the median when too
// few). False when the outside has too few pixels.
bool start_levels(const std::vector<BandPixel> &band, const std::vector<char> &use, const Start &st,
                  double noise_dn, Vec &p)
{
    std::vector<const BandPixel *> outp, inp;
    for (size_t i = 0; i < band.size(); i++)
        if (use[i]) (band[i].delta0 < -2.5 ? outp : inp).push_back(&band[i]);
    if (outp.size() < 10) return false;
    std::vector<char> keep(outp.size(), 1);
    Eigen::Vector3d b(0, 0, 0);
    for (int it = 0; it < 3; it++) {
        const long m = long(std::count(keep.begin(), keep.end(), 1));
        if (m < 10) return false;
        Eigen::MatrixXd A(m, 3);
        Eigen::VectorXd r(m);
        long row = 0;
        for (size_t i = 0; i < outp.size(); i++)
            if (keep[i]) {
                A.row(row) << 1.0, outp[i]->x, outp[i]->y;
                r[row++] = outp[i]->val;
            }
        b = linalg::least_squares(A, r);
        for (size_t i = 0; i < outp.size(); i++)
            keep[i] = std::fabs(outp[i]->val - (b[0] + b[1] * outp[i]->x + b[2] * outp[i]->y)) <=
                      std::max(3.0 * noise_dn, 1.0);
    }
    for (int i = 0; i < 3; i++) p[B0 + i] = b[i];
    std::vector<const BandPixel *> deep;
    for (size_t i = 0; i < band.size(); i++)
        if (use[i] && band[i].delta0 > 2.5) deep.push_back(&band[i]);
    if (deep.size() >= 8) {
        const double D = 1.0 / std::sin(st.alpha0);
        Eigen::MatrixXd M(deep.size(), 4);
        Eigen::VectorXd v(deep.size());
        for (size_t i = 0; i < deep.size(); i++) {
            const Eigen::Vector3d &u = deep[i]->u;
            const double c = u.dot(st.w0), lam = D * c - std::sqrt(std::max(0.0, 1 - D * D * (1 - c * c)));
            const Eigen::Vector3d n = lam * u - D * st.w0;
            M.row(long(i)) << n[0], n[1], n[2], 1.0;
            v[long(i)] = deep[i]->val;
        }
        const Eigen::Vector4d l = linalg::least_squares(M, v);
        for (int i = 0; i < 4; i++) p[L0 + i] = l[i];
    } else {
        p[AMB] = median(
            [&] {
                std::vector<double> vv;
                for (const auto *q : inp) vv.push_back(q->val);
                return vv;
            }(),
            0);
    }
    return true;
}

double huber_cost(double r, double h)
{
    const double a = std::fabs(r);
    return a <= h ? 0.5 * r * r : h * (a - 0.5 * h);
}

// (J^T J)^-1 over the parameters the fit has: all of them, or (unlit: a sphere with no light on its visible
// side, backlit, fitted with the light held at 0, whose rows are then 0) all but the light's, whose rows and
// columns of the inverse are 0. False when they are not determined.
bool invert_identified(const Mat &JtJ, bool unlit, bool quad, Mat &inv)
{
    if (!unlit && quad) {
        const Eigen::LDLT<Mat> ldl(JtJ);
        if (ldl.info() != Eigen::Success || !(ldl.vectorD().minCoeff() > 0)) return false;
        inv = ldl.solve(Mat::Identity());
        return true;
    }
    std::vector<int> keep;
    for (int i = 0; i < kParams; i++)
        if (!((unlit && i >= L0 && i <= L2) || ((unlit || !quad) && i >= Q0))) keep.push_back(i);
    const int m = int(keep.size());
    Eigen::MatrixXd sub(m, m);
    for (int a = 0; a < m; a++)
        for (int b = 0; b < m; b++) sub(a, b) = JtJ(keep[size_t(a)], keep[size_t(b)]);
    const Eigen::LDLT<Eigen::MatrixXd> l2(sub);
    if (l2.info() != Eigen::Success || !(l2.vectorD().minCoeff() > 0)) return false;
    const Eigen::MatrixXd si = l2.solve(Eigen::MatrixXd::Identity(m, m));
    inv.setZero();
    for (int a = 0; a < m; a++)
        for (int b = 0; b < m; b++) inv(keep[size_t(a)], keep[size_t(b)]) = si(a, b);
    return true;
}

// The fit of the band's pixels in use: Levenberg-Marquardt on the 11 parameters with the model's
// analytic derivatives, a Huber loss at 2.5 noise sigmas (iteratively reweighted), sigma within
// [0.2, 4] px and alpha within [0.5, 1.5] x its start. Then each 10-degree sector's residual sum of
// squares into sec_ss / sec_n, the totals into out, and (J^T J)^-1 into cov. False when the solve fails.
bool solve_band(const std::vector<BandPixel> &band, const std::vector<char> &use, const Start &st, bool unlit,
                Vec &p, PhotoFit &out, std::vector<double> &sec_ss, std::vector<int> &sec_n, Mat &jtj_inv,
                Mat &sandwich)
{
    const double h = std::max(1.0, 2.5 * out.noise_dn);
    const double alo = 0.5 * st.alpha0, ahi = std::min(1.5 * st.alpha0, 1.5);
    const auto clamp_p = [&](Vec &q) {
        q[SIGMA] = std::clamp(q[SIGMA], 0.2, 4.0);
        q[ALPHA] = std::clamp(q[ALPHA], alo, ahi);
        if (unlit) q[L0] = q[L1] = q[L2] = 0; // no lit term: its derivatives are 0, the rows drop out
        if (unlit || !st.quad)
            for (int m = 0; m < kQuad; m++) q[Q0 + m] = 0;
    };
    const auto cost_of = [&](const Vec &q) {
        const Geometry g = geometry(st, q);
        double c = 0;
        for (size_t i = 0; i < band.size(); i++)
            if (use[i]) c += huber_cost(model(band[i], g, q, nullptr) - band[i].val, h);
        return c;
    };
    double J[kParams];
    const auto normal_eq = [&](const Vec &q, Mat &H, Vec &gvec) {
        const Geometry g = geometry(st, q);
        H.setZero();
        gvec.setZero();
        double c = 0;
        for (size_t i = 0; i < band.size(); i++) {
            if (!use[i]) continue;
            const double r = model(band[i], g, q, J) - band[i].val;
            const double a = std::fabs(r), wt = a <= h ? 1.0 : h / a;
            c += huber_cost(r, h);
            const Eigen::Map<const Vec> j(J);
            H.selfadjointView<Eigen::Lower>().rankUpdate(j, wt);
            gvec += wt * r * j;
        }
        H = H.selfadjointView<Eigen::Lower>();
        return c;
    };
    clamp_p(p);
    Mat H;
    Vec gv;
    double cost = normal_eq(p, H, gv), mu = 1e-4;
    if (!std::isfinite(cost)) return false;
    bool converged = false;
    int it = 0;
    for (; it < 50 && !converged; it++) {
        bool accepted = false;
        for (int tries = 0; tries < 12 && !accepted; tries++) {
            Mat A = H;
            for (int i = 0; i < kParams; i++) A(i, i) += mu * std::max(H(i, i), 1e-12);
            if (!st.quad) // the order-2 terms held at 0: their rows and columns are 0, decoupled exactly
                for (int i = Q0; i < kParams; i++) A(i, i) = 1;
            const Eigen::LDLT<Mat> ldl(A);
            if (ldl.info() != Eigen::Success) {
                mu *= 10;
                continue;
            }
            Vec q = p - ldl.solve(gv);
            clamp_p(q);
            const double c = cost_of(q);
            if (std::isfinite(c) && c <= cost) {
                // converged: the centre and the outline move by under 1e-4 px, or the cost by 1e-8 of itself
                const double k = band[0].k, px_step = std::hypot(q[G0] - p[G0], q[G1] - p[G1]) * k,
                             a_step = std::fabs(q[ALPHA] - p[ALPHA]) * k;
                converged = cost - c <= 1e-8 * cost || (px_step < 1e-4 && a_step < 1e-4);
                p = q;
                mu = std::max(mu * 0.2, 1e-9);
                accepted = true;
            } else
                mu *= 10;
        }
        if (!accepted) break; // no step lowers the cost: at the minimum to the model's precision
        cost = normal_eq(p, H, gv);
    }
    out.iterations += it;
    if (!std::isfinite(cost)) return false;
    // the final statistics, unweighted
    const Geometry g = geometry(st, p);
    sec_ss.assign(kSectors, 0.0);
    sec_n.assign(kSectors, 0);
    double ss = 0;
    int n = 0;
    Mat JtJ = Mat::Zero();
    std::vector<Vec> score(kSectors, Vec::Zero());
    for (size_t i = 0; i < band.size(); i++) {
        if (!use[i]) continue;
        const double r = model(band[i], g, p, J) - band[i].val;
        JtJ.selfadjointView<Eigen::Lower>().rankUpdate(Eigen::Map<const Vec>(J), 1.0);
        score[size_t(band[i].sector)] += r * Eigen::Map<const Vec>(J);
        sec_ss[size_t(band[i].sector)] += r * r;
        sec_n[size_t(band[i].sector)]++;
        ss += r * r;
        n++;
    }
    JtJ = JtJ.selfadjointView<Eigen::Lower>();
    if (!invert_identified(JtJ, unlit, st.quad, jtj_inv)) return false;
    Mat M = Mat::Zero();
    for (const Vec &v : score) M += v * v.transpose();
    sandwich = jtj_inv * M * jtj_inv;
    out.rms_dn = std::sqrt(ss / std::max(1, n));
    out.pixels = n;
    out.arc_deg = 0;
    for (int k = 0; k < kSectors; k++) out.arc_deg += sec_n[size_t(k)] > 0 ? 360 / kSectors : 0;
    return std::isfinite(out.rms_dn);
}

// Sectors whose residual rms is over 3 times the median sector's (and 3 noise sigmas) are dropped from use.
// Returns how many.
int drop_bad_sectors(const std::vector<BandPixel> &band, const std::vector<double> &sec_ss,
                     const std::vector<int> &sec_n, double noise_dn, std::vector<char> &use)
{
    std::vector<double> sec_rms;
    for (int k = 0; k < kSectors; k++)
        if (sec_n[size_t(k)]) sec_rms.push_back(std::sqrt(sec_ss[size_t(k)] / sec_n[size_t(k)]));
    const double med = median(sec_rms, 0), lim = std::max(3.0 * med, 3.0 * noise_dn);
    int dropped = 0;
    for (int k = 0; k < kSectors; k++)
        if (sec_n[size_t(k)] && std::sqrt(sec_ss[size_t(k)] / sec_n[size_t(k)]) > lim) {
            dropped++;
            for (size_t i = 0; i < band.size(); i++)
                if (band[i].sector == k) use[i] = 0;
        }
    return dropped;
}

// The centre's image (distorted and undistorted) of the axis w.
bool centre_of(const Camera &cam, const Eigen::Vector3d &w, double &u, double &v, double &uu, double &vu)
{
    if (!(w[2] > 0)) return false;
    const double xn = w[0] / w[2], yn = w[1] / w[2];
    uu = cam.fx * xn + cam.cx;
    vu = cam.fy * yn + cam.cy;
    double xd, yd;
    lens::distort(cam, xn, yn, xd, yd);
    u = cam.fx * xd + cam.cx;
    v = cam.fy * yd + cam.cy;
    return true;
}

// The centre's covariance (input px^2) of a fit with nparams free parameters: refine_photometric's comment.
Eigen::Matrix2d centre_cov(const Camera &cam, const Start &st, const Vec &p, const PhotoFit &out, int nparams,
                           const std::vector<int> &sec_n, const Mat &jtj_inv, const Mat &sandwich)
{
    const double var = out.rms_dn * out.rms_dn * out.pixels / std::max(1, out.pixels - nparams);
    Eigen::Matrix2d Jc;
    for (int j = 0; j < 2; j++) {
        const double hstep = 1e-7;
        Vec a = p, b = p;
        a[G0 + j] += hstep;
        b[G0 + j] -= hstep;
        double ua, va, ub, vb, d0, d1;
        centre_of(cam, geometry(st, a).w, ua, va, d0, d1);
        centre_of(cam, geometry(st, b).w, ub, vb, d0, d1);
        Jc(0, j) = (ua - ub) / (2 * hstep);
        Jc(1, j) = (va - vb) / (2 * hstep);
    }
    int G = 0;
    for (int k = 0; k < kSectors; k++) G += sec_n[size_t(k)] > 0;
    const Eigen::Matrix2d Cc = Jc * jtj_inv.topLeftCorner<2, 2>() * Jc.transpose() * var,
                          Cs = Jc * sandwich.topLeftCorner<2, 2>() * Jc.transpose() *
                               (double(G) / std::max(1, G - nparams));
    return Cs.trace() > Cc.trace() ? Cs : Cc;
}

} // namespace photo

// The stages: the start, the band, occluded sectors out, the background's noise, starting levels, then the
// fit, once more without the sectors it leaves badly explained (docs/accuracy.md, the photometric
// refinement), and the centre's covariance.
// Over 80 lines on purpose: the stages run in this order, each on the last one's state (the band, the
// sectors kept, the levels), as docs/accuracy.md describes them.
PhotoFit refine_photometric(const Image &img, const Camera &cam, const SphereOut &sphere,
                            const bc_workspace &ws)
{
    using namespace photo;
    PhotoFit out;
    if (sphere.flags & BC_FLAG_NO_CENTER || sphere.ea <= 0 || sphere.eb <= 0 || cam.fx <= 0) {
        out.why = "no outline to start from";
        return out;
    }
    Start st;
    if (!start_cone(cam, sphere, st)) {
        out.why = "the outline gives no cone";
        return out;
    }
    const std::vector<BandPixel> band = collect_band(img, cam, sphere, st);
    std::vector<char> use(band.size(), 1);
    const Ground gr = ground_of(ws, sphere, band);
    out.sectors_dropped += drop_occluded_sectors(band, gr, use);
    if (std::count(use.begin(), use.end(), 1) < 60) {
        out.why = "fewer than 60 pixels of the band are the sphere's edge";
        return out;
    }
    if (!background_noise(img, gr, sphere, out.noise_dn)) {
        out.why = "no background around the sphere to measure the noise on";
        return out;
    }
    Vec p = Vec::Zero();
    p[ALPHA] = st.alpha0;
    p[SIGMA] = 0.8;
    if (!start_levels(band, use, st, out.noise_dn, p)) {
        out.why = "too little background in the band";
        return out;
    }
    std::vector<double> sec_ss;
    std::vector<int> sec_n;
    Mat jtj_inv, sandwich;
    // A fit whose light direction the pixels leave undetermined (a backlit sphere: no lit term on its visible
    // side, the fitted light running off to where it is clipped everywhere but a sliver at the limb, 1e5 DN
    // on the bench, pulling the centre 0.07 px where the outline was right to 0.007) is done again without
    // one: the flat disc of the model, light 0. So is a fit whose light is 10 times the band's whole range of
    // values: no lamp lights a sphere so, and it is the same runaway light, unclipped on a few limb pixels.
    const Vec p0 = p;
    const std::vector<char> use0 = use;
    const int dropped0 = out.sectors_dropped;
    double lo = 1e300, hi = -1e300;
    for (const BandPixel &b : band) {
        lo = std::min(lo, b.val);
        hi = std::max(hi, b.val);
    }
    const double max_light = 10 * std::max(hi - lo, out.noise_dn);
    for (bool unlit : {false, true}) {
        bool ok = true;
        if (unlit) {
            p = p0;
            p[L0] = p[L1] = p[L2] = 0;
            use = use0;
            out.sectors_dropped = dropped0;
        }
        for (int pass = 0; pass < 2 && ok; pass++) {
            ok = solve_band(band, use, st, unlit, p, out, sec_ss, sec_n, jtj_inv, sandwich);
            if (!ok || pass == 1) break;
            const int dropped = drop_bad_sectors(band, sec_ss, sec_n, out.noise_dn, use);
            out.sectors_dropped += dropped;
            if (!dropped) break;
        }
        if (ok && !unlit && Eigen::Vector3d(p[L0], p[L1], p[L2]).norm() > max_light) ok = false;
        out.unlit = unlit;
        if (ok) break;
        if (unlit) {
            out.why = "the fit did not converge";
            return out;
        }
    }
    const Geometry g = geometry(st, p);
    if (!centre_of(cam, g.w, out.u, out.v, out.u_und, out.v_und)) {
        out.why = "the fitted centre is behind the camera";
        return out;
    }
    // The centre's covariance, propagated to the image of the axis (central differences, input pixels)
    // from the axis offsets' block of two estimates, the larger (by trace) taken:
    // - the fit's own: (J^T J)^-1 times the residual variance per degree of freedom (white noise);
    // - the cluster-robust ("sandwich") one over the 10-degree sectors, (J^T J)^-1 (sum_k g_k g_k^T)
    //   (J^T J)^-1 with g_k = J_k^T r_k of sector k, times G / (G - 11) for G sectors: residuals that are
    //   correlated along the outline (the model's own error: a shading it does not quite describe) widen it.
    // Against the truth of 80 POV-Ray bench spheres: docs/accuracy.md, "Shading".
    // The degrees of freedom are the one-light model's 11, unlit fits' too, as the 1 sigma was calibrated
    // (with 8 for an unlit fit it states less, and the held-out bench trusted a blurred 8 px sphere 0.171 px
    // off at 0.028).
    const Eigen::Matrix2d C = centre_cov(cam, st, p, out, kParams - kQuad, sec_n, jtj_inv, sandwich);
    out.center_cov = {C(0, 0), C(0, 1), C(1, 1)};
    out.center_sigma_px =
        std::sqrt(std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(C).eigenvalues()[1]));
    // The lighting model's own sensitivity: the fit again from its result with the shading's order-2 harmonic
    // terms free (what several lamps, a ring light, a lamp's finite distance make that one distant light does
    // not). The centre stays the one light's; how far the richer model moves it beyond what its five more
    // parameters' noise would (the move's square less the trace of the covariances' difference: a Hausman
    // test's numerator) is a second estimate of the lighting model's error, beside kModelShare of the move,
    // and the larger is taken (model_sigma_px). Randomized bench: trusted-but-wrong 5 -> 0 (seed 713855's
    // three lamps: 0.15-0.21 px at a stated 0.024-0.035), beyond 3 sigma 2.4 -> 1.5 %, found 72.3 -> 69.2 %.
    // Kept as the centre, the order-2 fit was no better (of 496 spheres whose residual it lowered by a
    // chi-square of 20.5 or more, 155 nearer the truth and 178 further: better on lamp-lit glossy spheres,
    // worse on backlit, flat and ring-lit ones; lamp_a's worst 0.0134 -> 0.0231 px); taken at its move in
    // full, found 65.3 %.
    double quad_move_px = 0;
    if (!out.unlit) {
        Start sq = st;
        sq.quad = true;
        Vec pq = p;
        PhotoFit oq = out;
        std::vector<double> ssq;
        std::vector<int> snq;
        Mat jq, swq;
        double uq, vq, d0, d1, u1, v1;
        if (solve_band(band, use, sq, false, pq, oq, ssq, snq, jq, swq) &&
            Eigen::Vector3d(pq[L0], pq[L1], pq[L2]).norm() <= max_light &&
            centre_of(cam, geometry(sq, pq).w, uq, vq, d0, d1) &&
            centre_of(cam, geometry(st, p).w, u1, v1, d0, d1)) {
            const double n = out.pixels, var_q = oq.rms_dn * oq.rms_dn * n / std::max(1.0, n - kParams);
            out.quad_chi2 = (out.rms_dn * out.rms_dn - oq.rms_dn * oq.rms_dn) * n / std::max(var_q, 1e-12);
            // the move beyond what the five more parameters' noise makes (a Hausman test's numerator: the
            // difference of two nested fits of one model has the difference of their covariances)
            const Eigen::Matrix2d Cq = centre_cov(cam, sq, pq, oq, kParams, snq, jq, swq);
            out.quad_move_px = std::hypot(uq - u1, vq - v1);
            quad_move_px = std::sqrt(std::max(0.0, out.quad_move_px * out.quad_move_px - (Cq - C).trace()));
            for (int m = 0; m < kQuad; m++) out.quad[size_t(m)] = pq[Q0 + m];
            out.quad_ok = true;
        }
    }
    out.sin_alpha = std::sin(p[ALPHA]);
    out.sigma_px = p[SIGMA];
    out.light = {p[L0], p[L1], p[L2]};
    out.ambient = p[AMB];
    out.background = p[B0];
    out.shift_px = std::hypot(out.u - sphere.u, out.v - sphere.v);
    // two estimates of one error, the lighting model's: the larger
    out.model_sigma_px = std::hypot(std::max(kModelShare * out.shift_px, quad_move_px), kModelFloorPx);
    double worst = 0;
    for (int k = 0; k < kSectors; k++)
        if (sec_n[size_t(k)] >= 8) worst = std::max(worst, std::sqrt(sec_ss[size_t(k)] / sec_n[size_t(k)]));
    out.worst_sector_rms_dn = worst;
    out.ok = true;
    return out;
}

} // namespace ballcal
