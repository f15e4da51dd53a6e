// Why a wand session would not start (camcal/wand_cal.h, check_wand_start): the likely causes (the bar's
// length or its balls' radii wrong, the balls swapped, too few frames with both balls), each tested on the
// data before any solve by fitting the two-sphere views under each hypothesis.
#include "camcal/wand_solve.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "camcal/outline.h"
#include "common/image_io.h"
#include "common/input.h"
#include "common/lens.h"
#include "common/linalg.h"
#include "common/progress.h"
#include "common/rotation.h"
#include "common/stats.h"
#include "sphere/engine.h"

namespace ballcal
{

using nlohmann::json;
using namespace bundle;
using namespace wand_detail;

// ---- why a session would not start: the likely causes, tested on the data before any solve ---------

namespace
{
// One camera's view of a frame showing two spheres: each sphere's unit-radius centre through the camera
// k0 (f0 = the larger image side, the principal point at the centre, no distortion), kept as the
// direction's x/z, y/z and the sine of the cone's half-angle.
struct TwoSpheres {
    double x[2], y[2], sa[2];
    size_t frame;
};
std::vector<TwoSpheres> two_sphere_views(const std::vector<WandObs> &obs,
                                         const std::vector<std::vector<size_t>> &by_frame, size_t cam,
                                         const Camera &k0)
{
    std::vector<TwoSpheres> out;
    for (size_t f = 0; f < by_frame.size(); f++) {
        std::vector<size_t> idx;
        for (size_t k : by_frame[f])
            if (obs[k].cam == cam) idx.push_back(k);
        if (idx.size() != 2) continue;
        TwoSpheres t{};
        t.frame = f;
        bool ok = true;
        for (int q = 0; q < 2 && ok; q++) {
            Eigen::Vector3d C;
            ok = unit_centre(obs[idx[size_t(q)]].edge, k0, C);
            if (ok) t.x[q] = C(0) / C(2), t.y[q] = C(1) / C(2), t.sa[q] = 1 / C.norm();
        }
        if (ok) out.push_back(t);
    }
    return out;
}
// A sphere's unit-radius centre through a camera of focal length s f0 and radial k1, from its values at
// k0, in closed form to first order: the centre's image undistorted (two fixed-point rounds), the cone's
// half-angle scaled by 1/s and by the lens's local magnification, radial (1 + 3 k1 r^2) times tangential
// (1 + k1 r^2), square-rooted. Close enough to tell the hypotheses apart; the solve uses the exact model.
Eigen::Vector3d centre_at(double x, double y, double sa, double s, double k1)
{
    const double xd = x / s, yd = y / s;
    double xu = xd, yu = yd;
    for (int it = 0; it < 2; it++) {
        const double r2 = xu * xu + yu * yu;
        xu = xd / (1 + k1 * r2);
        yu = yd / (1 + k1 * r2);
    }
    const double r2 = xu * xu + yu * yu;
    const double m = std::sqrt(std::max(1e-6, (1 + 3 * k1 * r2) * (1 + k1 * r2)));
    return Eigen::Vector3d(xu, yu, 1) / std::sqrt(1 + r2) / (sa / s / m);
}
// The bar in one view with radii ra, rb: the two balls' centres (mm, camera frame), ball A first (the
// naming whose length is nearer L).
std::array<Eigen::Vector3d, 2> view_balls(const TwoSpheres &t, double s, double k1, double ra, double rb,
                                          double L)
{
    const Eigen::Vector3d u0 = centre_at(t.x[0], t.y[0], t.sa[0], s, k1),
                          u1 = centre_at(t.x[1], t.y[1], t.sa[1], s, k1);
    const double d1 = (ra * u0 - rb * u1).norm(), d2 = (ra * u1 - rb * u0).norm();
    if (std::fabs(d1 - L) <= std::fabs(d2 - L)) return {ra * u0, rb * u1};
    return {ra * u1, rb * u0};
}

// One hypothesis about one camera's views: which of the wand's numbers is off (none; the length; ball A's
// radius; ball B's) and by what factor, with the focal length and k1 that fit it best.
enum Hyp { kAsGiven, kLength, kRadiusA, kRadiusB };
struct HypFit {
    double f = 0, k1 = 0, p = 1; // p: the factor on the length or the radius
    double rms = INFINITY;       // rms relative length error over the views (each capped at 10 %)
};
HypFit fit_hypothesis(const Wand &wand, const std::vector<TwoSpheres> &v, double f0, Hyp h, double f_lo,
                      double f_hi)
{
    HypFit out;
    if (v.size() < 6) return out;
    const double ra = wand.balls[wand.lengths[0].a].radius_mm, rb = wand.balls[wand.lengths[0].b].radius_mm,
                 L = wand.lengths[0].mm;
    // At (log s, k1): the factor p that fits the views best, in closed form per view (the length each
    // view implies, or the radius that makes its length L: a quadratic), their median; then the views'
    // errors at it. Two rounds: each view's naming is the one nearer the current p.
    auto cost = [&](double ls, double k1, double *pbest) {
        const double sc = std::exp(ls);
        std::vector<std::array<Eigen::Vector3d, 2>> u(v.size());
        for (size_t q = 0; q < v.size(); q++)
            for (int e = 0; e < 2; e++) u[q][size_t(e)] = centre_at(v[q].x[e], v[q].y[e], v[q].sa[e], sc, k1);
        double pp = 1;
        if (h != kAsGiven) {
            std::vector<double> ps(v.size());
            for (int round = 0; round < 2; round++) {
                for (size_t q = 0; q < v.size(); q++) {
                    double bestp = NAN;
                    for (int sw = 0; sw < 2; sw++) {
                        const Eigen::Vector3d &ua = u[q][size_t(sw)], &ub = u[q][size_t(1 - sw)];
                        double cand = NAN;
                        if (h == kLength)
                            cand = (ra * ua - rb * ub).norm() / L;
                        else { // |p a - b| = L for the scaled ball's centre a
                            const Eigen::Vector3d A = (h == kRadiusA ? ra : rb) * (h == kRadiusA ? ua : ub),
                                                  B = (h == kRadiusA ? rb : ra) * (h == kRadiusA ? ub : ua);
                            const double qa = A.squaredNorm(), qb = -2 * A.dot(B),
                                         qc = B.squaredNorm() - L * L;
                            const double disc = qb * qb - 4 * qa * qc;
                            if (disc >= 0 && qa > 0) {
                                const double r1 = (-qb + std::sqrt(disc)) / (2 * qa),
                                             r2 = (-qb - std::sqrt(disc)) / (2 * qa);
                                cand = std::fabs(std::log(std::max(r1, 1e-9) / pp)) <
                                               std::fabs(std::log(std::max(r2, 1e-9) / pp))
                                           ? r1
                                           : r2;
                            }
                        }
                        if (std::isfinite(cand) && cand > 0 &&
                            (!std::isfinite(bestp) ||
                             std::fabs(std::log(cand / pp)) < std::fabs(std::log(bestp / pp))))
                            bestp = cand;
                    }
                    ps[q] = std::isfinite(bestp) ? bestp : pp;
                }
                pp = std::clamp(median(ps), 0.2, 5.0);
            }
        }
        const double a = h == kRadiusA ? pp * ra : ra, b = h == kRadiusB ? pp * rb : rb,
                     l = h == kLength ? pp * L : L;
        double sum = 0;
        for (const auto &uq : u) {
            // the naming whose length is nearer
            const double d1 = (a * uq[0] - b * uq[1]).norm(), d2 = (a * uq[1] - b * uq[0]).norm();
            const double e = ((std::fabs(d1 - l) < std::fabs(d2 - l) ? d1 : d2) - l) / l;
            sum += std::min(e * e, 0.01);
        }
        if (pbest) *pbest = pp;
        return sum / double(v.size());
    };
    const double s_lo = std::log(f_lo / f0), s_hi = std::log(f_hi / f0), k_lo = -0.5, k_hi = 0.3;
    // a grid over (log s, k1), then golden section along each about the best, the steps halved each round
    const int ns = 61, nk = 17;
    double step[2] = {(s_hi - s_lo) / (ns - 1), (k_hi - k_lo) / (nk - 1)};
    double best[2] = {s_lo, 0}, cb = INFINITY;
    for (int i = 0; i < ns; i++)
        for (int j = 0; j < nk; j++) {
            const double c = cost(s_lo + i * step[0], k_lo + j * step[1], nullptr);
            if (c < cb) cb = c, best[0] = s_lo + i * step[0], best[1] = k_lo + j * step[1];
        }
    const double lo[2] = {s_lo, k_lo}, hi[2] = {s_hi, k_hi};
    for (int round = 0; round < 4; round++)
        for (int d = 0; d < 2; d++) {
            double a = std::max(lo[d], best[d] - step[d]), b = std::min(hi[d], best[d] + step[d]);
            const double gr = (std::sqrt(5.0) - 1) / 2;
            auto at = [&](double x) {
                double y[2] = {best[0], best[1]};
                y[d] = x;
                return cost(y[0], y[1], nullptr);
            };
            double x1 = b - gr * (b - a), x2 = a + gr * (b - a), c1 = at(x1), c2 = at(x2);
            for (int it = 0; it < 20; it++) {
                if (c1 < c2)
                    b = x2, x2 = x1, c2 = c1, x1 = b - gr * (b - a), c1 = at(x1);
                else
                    a = x1, x1 = x2, c1 = c2, x2 = a + gr * (b - a), c2 = at(x2);
            }
            if (std::min(c1, c2) < cb) cb = std::min(c1, c2), best[d] = c1 < c2 ? x1 : x2;
            step[d] *= 0.5;
        }
    out.f = f0 * std::exp(best[0]);
    out.k1 = best[1];
    cb = cost(best[0], best[1], &out.p);
    out.rms = std::sqrt(cb);
    return out;
}
} // namespace

constexpr double kStartFactor = 0.03;

namespace
{

std::string g4(double v)
{
    char b[40];
    std::snprintf(b, sizeof b, "%.4g", v);
    return std::string(b);
}

// What the start checks share: the session, its two-ball views per camera, and each camera's fits of the
// four hypotheses (as given, the length free, either radius free) and, with f_guess, the fit as given
// within f_guess's window.
struct StartFits {
    const WandSession &s;
    const Wand &w;
    const Wand::Length &l;
    std::string na, nb; // the balls' names
    std::vector<std::vector<TwoSpheres>> views;
    std::vector<std::array<HypFit, 4>> fit;
    std::vector<HypFit> within;
    StartFits(const WandSession &session, const std::vector<WandObs> &obs, std::vector<std::string> &tests);
};

StartFits::StartFits(const WandSession &session, const std::vector<WandObs> &obs,
                     std::vector<std::string> &tests)
    : s(session), w(session.wand), l(session.wand.lengths[0]), na(w.balls[l.a].name), nb(w.balls[l.b].name)
{
    std::vector<std::vector<size_t>> by_frame(s.frames.size());
    for (size_t k = 0; k < obs.size(); k++)
        if (obs[k].frame < s.frames.size()) by_frame[obs[k].frame].push_back(k);
    const size_t N = s.cameras.size();
    fit.resize(N);
    within.resize(N);
    views.resize(N);
    char buf[600];
    for (size_t i = 0; i < N; i++) {
        const WandSession::Cam &c = s.cameras[i];
        const double F = double(std::max(c.width, c.height));
        views[i] = two_sphere_views(obs, by_frame, i, centred_camera(c.width, c.height, F));
        std::vector<TwoSpheres> sub; // at most 80 views, spread over the session
        const size_t n = views[i].size(), m = std::min<size_t>(n, 80);
        for (size_t q = 0; q < m; q++) sub.push_back(views[i][q * n / m]);
        for (int h = 0; h < 4; h++) fit[i][size_t(h)] = fit_hypothesis(w, sub, F, Hyp(h), 0.2 * F, 5 * F);
        if (c.f_guess > 0) within[i] = fit_hypothesis(w, sub, F, kAsGiven, c.f_guess / 1.5, c.f_guess * 1.5);
        const auto &fi = fit[i];
        if (!std::isfinite(fi[0].rms)) {
            tests.push_back(c.name + ": " + std::to_string(views[i].size()) +
                            " views show two spheres (6 are needed): not tested");
            continue;
        }
        std::snprintf(
            buf, sizeof buf,
            "%s: as given %.3g %% rms (f %.0f px, k1 %.2f); the length free %.3g %% (x %.4f); %s's radius "
            "free %.3g %% (x %.4f); %s's %.3g %% (x %.4f)",
            c.name.c_str(), 100 * fi[0].rms, fi[0].f, fi[0].k1, 100 * fi[1].rms, fi[1].p, na.c_str(),
            100 * fi[2].rms, fi[2].p, nb.c_str(), 100 * fi[3].rms, fi[3].p);
        tests.push_back(buf);
    }
}

// A hypothesis the data points at: every camera that has the views fits it at under half the rms of the
// wand as given and clearly better than the other factors, with one factor (within a quarter of its
// distance from 1) 3 % or more from 1: the first-order lens model of these tests puts good sessions'
// factors within 2 % of 1 (+0.5 to +2.0 % for the length, -3.1 to +0.5 % for a radius, over 11 renders);
// smaller errors are the solve's to find (the length against the radii after it).
bool decisive(const StartFits &fits, int h, double &factor)
{
    std::vector<double> ps;
    for (const auto &fi : fits.fit) {
        if (!std::isfinite(fi[0].rms) || !std::isfinite(fi[size_t(h)].rms)) continue;
        if (!(fi[size_t(h)].rms < 0.5 * fi[0].rms)) return false;
        // the others' one-factor fits must not explain it as well
        for (int o = 1; o < 4; o++)
            if (o != h && fi[size_t(o)].rms < 1.5 * fi[size_t(h)].rms) return false;
        ps.push_back(fi[size_t(h)].p);
    }
    if (ps.empty()) return false;
    factor = 0;
    for (double p : ps) factor += p / double(ps.size());
    if (std::fabs(factor - 1) < kStartFactor) return false;
    for (double p : ps)
        if (std::fabs(p - factor) > 0.25 * std::fabs(factor - 1)) return false;
    return true;
}

// The bar's length, then either radius, when the data points at it; empty when neither.
std::string length_or_radius_cause(const StartFits &fits)
{
    const WandSession &s = fits.s;
    const Wand &w = fits.w;
    const Wand::Length &l = fits.l;
    const size_t N = s.cameras.size();
    char buf[600];
    double fac;
    if (decisive(fits, kLength, fac)) {
        std::string list;
        for (size_t i = 0; i < N; i++)
            if (std::isfinite(fits.fit[i][1].rms))
                list += (list.empty() ? "" : ", ") + s.cameras[i].name + " " + g4(fits.fit[i][1].p * l.mm);
        std::snprintf(
            buf, sizeof buf,
            "wand.lengths[0]: the bar's length and the balls' radii disagree: with the radii as given "
            "(%s %s mm, %s %s mm) the outlines put the centres %s mm apart (%s), not %s mm (%+.3g "
            "%%); %s's views fit that to %s %% rms of the length, against %s %% at %s mm: check the "
            "length, or both radii (a wrong unit, a diameter for a radius)",
            fits.na.c_str(), g4(w.balls[l.a].radius_mm).c_str(), fits.nb.c_str(),
            g4(w.balls[l.b].radius_mm).c_str(), g4(fac * l.mm).c_str(), list.c_str(), g4(l.mm).c_str(),
            100 * (fac - 1), s.cameras[0].name.c_str(), sig3(100 * fits.fit[0][1].rms).c_str(),
            sig3(100 * fits.fit[0][0].rms).c_str(), g4(l.mm).c_str());
        return buf;
    }
    for (int h : {int(kRadiusA), int(kRadiusB)})
        if (decisive(fits, h, fac)) {
            const Wand::Ball &b = w.balls[h == kRadiusA ? l.a : l.b];
            std::string list;
            for (size_t i = 0; i < N; i++)
                if (std::isfinite(fits.fit[i][size_t(h)].rms))
                    list += (list.empty() ? "" : ", ") + s.cameras[i].name + " " +
                            g4(fits.fit[i][size_t(h)].p * b.radius_mm);
            std::snprintf(
                buf, sizeof buf,
                "wand.balls: ball %s's radius: the outlines fit %s mm (%s), not %s mm; at %s mm %s's "
                "views fit the bar's length to %s %% rms, against %s %% as given: check %s's radius",
                b.name.c_str(), g4(fac * b.radius_mm).c_str(), list.c_str(), g4(b.radius_mm).c_str(),
                g4(fac * b.radius_mm).c_str(), s.cameras[0].name.c_str(),
                sig3(100 * fits.fit[0][size_t(h)].rms).c_str(), sig3(100 * fits.fit[0][0].rms).c_str(),
                b.name.c_str());
            return buf;
        }
    return {};
}

// f_guess: the bar's length fits f far outside the window f_guess sets; empty when no camera's does.
std::string f_guess_cause(const StartFits &fits)
{
    char buf[600];
    for (size_t i = 0; i < fits.s.cameras.size(); i++) {
        const WandSession::Cam &c = fits.s.cameras[i];
        if (!(c.f_guess > 0) || !std::isfinite(fits.fit[i][0].rms) || !std::isfinite(fits.within[i].rms))
            continue;
        const double f = fits.fit[i][0].f;
        if ((f < c.f_guess / 1.5 || f > c.f_guess * 1.5) && fits.fit[i][0].rms < 0.5 * fits.within[i].rms) {
            std::snprintf(
                buf, sizeof buf,
                "%s: f_guess %s px is off: the bar's length fits f %s px (its frames' lengths to %s %% "
                "rms, against %s %% within a factor 1.5 of f_guess, where the start searches): "
                "correct f_guess or leave it out",
                c.name.c_str(), g4(c.f_guess).c_str(), g4(f).c_str(), sig3(100 * fits.fit[i][0].rms).c_str(),
                sig3(100 * fits.within[i].rms).c_str());
            return buf;
        }
    }
    return {};
}

// A camera out of step: its views' balls fit camera 0's of another frame far better (a similarity, which a
// wrong f in either camera leaves possible), each camera through its fit as given; empty when none is.
std::string out_of_step_cause(const StartFits &fits, std::vector<std::string> &tests)
{
    const WandSession &s = fits.s;
    const Wand &w = fits.w;
    const Wand::Length &l = fits.l;
    const size_t N = s.cameras.size(), F = s.frames.size();
    std::vector<std::vector<std::array<Eigen::Vector3d, 2>>> balls(N);
    std::vector<std::vector<bool>> has(N, std::vector<bool>(F, false));
    for (size_t i = 0; i < N; i++) {
        balls[i].resize(F);
        const HypFit &fi = fits.fit[i][0];
        if (!std::isfinite(fi.rms)) continue;
        const double f0 = double(std::max(s.cameras[i].width, s.cameras[i].height));
        for (const auto &t : fits.views[i]) {
            balls[i][t.frame] =
                view_balls(t, fi.f / f0, fi.k1, w.balls[l.a].radius_mm, w.balls[l.b].radius_mm, l.mm);
            has[i][t.frame] = true;
        }
    }
    auto rms_at = [&](size_t j, long d, size_t &n) {
        std::vector<Eigen::Vector3d> a, b;
        for (size_t f = 0; f < F; f++) {
            const long g2 = long(f) + d;
            if (g2 < 0 || g2 >= long(F) || !has[0][f] || !has[j][size_t(g2)]) continue;
            const auto &p = balls[0][f], &q = balls[j][size_t(g2)];
            if (w.symmetric()) {
                a.push_back(0.5 * (p[0] + p[1]));
                b.push_back(0.5 * (q[0] + q[1]));
            } else
                for (int e = 0; e < 2; e++) a.push_back(p[size_t(e)]), b.push_back(q[size_t(e)]);
        }
        n = w.symmetric() ? a.size() : a.size() / 2;
        if (n < 6) return double(INFINITY);
        return fit_rigid_motion(b, a, true).rms;
    };
    char buf[600];
    for (size_t j = 1; j < N; j++) {
        size_t n0 = 0;
        const double r0 = rms_at(j, 0, n0);
        long bd = 0;
        double br = r0;
        size_t bn = n0;
        for (long d = -3; d <= 3; d++) {
            size_t n;
            const double r = rms_at(j, d, n);
            if (d != 0 && r < br) br = r, bd = d, bn = n;
        }
        std::snprintf(buf, sizeof buf, "%s against %s: the balls fit %s mm rms with the frames as listed",
                      s.cameras[j].name.c_str(), s.cameras[0].name.c_str(), g4(r0).c_str());
        tests.push_back(buf);
        if (bd != 0 && bn >= 6 && br < 0.3 * r0) {
            std::snprintf(buf, sizeof buf,
                          "%s: its frames are out of step with %s's by %ld: the image it lists as frame k "
                          "shows the bar where %s sees it in frame k%+ld (the balls' centres of the two "
                          "cameras fit %s mm rms that way, %s mm as listed): check the cameras' "
                          "synchronisation, or the images listed for %s",
                          s.cameras[j].name.c_str(), s.cameras[0].name.c_str(), std::labs(bd),
                          s.cameras[0].name.c_str(), -bd, g4(br).c_str(), g4(r0).c_str(),
                          s.cameras[j].name.c_str());
            return buf;
        }
    }
    return {};
}

} // namespace

WandStartCheck check_wand_start(const WandSession &session, const std::vector<WandObs> &obs)
{
    WandStartCheck out;
    if (session.wand.balls.size() != 2) return out;
    const StartFits sf(session, obs, out.tests);
    out.cause = length_or_radius_cause(sf);
    if (out.cause.empty()) out.cause = f_guess_cause(sf);
    if (out.cause.empty()) out.cause = out_of_step_cause(sf, out.tests);
    return out;
}

} // namespace ballcal
