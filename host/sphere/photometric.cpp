#include "sphere/photometric.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "common/lens.h"
#include "common/solver.h"
#include "common/linalg.h"

namespace ballcal
{

namespace
{

// 12-point Gauss-Legendre rule on [-1, 1].
const double kGx[12] = {-0.9815606342467192, -0.9041172563704749, -0.7699026741943047, -0.5873179542866175,
                        -0.3678314989981802, -0.1252334085114689, 0.1252334085114689,  0.3678314989981802,
                        0.5873179542866175,  0.7699026741943047,  0.9041172563704749,  0.9815606342467192};
const double kGw[12] = {0.0471753363865118, 0.1069393259953184, 0.1600783285433462, 0.2031674267230659,
                        0.2334925365383548, 0.2491470458134028, 0.2491470458134028, 0.2334925365383548,
                        0.2031674267230659, 0.1600783285433462, 0.1069393259953184, 0.0471753363865118};

constexpr double kBand = 5.0;     // half-width of the band around the outline, px
constexpr int kSectors = 36;      // 10-degree sectors for dropping occluded parts
constexpr double kBgScale = 0.01; // background plane coordinates: 100 px units

struct BandPixel {
    Eigen::Vector3d u; // unit ray of the pixel centre (undistorted)
    int px, py;        // the pixel
    double k;          // px per radian of angle from the cone axis, at this pixel
    double x, y;       // position relative to the band's centre, 100 px units
    double val;        // DN
    double delta0;     // depth inside the starting outline, px
    int sector;
};

// One pixel's residual: model minus observation, DN.
struct PixelCost {
    const BandPixel *p;
    const Eigen::Vector3d *w0, *e1, *e2;

