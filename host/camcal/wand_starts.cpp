// The wand calibration's start (camcal/wand_solve.h): each camera's f from the bar's length across frames
// (the absolute conic's beside it), the principal point at the centre; the balls named by their radii; the
// cameras posed through the shared ball sightings; each frame's bar; the renaming by projection; and
// check_wand_start, the likely causes of a session that would not start, tested on the data before any solve.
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

namespace
{

// The start focal length (and k1) of one camera from the bar's fixed length: with f = s f0 (principal point
// at the image's centre), a sphere's unit centre moves as (x, y, s) / sqrt(1 + (x^2 + y^2) / s^2) /
// sin(alpha) from its values at f0, and the bar's lengths across the frames agree with the wand's only at
// the right s. The cost: per frame, the best naming's RMS length error over the length, squared and capped
// at 10 %. First with no distortion, a log grid over s in [0.2, 5] (with f_guess, [1/1.5, 1.5] about it),
// then golden section; then k1 from -0.4 to 0.2 with s within 25 % of that (a barrel lens shrinks the
// balls off axis by 1 + 3 k1 r^2 radially: at k1 -0.2 and r 0.5, 15 %, which pulls f 10-20 % low with no
// k1). 0 when fewer than 5 frames show the bar.
double f_from_length(const Wand &wand, const WandSession::Cam &camera, const std::vector<WandObs> &obs,
                     const std::vector<std::vector<size_t>> &by_frame, size_t cam, int *frames_used,
                     double *k1)
{
    struct S0 {
        double x, y, sa;
        bool ok;
    };
    // every frame with the bar's balls (up to 6 spheres): its spheres at the camera k0
    auto frames_at = [&](const Camera &k0) {
        std::vector<std::vector<S0>> fr;
        for (const auto &idx : by_frame) {
            std::vector<S0> v;
            for (size_t k : idx) {
                if (obs[k].cam != cam) continue;
                Eigen::Vector3d C;
                S0 s0{0, 0, 0, unit_centre(obs[k].edge, k0, C)};
                if (s0.ok) {
                    s0.x = C(0) / C(2);
                    s0.y = C(1) / C(2);
                    s0.sa = 1 / C.norm();
                }
                v.push_back(s0);
            }
            if (v.size() >= wand.balls.size() && v.size() <= 6) fr.push_back(v);
        }
        return fr;
    };
    double L2 = 0;
    for (const auto &l : wand.lengths) L2 += l.mm * l.mm;
    const double Lrms = std::sqrt(L2 / double(wand.lengths.size()));
    auto cost = [&](const std::vector<std::vector<S0>> &fr, double s) {
        double sum = 0;
        for (const auto &v : fr) {
            std::vector<Eigen::Vector3d> u(v.size());
            std::vector<bool> ok(v.size());
            for (size_t k = 0; k < v.size(); k++) {
                ok[k] = v[k].ok;
                const double x = v[k].x / s, y = v[k].y / s, sa = v[k].sa / s;
                u[k] = Eigen::Vector3d(x, y, 1) / std::sqrt(1 + x * x + y * y) / sa;
            }
            const WandMatch m = name_by_radius(wand, u, ok);
            const double e = m.found ? m.rms_error_mm / Lrms : 1;
            sum += std::min(e * e, 0.01);
        }
        return sum;
    };
    // the best s on a log grid over [lo, lo * span], then golden section between the grid's neighbours
    auto best_s = [&](const std::vector<std::vector<S0>> &fr, double lo, double span, int n, double *cb) {
        double best = INFINITY;
        int kb = 0;
        std::vector<double> grid(static_cast<size_t>(n), 0.0);
        for (int k = 0; k < n; k++) {
            grid[size_t(k)] = lo * std::pow(span, double(k) / (n - 1));
            const double cc = cost(fr, grid[size_t(k)]);
            if (cc < best) best = cc, kb = k;
        }
        double a = grid[size_t(std::max(0, kb - 1))], b = grid[size_t(std::min(n - 1, kb + 1))];
        const double gr = (std::sqrt(5.0) - 1) / 2;
        double x1 = b - gr * (b - a), x2 = a + gr * (b - a), c1 = cost(fr, x1), c2 = cost(fr, x2);
        for (int it = 0; it < 30; it++) {
            if (c1 < c2) {
                b = x2;
                x2 = x1;
                c2 = c1;
                x1 = b - gr * (b - a);
                c1 = cost(fr, x1);
            } else {
                a = x1;
                x1 = x2;
                c1 = c2;
                x2 = a + gr * (b - a);
                c2 = cost(fr, x2);
            }
        }
        *cb = std::min(c1, c2);
        return 0.5 * (a + b);
    };
    const double f0 = camera.f_guess > 0 ? camera.f_guess : double(std::max(camera.width, camera.height));
    Camera k0 = centred_camera(camera.width, camera.height, f0);
    const std::vector<std::vector<S0>> fr = frames_at(k0);
    *frames_used = int(fr.size());
    *k1 = 0;
    if (fr.size() < 5) return 0;
    double cbest;
    const double f1 =
        f0 * best_s(fr, camera.f_guess > 0 ? 1 / 1.5 : 0.2, camera.f_guess > 0 ? 2.25 : 25.0, 161, &cbest);
    double fb = f1;
    for (int q = 0; q <= 12; q++) {
        k0.fx = k0.fy = f1;
        k0.dist = {-0.4 + 0.05 * q, 0, 0, 0, 0};
        double cq;
        const double sq = best_s(frames_at(k0), 0.75, 1.78, 25, &cq);
        if (cq < cbest) cbest = cq, fb = f1 * sq, *k1 = k0.dist[0];
    }
    return fb;
}

} // namespace