    template <typename T> bool operator()(const T *geo, const T *li, const T *bg, const T *sg, T *res) const
    {
        using std::atan2;
        using std::cos;
        using std::exp;
        using std::sin;
        using std::sqrt;
        T w[3];
        for (int i = 0; i < 3; i++) w[i] = (*w0)[i] + geo[0] * (*e1)[i] + geo[1] * (*e2)[i];
        const T wn = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        for (int i = 0; i < 3; i++) w[i] /= wn;
        const T alpha = geo[2];
        const Eigen::Vector3d &u = p->u;
        const T c = u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
        T e[3];
        for (int i = 0; i < 3; i++) e[i] = u[i] - c * w[i];
        const T sn = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + 1e-30);
        for (int i = 0; i < 3; i++) e[i] /= sn;
        const T theta = atan2(sn, c);
        const T delta = (alpha - theta) * p->k;
        const T B = bg[0] + bg[1] * p->x + bg[2] * p->y;
        const T sigma = sg[0];
        const T S = delta + 4.0 * sigma;
        if (!(S > 0.0)) {
            res[0] = B - p->val;
            return true;
        }
        const T D = 1.0 / sin(alpha);
        const T rt = sqrt(S);
        const T smax = 0.999 * alpha * p->k;
        T acc = T(0);
        for (int q = 0; q < 12; q++) {
            const T tau = rt * (kGx[q] + 1.0) * 0.5;
            const T wt = rt * kGw[q] * 0.5;
            T s = tau * tau;
            if (s > smax) s = smax;
            const T th = alpha - s / p->k;
            const T ct = cos(th), st = sin(th);
            T disc = 1.0 - D * D * st * st;
            if (disc < 1e-12) disc = T(1e-12);
            const T lam = D * ct - sqrt(disc);
            T ln = T(0);
            for (int i = 0; i < 3; i++) ln += li[i] * (lam * (ct * w[i] + st * e[i]) - D * w[i]);
            const T I = li[3] + (ln > 0.0 ? ln : T(0));
            const T z = (delta - tau * tau) / sigma;
            const T g = exp(-0.5 * z * z) / (sigma * 2.5066282746310002);
            acc += wt * 2.0 * tau * g * (I - B);
        }
        res[0] = B + acc - p->val;
        return true;
    }
};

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
struct Start {
    Eigen::Vector3d w0, e1, e2;
    double alpha0 = 0;
};
bool start_cone(const Camera &cam, const SphereOut &s, Start &st)
{
    st.w0 = Eigen::Vector3d((s.u_und - cam.cx) / cam.fx, (s.v_und - cam.cy) / cam.fy, 1.0).normalized();
    const double ca = std::cos(s.eangle * M_PI / 180), sa = std::sin(s.eangle * M_PI / 180);
    for (int i = 0; i < 36; i++) {
        const double t = 2 * M_PI * i / 36, ex = s.ea * std::cos(t), ey = s.eb * std::sin(t);
        st.alpha0 += angle(ray_of(cam, s.ecx + ca * ex - sa * ey, s.ecy + sa * ex + ca * ey), st.w0) / 36;
    }
    if (!(st.alpha0 > 0) || st.alpha0 > 1.2) return false;
    st.e1 = st.w0.unitOrthogonal();
    st.e2 = st.w0.cross(st.e1);
    return true;
}

// The band: pixels within kBand px of the starting outline.
std::vector<BandPixel> collect_band(const Image &img, const Camera &cam, const SphereOut &s, const Start &st)
{
    std::vector<BandPixel> band;
    const Eigen::Vector3d &w0 = st.w0;
    const double alpha0 = st.alpha0;
    const int x0 = std::max(1, int(std::floor(s.ecx - s.ea - kBand - 2))),
              x1 = std::min(int(img.width) - 2, int(std::ceil(s.ecx + s.ea + kBand + 2)));
    const int y0 = std::max(1, int(std::floor(s.ecy - s.ea - kBand - 2))),
              y1 = std::min(int(img.height) - 2, int(std::ceil(s.ecy + s.ea + kBand + 2)));
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            const Eigen::Vector3d u = ray_of(cam, x, y);
            const double th = angle(u, w0);
            const double gx = angle(ray_of(cam, x + 0.5, y), w0) - angle(ray_of(cam, x - 0.5, y), w0);
            const double gy = angle(ray_of(cam, x, y + 0.5), w0) - angle(ray_of(cam, x, y - 0.5), w0);
            const double gn = std::hypot(gx, gy);
            if (!(gn > 0)) continue;
            const double k = 1.0 / gn, d0 = (alpha0 - th) * k;
            if (std::fabs(d0) > kBand) continue;
            double a = std::atan2(y - s.ecy, x - s.ecx);
            if (a < 0) a += 2 * M_PI;
            band.push_back({u, x, y, k, (x - s.ecx) * kBgScale, (y - s.ecy) * kBgScale,
                            double(img.at(uint32_t(x), uint32_t(y))), d0,
                            std::min(kSectors - 1, int(a / (2 * M_PI) * kSectors))});
        }
    return band;
}

// Sectors where the outside of the outline is foreground (a stem, a rod, a neighbour) are not the sphere's
// edge: dropped (use[i] = 0), with one sector on either side. Returns the sectors dropped.
int drop_occluded_sectors(const std::vector<BandPixel> &band, const bc_workspace &ws, std::vector<char> &use)
{
    std::vector<char> occ(kSectors, 0);
    for (const auto &b : band) {
        const bool fg = bc_is_fg(&ws, uint32_t(b.val), b.px, b.py);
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

// The starting background plane bgp (from the pixels over 2.5 px outside, robustly: least squares, then
// again without the pixels beyond 3 sigma, a dim stem below the threshold or a neighbour's halo; sets
// noise_dn) and shading li (from the pixels over 2.5 px inside: a Lambertian light and ambient, or the
// median when too few). False when the outside has too few pixels.
bool start_levels(const std::vector<BandPixel> &band, const std::vector<char> &use, const Start &st,
                  double bgp[3], double li[4], double &noise_dn)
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
        std::vector<double> dev;
        for (size_t i = 0; i < outp.size(); i++)
            if (keep[i])
                dev.push_back(std::fabs(outp[i]->val - (b[0] + b[1] * outp[i]->x + b[2] * outp[i]->y)));
        noise_dn = 1.4826 * median(dev);
        for (size_t i = 0; i < outp.size(); i++)
            keep[i] = std::fabs(outp[i]->val - (b[0] + b[1] * outp[i]->x + b[2] * outp[i]->y)) <=
                      std::max(3.0 * noise_dn, 1.0);
    }
    for (int i = 0; i < 3; i++) bgp[i] = b[i];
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
        for (int i = 0; i < 4; i++) li[i] = l[i];
    } else {
        li[3] = median([&] {
            std::vector<double> vv;
            for (const auto *p : inp) vv.push_back(p->val);
            return vv;
        }());
    }
    return true;
}

// One Ceres solve of the band's pixels (Huber loss at 2.5 noise sigmas), then each 10-degree sector's
// residual rms into sec_ss / sec_n and the totals into out. False when the solve is unusable.
bool solve_band(const std::vector<BandPixel> &band, const std::vector<char> &use, const Start &st,
                double geo[3], double li[4], double bgp[3], double sg[1], PhotoFit &out,
                std::vector<double> &sec_ss, std::vector<int> &sec_n)
{
    ceres::Solver::Summary summary;
    ceres::Problem problem;
    const double huber = std::max(1.0, 2.5 * out.noise_dn), alpha0 = st.alpha0;
    for (size_t i = 0; i < band.size(); i++) {
        if (!use[i]) continue;
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PixelCost, 1, 3, 4, 3, 1>(
                                     new PixelCost{&band[i], &st.w0, &st.e1, &st.e2}),
                                 new ceres::HuberLoss(huber), geo, li, bgp, sg);
    }
    problem.SetParameterLowerBound(sg, 0, 0.2);
    problem.SetParameterUpperBound(sg, 0, 4.0);
    problem.SetParameterLowerBound(geo, 2, 0.5 * alpha0);
    problem.SetParameterUpperBound(geo, 2, std::min(1.5 * alpha0, 1.5));
    // a few ms a sphere for real work; 10 s bounds any input
    const ceres::Solver::Options opt = bounded_solver(ceres::DENSE_QR, 60, 10, 1e-12);
    ceres::Solve(opt, &problem, &summary);
    out.iterations += int(summary.iterations.size());
    if (!summary.IsSolutionUsable()) return false;
    sec_ss.assign(kSectors, 0.0);
    sec_n.assign(kSectors, 0);
    double ss = 0;
    int n = 0;
    for (size_t i = 0; i < band.size(); i++) {
        if (!use[i]) continue;
        double r;
        PixelCost{&band[i], &st.w0, &st.e1, &st.e2}(geo, li, bgp, sg, &r);
        sec_ss[size_t(band[i].sector)] += r * r;
        sec_n[size_t(band[i].sector)]++;
        ss += r * r;
        n++;
    }
    out.rms_dn = std::sqrt(ss / std::max(1, n));
    out.pixels = n;
    out.arc_deg = 0;
    for (int k = 0; k < kSectors; k++) out.arc_deg += sec_n[size_t(k)] > 0 ? 360 / kSectors : 0;
    return true;
}

// Sectors whose residual rms is over 3 times the median sector's (and 3 noise sigmas) are dropped from use.
// Returns how many.
int drop_bad_sectors(const std::vector<BandPixel> &band, const std::vector<double> &sec_ss,
                     const std::vector<int> &sec_n, double noise_dn, std::vector<char> &use)
{
    std::vector<double> sec_rms;
    for (int k = 0; k < kSectors; k++)
        if (sec_n[size_t(k)]) sec_rms.push_back(std::sqrt(sec_ss[size_t(k)] / sec_n[size_t(k)]));
    const double med = median(sec_rms), lim = std::max(3.0 * med, 3.0 * noise_dn);
    int dropped = 0;
    for (int k = 0; k < kSectors; k++)
        if (sec_n[size_t(k)] && std::sqrt(sec_ss[size_t(k)] / sec_n[size_t(k)]) > lim) {
            dropped++;
            for (size_t i = 0; i < band.size(); i++)
                if (band[i].sector == k) use[i] = 0;
        }
    return dropped;
}

} // namespace