namespace wand_detail
{

// A start camera: focal length f, principal point at the image's centre, no distortion.
Camera centred_camera(int width, int height, double f)
{
    Camera k;
    k.width = width;
    k.height = height;
    k.fx = k.fy = f;
    k.cx = (width - 1) / 2.0;
    k.cy = (height - 1) / 2.0;
    return k;
}

// Each ball's place along the bar from ball 0 (mm, signed): the bar is straight.
std::vector<double> bar_offsets(const Wand &wand)
{
    std::vector<double> s(wand.balls.size(), 0);
    auto len = [&](size_t a, size_t b) {
        for (const auto &l : wand.lengths)
            if ((l.a == a && l.b == b) || (l.a == b && l.b == a)) return l.mm;
        return double(NAN);
    };
    s[1] = len(0, 1);
    if (wand.balls.size() == 3) {
        const double l02 = len(0, 2), l12 = len(1, 2);
        s[2] = std::fabs(std::fabs(s[1] - l02) - l12) < std::fabs(s[1] + l02 - l12) ? l02 : -l02;
    }
    return s;
}

// The unit-radius centre of a sphere in a camera (K, distortion): the cone of its undistorted outline,
// the direction over the sine of its half-angle. false when the outline fits no cone.
bool unit_centre(const std::vector<std::array<double, 2>> &edge, const Camera &cam, Eigen::Vector3d &C)
{
    std::vector<double> xs, ys;
    const double d[4] = {cam.dist[0], cam.dist[1], cam.dist[2], cam.dist[3]};
    for (const auto &e : edge) {
        double x, y;
        lens::undistort(d, cam.dist[4], (e[0] - cam.cx) / cam.fx, (e[1] - cam.cy) / cam.fy, x, y);
        xs.push_back(x);
        ys.push_back(y);
    }
    double xc, yc, sa;
    std::array<double, 3> dir;
    if (!cone_fit_d(xs, ys, xc, yc, sa, dir) || !(sa > 0) || !(dir[2] > 0)) return false;
    C = Eigen::Vector3d(dir[0], dir[1], dir[2]) / sa;
    return true;
}

// Names the balls among one camera's spheres of one frame through match_wand (unit centres scaled by each
// ball's radius); ball indices into obs[idx[k]].ball. Returns match_wand's result.
WandMatch name_by_radius(const Wand &wand, const std::vector<Eigen::Vector3d> &unit,
                         const std::vector<bool> &ok)
{
    std::vector<SphereOut> sp(unit.size());
    for (size_t k = 0; k < unit.size(); k++) {
        sp[k].has_3d = ok[k];
        sp[k].flags = ok[k] ? 0 : BC_FLAG_NO_CENTER;
        sp[k].center_mm = {unit[k](0), unit[k](1), unit[k](2)};
    }
    return match_wand(wand, sp);
}

WandSolve::WandSolve(const WandSession &s_, const WandCalOptions &o, const std::vector<WandObs> &ob)
    : s(s_), opt(o), obs(ob)
{
    by_frame.resize(s.frames.size());
    for (size_t k = 0; k < obs.size(); k++) {
        if (obs[k].frame >= s.frames.size() || obs[k].cam >= s.cameras.size())
            throw std::logic_error("calibrate_wand: an observation out of range");
        by_frame[obs[k].frame].push_back(k);
    }
    cams.resize(s.cameras.size());
    pos.assign(s.frames.size(), {NAN, NAN, NAN});
    dir.assign(s.frames.size(), {NAN, NAN, NAN});
    frame_ok.assign(s.frames.size(), false);
    frame_why.assign(s.frames.size(), "");
    use.assign(obs.size(), false);
    obs_why.assign(obs.size(), "");
    offs = bar_offsets(s.wand);
    if (o.stage && !o.centres_only) {
        stage = o.stage;
        if (stage->views.size() != s.cameras.size())
            throw std::logic_error("calibrate_wand: stage views are per WAND.json camera");
        for (const auto &v : stage->views) {
            stage_use.emplace_back(v.size(), true);
            stage_why.emplace_back(v.size(), "");
        }
    }
}

void WandSolve::name_by_radii()
{
    for (size_t f = 0; f < s.frames.size(); f++)
        for (size_t i = 0; i < s.cameras.size(); i++) {
            std::vector<size_t> idx;
            for (size_t k : by_frame[f])
                if (obs[k].cam == i) idx.push_back(k);
            if (idx.size() < s.wand.balls.size()) continue; // named after the first solve
            std::vector<Eigen::Vector3d> u(idx.size());
            std::vector<bool> ok(idx.size());
            const Camera c = camera(i);
            for (size_t q = 0; q < idx.size(); q++) ok[q] = unit_centre(obs[idx[q]].edge, c, u[q]);
            const WandMatch m = name_by_radius(s.wand, u, ok);
            if (!m.found || m.rms_error_mm > 0.2 * s.wand.lengths[0].mm) continue;
            for (size_t b = 0; b < m.sphere.size(); b++) obs[idx[size_t(m.sphere[b])]].ball = int(b);
        }
}

// The rig's start: each camera's f (from the bar's length or the absolute conic), the sightings' centres,
// the cameras' poses chained from camera 0, the bars, and the stage. Over 80 lines on purpose: the steps in
// order, each on the last one's results. Returns the notes on how each camera started.
std::string WandSolve::start(bool iac_first)
{
    std::string note;
    for (size_t i = 0; i < s.cameras.size(); i++) {
        const WandSession::Cam &c = s.cameras[i];
        int used = 0;
        double k1 = 0;
        const double fl = f_from_length(s.wand, c, obs, by_frame, i, &used, &k1);
        std::vector<SphereView> views;
        for (const auto &o : obs)
            if (o.cam == i && views.size() < 60) views.push_back({{0, 0, 0}, o.edge, o.ecx, o.ecy, ""});
        const IacResult iac = iac_intrinsics(views, c.width, c.height);
        double f = fl;
        std::string how;
        char buf[300];
        if (iac_first && iac.ok) {
            f = iac.cam.fx;
            std::snprintf(buf, sizeof buf,
                          "%s: f %.1f px from the absolute conic (the bar's length gave %.1f px, from which "
                          "the solve fitted worse)",
                          c.name.c_str(), f, fl);
            how = buf;
        } else if (fl > 0) {
            std::snprintf(buf, sizeof buf, "%s: f %.1f px and k1 %.2f from the bar's length over %d frames%s",
                          c.name.c_str(), fl, k1, used, iac.ok ? "" : " (the absolute conic gave none)");
            cams[i].d[0] = k1;
            how = buf;
            if (iac.ok) {
                std::snprintf(buf, sizeof buf, " (the absolute conic: %.1f px)", iac.cam.fx);
                how += buf;
            }
        } else if (c.f_guess > 0) {
            f = c.f_guess;
            how = c.name + ": f_guess (fewer than 5 frames show the whole bar)";
        } else if (iac.ok) {
            f = iac.cam.fx;
            std::snprintf(buf, sizeof buf,
                          "%s: f %.1f px from the absolute conic (fewer than 5 frames show "
                          "the whole bar)",
                          c.name.c_str(), f);
            how = buf;
        } else
            input_error(c.name, "no start: fewer than 5 frames show the whole bar, the absolute conic gives "
                                "none (" +
                                    iac.why + "), and WAND.json gives no f_guess");
        cams[i].in[0] = cams[i].in[1] = f;
        cams[i].in[2] = (c.width - 1) / 2.0;
        cams[i].in[3] = (c.height - 1) / 2.0;
        if (stage && stage->views[i].size() >= 6) { // the stage's DLT is the better start
            std::array<double, 3> rv, tv;
            const Camera k = dlt_init(stage->views[i], c.width, c.height, &rv, &tv, c.name);
            cams[i].in[0] = k.fx;
            cams[i].in[1] = k.fy;
            cams[i].in[2] = k.cx;
            cams[i].in[3] = k.cy;
            cams[i].d[0] = 0;
            std::snprintf(buf, sizeof buf,
                          "%s: the DLT on its %zu stage positions' ellipse centres (f %.1f px)",
                          c.name.c_str(), stage->views[i].size(), k.fx);
            how = buf;
            stage_dlt.push_back({i, {rv, tv}});
        }
        note += (note.empty() ? "" : "; ") + how;
        start_note.push_back(how.substr(c.name.size() + 2));
    }
    start_cams = cams;
    name_by_radii();
    // each named sighting's centre in its camera, mm
    std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> cen; // (frame, ball) -> cam -> C
    for (size_t k = 0; k < obs.size(); k++) {
        if (obs[k].ball < 0) continue;
        Eigen::Vector3d C;
        if (!unit_centre(obs[k].edge, camera(obs[k].cam), C)) continue;
        cen[{obs[k].frame, size_t(obs[k].ball)}][obs[k].cam] =
            C * s.wand.balls[size_t(obs[k].ball)].radius_mm;
    }
    const size_t N = s.cameras.size();
    std::vector<bool> posed(N, false);
    posed[0] = true;
    for (size_t round = 1; round < N; round++) {
        size_t bi = 0, bj = 0, bn = 0;
        for (size_t i = 0; i < N; i++)
            for (size_t j = 0; j < N; j++) {
                if (!posed[i] || posed[j]) continue;
                size_t n = 0;
                for (const auto &e : cen) n += e.second.count(i) && e.second.count(j);
                if (n > bn) bn = n, bi = i, bj = j;
            }
        if (bn < 6) {
            for (size_t j = 0; j < N; j++)
                if (!posed[j])
                    input_error(s.cameras[j].name, "shares fewer than 6 ball sightings with the cameras "
                                                   "already placed: it cannot be placed in the rig");
        }
        std::vector<Eigen::Vector3d> a, b;
        if (s.wand.symmetric()) // the ends' names are arbitrary in each view: the bar's middles
            for (size_t f = 0; f < s.frames.size(); f++) {
                const auto e0 = cen.find({f, 0}), e1 = cen.find({f, 1});
                if (e0 == cen.end() || e1 == cen.end()) continue;
                if (!e0->second.count(bi) || !e0->second.count(bj) || !e1->second.count(bi) ||
                    !e1->second.count(bj))
                    continue;
                a.push_back(0.5 * (e0->second.at(bi) + e1->second.at(bi)));
                b.push_back(0.5 * (e0->second.at(bj) + e1->second.at(bj)));
            }
        else
            for (const auto &e : cen)
                if (e.second.count(bi) && e.second.count(bj)) {
                    a.push_back(e.second.at(bi));
                    b.push_back(e.second.at(bj));
                }
        if (a.size() < 4)
            input_error(s.cameras[bj].name, "shares fewer than 4 frames of the whole bar with the cameras "
                                            "already placed: it cannot be placed in the rig");
        const RigidMotion m = fit_rigid_motion(a, b);
        const Eigen::Matrix3d &R = m.R;
        const Eigen::Vector3d &t = m.t;
        const Eigen::Matrix3d Ri = rotation_matrix(cams[bi].aa);
        const Eigen::Vector3d ti(cams[bi].t[0], cams[bi].t[1], cams[bi].t[2]);
        rotation_vector(R * Ri, cams[bj].aa);
        const Eigen::Vector3d tj = R * ti + t;
        for (int q = 0; q < 3; q++) cams[bj].t[q] = tj(q);
        posed[bj] = true;
    }
    if (s.wand.symmetric()) consistent_ends(cen);
    for (size_t f = 0; f < s.frames.size(); f++) init_bar(f, cen);
    // the stage in the world from the first camera with a DLT: stage -> camera i -> camera 0
    if (stage) {
        if (stage_dlt.empty())
            input_error(s.path, "the stage positions need 6 or more images in one camera for a start");
        const size_t i = stage_dlt[0].first;
        const Eigen::Matrix3d Rsi = rotation_matrix(stage_dlt[0].second.first.data()),
                              Ri = rotation_matrix(cams[i].aa);
        const Eigen::Vector3d tsi(stage_dlt[0].second.second[0], stage_dlt[0].second.second[1],
                                  stage_dlt[0].second.second[2]),
            ti(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
        rotation_vector(Ri.transpose() * Rsi, saa);
        const Eigen::Vector3d tw = Ri.transpose() * (tsi - ti);
        for (int q = 0; q < 3; q++) st[q] = tw(q);
    }
    return note;
}

void WandSolve::consistent_ends(std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen)
{
    auto world = [&](size_t i, const Eigen::Vector3d &C) {
        const Eigen::Vector3d t(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
        return Eigen::Vector3d(rotation_matrix(cams[i].aa).transpose() * (C - t));
    };
    for (size_t f = 0; f < s.frames.size(); f++) {
        const auto e0 = cen.find({f, 0}), e1 = cen.find({f, 1});
        if (e0 == cen.end() || e1 == cen.end()) continue;
        long ref = -1;
        for (size_t i = 0; i < s.cameras.size(); i++) {
            if (!e0->second.count(i) || !e1->second.count(i)) continue;
            if (ref < 0) {
                ref = long(i);
                continue;
            }
            const Eigen::Vector3d r0 = world(size_t(ref), e0->second.at(size_t(ref))),
                                  r1 = world(size_t(ref), e1->second.at(size_t(ref))),
                                  c0 = world(i, e0->second.at(i)), c1 = world(i, e1->second.at(i));
            if ((c0 - r1).norm() + (c1 - r0).norm() < (c0 - r0).norm() + (c1 - r1).norm()) {
                std::swap(e0->second.at(i), e1->second.at(i));
                for (size_t k : by_frame[f])
                    if (obs[k].cam == i && obs[k].ball >= 0) obs[k].ball = 1 - obs[k].ball;
            }
        }
    }
}

void WandSolve::init_bar(size_t f,
                         const std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen)
{
    const size_t nb = s.wand.balls.size();
    std::vector<Eigen::Vector3d> W(nb, Eigen::Vector3d::Zero());
    int n = 0;
    for (size_t i = 0; i < s.cameras.size(); i++) {
        bool all = true;
        for (size_t b = 0; b < nb; b++) {
            const auto it = cen.find({f, b});
            all = all && it != cen.end() && it->second.count(i);
        }
        if (!all) continue;
        const Eigen::Matrix3d R = rotation_matrix(cams[i].aa);
        const Eigen::Vector3d t(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
        for (size_t b = 0; b < nb; b++) W[b] += R.transpose() * (cen.at({f, b}).at(i) - t);
        n++;
    }
    if (!n) {
        frame_why[f] = "no camera named every ball of the bar in it";
        return;
    }
    size_t far = 1;
    for (size_t b = 2; b < nb; b++)
        if (std::fabs(offs[b]) > std::fabs(offs[far])) far = b;
    const Eigen::Vector3d A = W[0] / n, u = ((W[far] - W[0]) / n * (offs[far] > 0 ? 1 : -1)).normalized();
    pos[f] = {A(0), A(1), A(2)};
    dir[f] = {u(0), u(1), u(2)};
    frame_ok[f] = true;
    for (size_t k : by_frame[f]) use[k] = obs[k].ball >= 0;
}

int WandSolve::rename_by_projection()
{
    int changed = 0;
    const size_t nb = s.wand.balls.size();
    for (size_t f = 0; f < s.frames.size(); f++) {
        if (!frame_ok[f]) continue;
        for (size_t i = 0; i < s.cameras.size(); i++) {
            const Camera c = camera(i);
            const std::array<double, 3> rv = {cams[i].aa[0], cams[i].aa[1], cams[i].aa[2]},
                                        tv = {cams[i].t[0], cams[i].t[1], cams[i].t[2]};
            std::vector<std::array<double, 2>> uv;
            std::vector<double> rad;
            for (size_t b = 0; b < nb; b++) {
                const std::array<double, 3> P = ball(f, b);
                uv.push_back(project_center(c, rv, tv, P));
                const Eigen::Vector3d X = rotation_matrix(cams[i].aa) * Eigen::Vector3d(P[0], P[1], P[2]) +
                                          Eigen::Vector3d(tv[0], tv[1], tv[2]);
                rad.push_back(c.fx * s.wand.balls[b].radius_mm / X(2));
            }
            std::vector<size_t> idx;
            for (size_t k : by_frame[f])
                if (obs[k].cam == i) idx.push_back(k);
            std::vector<long> owner(nb, -1);
            std::vector<double> od(nb, INFINITY);
            for (size_t q = 0; q < idx.size(); q++) {
                const WandObs &o = obs[idx[q]];
                for (size_t b = 0; b < nb; b++) {
                    const double e = std::hypot(o.ecx - uv[b][0], o.ecy - uv[b][1]);
                    if (e < rad[b] + 2 && std::fabs(o.radius_px - rad[b]) < 0.35 * rad[b] && e < od[b])
                        od[b] = e, owner[b] = long(q);
                }
            }
            for (size_t q = 0; q < idx.size(); q++) {
                const size_t k = idx[q];
                int now = -1;
                for (size_t b = 0; b < nb; b++)
                    if (owner[b] == long(q)) now = int(b);
                const int was = obs[k].ball;
                if (now != was) {
                    changed++;
                    obs_why[k] =
                        now < 0 ? "near none of the bar's predicted balls: a stray sphere, not used"
                        : was < 0
                            ? "named " + s.wand.balls[size_t(now)].name + " by the first solve's projection"
                            : "renamed " + s.wand.balls[size_t(was)].name + " -> " +
                                  s.wand.balls[size_t(now)].name + " by the first solve's projection";
                }
                obs[k].ball = now;
                if (!obs_rejected_[k]) use[k] = now >= 0;
            }
        }
    }
    return changed;
}

} // namespace wand_detail

} // namespace ballcal