// The stages: the start, the band, occluded sectors out, starting levels, then the fit, once more without
// the sectors it leaves badly explained (docs/accuracy.md, the photometric refinement).
PhotoFit refine_photometric(const Image &img, const Camera &cam, const SphereOut &s, const bc_workspace &ws)
{
    PhotoFit out;
    if (s.flags & BC_FLAG_NO_CENTER || s.ea <= 0 || cam.fx <= 0) return out;
    Start st;
    if (!start_cone(cam, s, st)) return out;
    const std::vector<BandPixel> band = collect_band(img, cam, s, st);
    if (band.size() < 60) return out;
    std::vector<char> use(band.size(), 1);
    out.sectors_dropped += drop_occluded_sectors(band, ws, use);
    if (std::count(use.begin(), use.end(), 1) < 60) return out;
    double bgp[3] = {0, 0, 0}, li[4] = {0, 0, 0, 0}, geo[3] = {0, 0, st.alpha0}, sg[1] = {0.8};
    if (!start_levels(band, use, st, bgp, li, out.noise_dn)) return out;
    std::vector<double> sec_ss;
    std::vector<int> sec_n;
    for (int pass = 0; pass < 2; pass++) {
        if (!solve_band(band, use, st, geo, li, bgp, sg, out, sec_ss, sec_n)) return out;
        if (pass == 1) break;
        const int dropped = drop_bad_sectors(band, sec_ss, sec_n, out.noise_dn, use);
        out.sectors_dropped += dropped;
        if (!dropped) break;
    }
    Eigen::Vector3d w = (st.w0 + geo[0] * st.e1 + geo[1] * st.e2).normalized();
    if (!(w[2] > 0)) return out;
    const double xn = w[0] / w[2], yn = w[1] / w[2];
    out.u_und = cam.fx * xn + cam.cx;
    out.v_und = cam.fy * yn + cam.cy;
    double xd, yd;
    lens::distort(cam, xn, yn, xd, yd);
    out.u = cam.fx * xd + cam.cx;
    out.v = cam.fy * yd + cam.cy;
    out.sin_alpha = std::sin(geo[2]);
    out.sigma_px = sg[0];
    out.light = {li[0], li[1], li[2]};
    out.ambient = li[3];
    out.background = bgp[0];
    out.shift_px = std::hypot(out.u - s.u, out.v - s.v);
    out.ok = true;
    return out;
}

void apply_photometric(const PhotoFit &f, const Camera &cam, double radius_mm, SphereOut &s)
{
    if (!f.ok) return;
    s.u = f.u;
    s.v = f.v;
    s.u_und = f.u_und;
    s.v_und = f.v_und;
    if (s.has_3d && radius_mm > 0 && f.sin_alpha > 0) {
        const Eigen::Vector3d w =
            Eigen::Vector3d((f.u_und - cam.cx) / cam.fx, (f.v_und - cam.cy) / cam.fy, 1.0).normalized() *
            (radius_mm / f.sin_alpha);
        for (int k = 0; k < 3; k++) s.center_mm[size_t(k)] = w[k];
    }
    s.flags &= ~uint32_t(BC_FLAG_SHADED);
    // the band saw the outline all round even where the core's edge points were weak
    if (f.arc_deg >= 300 && !(s.flags & BC_FLAG_TRUNCATED)) s.flags &= ~uint32_t(BC_FLAG_PARTIAL_ARC);
    // The model explains the pixels to within their noise, or it does not. Allowance: a quarter
    // above the noise, 1 % of the edge's contrast (the Gaussian edge spread is not exactly the
    // optics and the pixel's), half a DN of quantisation.
    const double contrast =
        std::fabs(f.ambient - f.background) +
        std::sqrt(f.light[0] * f.light[0] + f.light[1] * f.light[1] + f.light[2] * f.light[2]);
    if (f.rms_dn > 1.25 * f.noise_dn + 0.01 * contrast + 0.5)
        s.flags |= BC_FLAG_MODEL_MISMATCH;
    else
        s.flags &= ~uint32_t(BC_FLAG_MODEL_MISMATCH);
}

nlohmann::json photometric_json(const PhotoFit &f)
{
    if (!f.ok) return {{"ok", false}};
    return {{"ok", true},
            {"shift_px", f.shift_px},
            {"sigma_px", f.sigma_px},
            {"light_dn", f.light},
            {"ambient_dn", f.ambient},
            {"background_dn", f.background},
            {"rms_dn", f.rms_dn},
            {"noise_dn", f.noise_dn},
            {"pixels", f.pixels},
            {"arc_deg", f.arc_deg},
            {"sectors_dropped", f.sectors_dropped},
            {"iterations", f.iterations}};
}

} // namespace ballcal
