// Wand calibration (docs/camcal.md "Wand sessions"), its driver: the
// measurement of the frames, the starts (the bar's length across frames, beside
// the absolute conic), naming the balls, the bundle adjustment with the bar's
// lengths as hard constraints, the robust pass that names what it leaves out,
// the free triangulation of each frame, and the cameras' covariance through the
// Schur complement.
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

void measure_wand_image(const Image &img, size_t frame, size_t cam, bc_workspace &ws,
                        std::vector<WandObs> &out)
{
    Params dp;
    dp.correction = "none";
    const bc_params bp = to_fixed(dp);
    const FrameOut fo = detect_float(img, bp, from_fixed(bp), ws);
    for (const auto &sp : fo.spheres) {
        if (!outline_usable(sp)) continue;
        WandObs o;
        o.frame = frame;
        o.cam = cam;
        o.edge = sp.edge;
        o.ecx = sp.ecx;
        o.ecy = sp.ecy;
        o.radius_px = std::sqrt(std::max(0.0, sp.ea * sp.eb));
        o.fit_rms = sp.fit_rms;
        out.push_back(std::move(o));
    }
}

std::vector<WandObs> measure_wand_frames(const WandSession &session,
                                         const std::vector<WandSession::Frame> &frames, bool progress,
                                         SeenImages *seen, const ImageSource *images)
{
    std::vector<WandObs> out;
    Image loaded;
    bc_workspace ws{};
    Progress pr("calibrate-wand: measuring", frames.size(), progress);
    for (size_t f = 0; f < frames.size(); f++) {
        for (size_t i = 0; i < session.cameras.size(); i++) {
            const std::string &path = frames[f].images[i];
            if (path.empty()) continue;
            const Image &img = read_image(images, path, loaded);
            const WandSession::Cam &c = session.cameras[i];
            if (int(img.width) != c.width || int(img.height) != c.height)
                input_error(path, "is " + std::to_string(img.width) + " x " + std::to_string(img.height) +
                                      ", the camera " + c.name + " is " + std::to_string(c.width) + " x " +
                                      std::to_string(c.height));
            const size_t before = out.size();
            measure_wand_image(img, f, i, ws, out);
            if (seen && out.size() > before)
                seen->add(img, path, "frame " + std::to_string(frames[f].id) + ", " + c.name);
        }
        pr.update(f + 1);
    }
    pr.done();
    return out;
}

std::array<double, 3> wand_ball(const WandSession &session, const WandCalResult &result, size_t f, size_t b)
{
    const std::vector<double> offs = bar_offsets(session.wand);
    return {result.bar_pos[f][0] + offs[b] * result.bar_dir[f][0],
            result.bar_pos[f][1] + offs[b] * result.bar_dir[f][1],
            result.bar_pos[f][2] + offs[b] * result.bar_dir[f][2]};
}

namespace
{

// The start from the bar's length first; when its solve explains the outlines
// clearly worse than ellipses do (1.5 times), the absolute conic's start too,
// and the better kept. A start whose solve fails (a camera left with no ball,
// too few frames) gives way to the other; when both fail, both reasons are
// given, and what was tested before the solve (`tested`).
Attempt best_start(const WandSession &session, const std::vector<WandObs> &obs, const WandCalOptions &opts,
                   const std::string &tested)
{
    Attempt at;
    std::string first_error;
    try {
        at = attempt(session, obs, opts, false);
    } catch (const std::runtime_error &e) {
        first_error = e.what();
    }
    if (!first_error.empty() || at.fit_ratio > 1.5) {
        try {
            Attempt b = attempt(session, obs, opts, true);
            if (!first_error.empty() || b.fit_ratio < at.fit_ratio) at = std::move(b);
        } catch (const std::runtime_error &e) {
            if (!first_error.empty())
                input_error(session.path, "no start leads to a solve. From the bar's length: " + first_error +
                                              ". From the absolute conic: " + e.what() +
                                              ". Give each camera an f_guess (px) in WAND.json, or "
                                              "wave the bar through "
                                              "more of the volume and at every depth" +
                                              tested);
        }
    }
    if (at.fit_ratio > 2)
        input_error(session.path, "the solve leaves the outlines at " + sig3(at.fit_ratio) +
                                      " times the rms of their own ellipse fits: from these starts (" +
                                      at.start +
                                      ") it did not find the rig. Give each camera an f_guess (px) in "
                                      "WAND.json, or "
                                      "wave the bar through more of the volume and at every depth" +
                                      tested);
    return at;
}

// More than a fifth of the frames disagreeing with the rest is a wrong wand or
// cameras out of step, not outliers: refused, each frame named with why.
void check_frames_agree(const WandSession &session, const Attempt &at, int rejected_frames)
{
    const WandSolve &w = *at.w;
    if (rejected_frames <= 0.2 * double(at.nframes0)) return;
    std::string list;
    for (size_t f = 0; f < session.frames.size() && list.size() < 4000; f++)
        if (at.frame_rejected[f])
            list += "\n  frame " + std::to_string(session.frames[f].id) + ": " + w.frame_why[f];
    input_error(session.path, std::to_string(rejected_frames) + " of " + std::to_string(at.nframes0) +
                                  " frames disagree with the rest, more than 20 %: "
                                  "check the wand's lengths and "
                                  "radii and the frames' synchronisation" +
                                  list);
}

// The length against the radii: both fix the scale (the radii through each
// ball's apparent size), so a second solve from this one with the length free
// says what the outlines put it at, with its 1 sigma.
void solve_length_free(const WandSession &session, const WandSolve &wand_solve, int used,
                       WandCalResult &result)
{
    WandSolve chk = wand_solve;
    chk.free_length = true;
    chk.length = session.wand.lengths[0].mm;
    Eigen::MatrixXd cv;
    std::vector<std::array<long, 5>> cl;
    chk.solve(&cv, &cl);
    const auto [s2, n] = chk.residual_squares();
    const double dof = double(n) - 15.0 * double(session.cameras.size()) - 5.0 * used - (chk.stage ? 6 : 0);
    result.length_free_mm = chk.length;
    if (cv.size() && chk.length_col >= 0 && dof > 0)
        result.length_free_sigma_mm = std::sqrt(std::max(0.0, s2 / dof * cv(chk.length_col, chk.length_col)));
}

// Every frame (its bar's length error with the length free, whether it was left
// out and why) and every camera's view of it (balls, outline rms, why it was
// left out).
void report_frames(const WandSession &session, const WandSolve &solve,
                   const std::vector<bool> &frame_rejected, WandCalResult &result)
{
    ErrorStats lstat;
    for (size_t f = 0; f < session.frames.size(); f++) {
        WandFrame fr;
        fr.id = session.frames[f].id;
        if (solve.frame_ok[f] || frame_rejected[f])
            fr.length_error_mm =
                free_length_error(session, solve.cams, solve.obs, solve.by_frame[f], solve.use);
        fr.rejected = !solve.frame_ok[f];
        fr.why = solve.frame_why[f];
        if (solve.frame_ok[f] && std::isfinite(fr.length_error_mm)) lstat.add(std::fabs(fr.length_error_mm));
        result.frames.push_back(fr);
        for (size_t i = 0; i < session.cameras.size(); i++) {
            WandView v;
            v.frame = f;
            v.cam = i;
            v.image = session.frames[f].images[i];
            ErrorStats e;
            bool any = false, rej = false;
            std::string why;
            for (size_t k : solve.by_frame[f]) {
                if (solve.obs[k].cam != i) continue;
                any = true;
                if (solve.obs[k].ball >= 0) v.balls++;
                if (solve.obs_rejected_[k]) rej = true;
                if (!solve.obs_why[k].empty() && why.find(solve.obs_why[k]) == std::string::npos)
                    why += (why.empty() ? "" : "; ") + solve.obs_why[k];
                for (double d : solve.obs_dist(k)) e.add(d);
            }
            if (!any && v.image.empty()) continue;
            v.rms_px = e.rms(NAN);
            v.rejected = rej || !solve.frame_ok[f];
            v.why = !solve.frame_ok[f] && !solve.frame_why[f].empty() ? solve.frame_why[f] : why;
            if (!any) v.why = "no sphere measured in it";
            result.views.push_back(v);
        }
    }
    result.length_rms_mm = lstat.rms(0);
}

// The stage's pose with its 1 sigma (from the solve's covariance `cov`), and
// its views used and left out.
void report_stage(const WandSession &session, const WandSolve &solve, const Eigen::MatrixXd &cov, int used,
                  WandCalResult &result)
{
    result.has_stage = true;
    double s2 = 0;
    size_t n = 0;
    for (size_t i = 0; i < session.cameras.size(); i++) {
        double si = 0;
        size_t ni = 0;
        int used_i = 0;
        for (size_t k = 0; k < solve.stage->views[i].size(); k++) {
            if (!solve.stage_use[i][k]) {
                result.stage_rejected.push_back({solve.stage->views[i][k].image, solve.stage_why[i][k]});
                continue;
            }
            used_i++;
            for (double d : solve.stage_dist(i, k)) si += d * d, ni++;
        }
        result.stage_views.push_back(used_i);
        result.stage_rms.push_back(ni ? std::sqrt(si / double(ni)) : NAN);
        s2 += si;
        n += ni;
    }
    for (size_t k = 0; k < solve.obs.size(); k++)
        if (solve.use[k] && solve.frame_ok[solve.obs[k].frame] && solve.obs[k].ball >= 0)
            for (double d : solve.obs_dist(k)) s2 += d * d, n++;
    const double s2r = s2 / std::max(1.0, double(n) - 16.0 * double(session.cameras.size()) - 5.0 * used - 6);
    for (int q = 0; q < 3; q++) {
        result.stage_rvec[size_t(q)] = solve.saa[q];
        result.stage_tvec[size_t(q)] = solve.st[q];
        if (cov.size() && solve.stage_col >= 0) {
            result.stage_rvec_sigma[size_t(q)] =
                std::sqrt(std::max(0.0, s2r * cov(solve.stage_col + q, solve.stage_col + q)));
            result.stage_tvec_sigma[size_t(q)] =
                std::sqrt(std::max(0.0, s2r * cov(solve.stage_col + 3 + q, solve.stage_col + 3 + q)));
        }
    }
}

// Camera i's result: its intrinsics and pose, the outline residuals and their
// coverage of the image, the mean depth of its balls, and its 1 sigma from the
// solve's covariance (cov, col) with the scale's share.
CamCalResult camera_result(const WandSession &session, const WandSolve &solve, size_t i,
                           const Eigen::MatrixXd &cov, const std::vector<std::array<long, 5>> &col,
                           const ceres::Solver::Summary &sum, const WandCalOptions &opts, int used,
                           double scale_sigma_rel)
{
    const size_t N = session.cameras.size();
    const WandCam &c = solve.cams[i];
    CamCalResult cr;
    cr.name = session.cameras[i].name;
    cr.cam = solve.camera(i);
    cr.rvec = {c.aa[0], c.aa[1], c.aa[2]};
    cr.tvec = {c.t[0], c.t[1], c.t[2]};
    cr.edge_blur = opts.centres_only ? NAN : c.eb;
    std::vector<double> dist;
    double zsum = 0;
    int zn = 0;
    Coverage &cv = cr.coverage;
    for (size_t k = 0; k < solve.obs.size(); k++) {
        if (solve.obs[k].cam != i || !solve.use[k] || !solve.frame_ok[solve.obs[k].frame] ||
            solve.obs[k].ball < 0)
            continue;
        cr.spheres++;
        const std::vector<double> dk = solve.obs_dist(k);
        for (size_t q = 0; q < dk.size(); q++) {
            dist.push_back(dk[q]);
            cv.add(opts.centres_only ? solve.obs[k].ecx : solve.obs[k].edge[q][0],
                   opts.centres_only ? solve.obs[k].ecy : solve.obs[k].edge[q][1], dk[q],
                   session.cameras[i].width, session.cameras[i].height);
        }
        cv.seen.push_back({solve.obs[k].ecx, solve.obs[k].ecy});
        const std::array<double, 3> P = solve.ball(solve.obs[k].frame, size_t(solve.obs[k].ball));
        const Eigen::Vector3d X = rotation_matrix(c.aa) * Eigen::Vector3d(P[0], P[1], P[2]) +
                                  Eigen::Vector3d(c.t[0], c.t[1], c.t[2]);
        zsum += X(2);
        zn++;
    }
    const std::string cw = cv.finish("ball", "wave the bar through them");
    if (!cw.empty()) cr.warnings.push_back(cw);
    ErrorStats e;
    for (double d : dist) e.add(d);
    cr.worst = std::max(cr.worst, e.worst);
    cr.points = e.n;
    cr.rms = e.rms(0);
    cr.outliers = dist.empty() ? 0 : count_outliers(dist);
    cr.mean_depth_mm = zn ? zsum / zn : 0;
    cr.names = kParamNames;
    cr.values = {c.in[0], c.in[1], c.in[2], c.in[3], c.d[0], c.d[1], c.d[2],
                 c.d[3],  c.aa[0], c.aa[1], c.aa[2], c.t[0], c.t[1], c.t[2]};
    cr.sigma.assign(14, NAN);
    if (sum.termination_type != ceres::CONVERGENCE)
        cr.warnings.push_back("bundle adjustment: " + sum.message);
    // the residual variance: one degree of freedom per point (centres: two), less
    // this camera's share
    const double dof = double(dist.size()) * (opts.centres_only ? 2 : 1) - 14 - 5.0 * used / double(N);
    const double s2r = e.sum2 / std::max(1.0, dof);
    if (cov.size()) {
        Eigen::Matrix<double, 14, 14> c14;
        double veb;
        camera_block(cov, col[i], c14, veb);
        // the scale's share: every translation scales with the wand's length
        const Eigen::Vector3d t(c.t[0], c.t[1], c.t[2]);
        c14.block<3, 3>(11, 11) += (scale_sigma_rel * scale_sigma_rel / s2r) * t * t.transpose();
        set_uncertainty(cr, c14, veb, s2r);
    }
    cr.init = solve.start_cams[i].camera(session.cameras[i]);
    cr.init_note = solve.start_note[i];
    return cr;
}

// The length the outlines imply (the length free) against the one given: its
// distance in sigmas, with the solve's 1 sigma, the stated one and the outline
// model's bias on the scale combined; refused beyond kLengthRefuseSigmas, a
// warning beyond kLengthWarnSigmas.
void check_length(const WandSession &session, WandCalResult &result)
{
    const Wand::Length &l = session.wand.lengths[0];
    const double d = result.length_free_mm - l.mm;
    result.length_check_sigma_mm =
        std::sqrt(result.length_free_sigma_mm * result.length_free_sigma_mm + l.sigma_mm * l.sigma_mm +
                  (kLengthModelSigma * l.mm) * (kLengthModelSigma * l.mm));
    result.length_sigmas = std::fabs(d) / result.length_check_sigma_mm;
    auto g = [](double v) {
        char b[40];
        std::snprintf(b, sizeof b, "%.6g", v);
        return std::string(b);
    };
    char buf[1200];
    std::snprintf(buf, sizeof buf,
                  "wand.lengths[0]: the bar's length, %s mm (sigma_mm %s), and the balls' "
                  "radii (%s %s mm, "
                  "%s %s mm) disagree: with the length free the outlines put the centres "
                  "%s mm apart "
                  "(%+.3g %%), %.3g sigma from %s mm (1 sigma %s mm: the solve's, the "
                  "stated one and "
                  "%.3g %% for the outline model's scale)",
                  g(l.mm).c_str(), g(l.sigma_mm).c_str(), session.wand.balls[l.a].name.c_str(),
                  g(session.wand.balls[l.a].radius_mm).c_str(), session.wand.balls[l.b].name.c_str(),
                  g(session.wand.balls[l.b].radius_mm).c_str(),
                  value_pm(result.length_free_mm, result.length_free_sigma_mm).c_str(), 100 * d / l.mm,
                  result.length_sigmas, g(l.mm).c_str(), sig3(result.length_check_sigma_mm).c_str(),
                  100 * kLengthModelSigma);
    if (result.length_sigmas > kLengthRefuseSigmas)
        input_error(session.path, std::string(buf) + "; refused beyond " + g(kLengthRefuseSigmas) +
                                      " sigma: held at a wrong length the solve bends f, the principal "
                                      "points and "
                                      "the poses to fit it. Measure the bar again, or check the radii");
    if (result.length_sigmas > kLengthWarnSigmas)
        result.length_warning = std::string(buf) + " (over " + g(kLengthWarnSigmas) +
                                " sigma: check the bar's length and the radii)";
}

// A camera is accepted when its outlines are left under max_rms_px, the solve
// has a covariance and f is known to 1 % (1 sigma); else refused by name, with
// what to do.
void accept_cameras(const WandCalResult &result, const Eigen::MatrixXd &cov, const WandCalOptions &opts)
{
    for (const CamCalResult &cr : result.cams) {
        if (!(cr.rms <= opts.max_rms_px))
            input_error(cr.name, "the outlines are left at " + sig3(cr.rms) +
                                     " px rms by the wand solve (over " + sig3(opts.max_rms_px) +
                                     " px): check the wand's radii and lengths, and that the "
                                     "cameras' frames are synchronised");
        if (cov.size() == 0)
            input_error(cr.name, "the wand's frames do not determine the cameras "
                                 "(the covariance of the solve is "
                                 "rank-deficient): wave the bar through the whole "
                                 "volume, at every depth and "
                                 "orientation");
        if (!(cr.sigma[0] <= 0.01 * cr.cam.fx))
            input_error(cr.name, "the wand's frames determine the focal length only to " + sig3(cr.sigma[0]) +
                                     " px (1 sigma; at most 1 % of f): wave the bar through "
                                     "more of the volume");
    }
}

} // namespace

WandCalResult calibrate_wand(const WandSession &session, const std::vector<WandObs> &obs,
                             const WandCalOptions &opts)
{
    if (session.wand.balls.size() != 2)
        input_error(session.path, "a three-ball wand: calibrate-wand solves two-ball "
                                  "bars only (sphere detect --wand "
                                  "names a three-ball wand's balls)");
    // The likely causes of a session that cannot start, tested on the data first
    // (a second or so): the length against the radii, each radius, f_guess, a
    // camera out of step. One the data points at is refused by name before any
    // solve.
    WandStartCheck pre;
    if (!opts.centres_only) {
        pre = check_wand_start(session, obs);
        if (!pre.cause.empty()) input_error(session.path, pre.cause + " (tested before the solve)");
    }
    std::string tested;
    for (const auto &t : pre.tests) tested += (tested.empty() ? "" : "; ") + t;
    if (!tested.empty())
        tested = ". Tested before the solve, none decisive (a factor 3 % or more "
                 "from 1 that every camera's "
                 "views fit at under half the error as given, a camera out of "
                 "step, f_guess): " +
                 tested;
    Attempt at = best_start(session, obs, opts, tested);
    WandSolve &w = *at.w;
    WandCalResult r;
    r.start_tests = pre.tests;
    r.start = at.start;
    r.renamed = at.renamed;
    int used = 0, rejected_frames = 0;
    for (size_t f = 0; f < session.frames.size(); f++) {
        used += w.frame_ok[f];
        rejected_frames += at.frame_rejected[f];
    }
    check_frames_agree(session, at, rejected_frames);
    Eigen::MatrixXd cov;
    std::vector<std::array<long, 5>> col;
    const ceres::Solver::Summary sum = w.solve(&cov, &col);
    if (!opts.centres_only && session.wand.balls.size() == 2 && cov.size())
        solve_length_free(session, w, used, r);
    r.frames_used = used;
    r.bar_pos = w.pos;
    r.bar_dir = w.dir;
    // scale: 1 sigma of the lengths combined
    double inf = 0;
    for (const auto &l : session.wand.lengths)
        if (l.sigma_mm > 0) inf += (l.mm / l.sigma_mm) * (l.mm / l.sigma_mm);
    r.scale_sigma_rel = inf > 0 ? 1 / std::sqrt(inf) : 0;
    report_frames(session, w, at.frame_rejected, r);
    if (w.stage) report_stage(session, w, cov, used, r);
    for (size_t i = 0; i < session.cameras.size(); i++)
        r.cams.push_back(camera_result(session, w, i, cov, col, sum, opts, used, r.scale_sigma_rel));
    if (std::isfinite(r.length_free_sigma_mm)) check_length(session, r);
    accept_cameras(r, cov, opts);
    return r;
}

WandAxis wand_axis(const WandSession &session, const WandCalResult &result, int frame1, int frame2)
{
    auto frame = [&](int id) {
        for (size_t f = 0; f < session.frames.size(); f++)
            if (session.frames[f].id == id) {
                if (result.frames[f].rejected || !std::isfinite(result.bar_pos[f][0]))
                    input_error(session.path,
                                "--axis: frame " + std::to_string(id) + " is not in the solve (" +
                                    (result.frames[f].why.empty() ? "no bar pose" : result.frames[f].why) +
                                    ")");
                return f;
            }
        input_error(session.path, "--axis: no frame " + std::to_string(id));
        return size_t(0);
    };
    const size_t f1 = frame(frame1), f2 = frame(frame2);
    auto P = [&](size_t f, size_t b) {
        const auto p = wand_ball(session, result, f, b);
        return Eigen::Vector3d(p[0], p[1], p[2]);
    };
    WandAxis a;
    a.origin = P(f1, 0);
    const Eigen::Vector3d ex = (P(f1, 1) - a.origin).normalized(), p = P(f2, 0) - a.origin;
    const Eigen::Vector3d q = p - p.dot(ex) * ex;
    if (!(q.norm() > 0.05 * p.norm()) || !(q.norm() > 1.0))
        input_error(session.path, "--axis: frame " + std::to_string(frame2) +
                                      "'s ball A is in line with frame " + std::to_string(frame1) +
                                      "'s bar (within 1 mm): it does not set the floor's plane");
    const Eigen::Vector3d ey = q.normalized(), ez = ex.cross(ey);
    a.R.row(0) = ex.transpose();
    a.R.row(1) = ey.transpose();
    a.R.row(2) = ez.transpose();
    for (const CamCalResult &c : result.cams) {
        const Eigen::Matrix3d Ri = rotation_matrix(c.rvec.data()) * a.R.transpose();
        const Eigen::Vector3d ti =
            rotation_matrix(c.rvec.data()) * a.origin + Eigen::Vector3d(c.tvec[0], c.tvec[1], c.tvec[2]);
        double aa[3];
        rotation_vector(Ri, aa);
        a.rvec.push_back({aa[0], aa[1], aa[2]});
        a.tvec.push_back({ti(0), ti(1), ti(2)});
    }
    return a;
}

std::vector<WandFrame> check_wand_frames(const WandSession &session, const WandCalResult &result,
                                         const std::vector<WandObs> &obs0, size_t nframes)
{
    std::vector<WandObs> obs = obs0;
    std::vector<WandCam> cams(session.cameras.size());
    for (size_t i = 0; i < cams.size(); i++) {
        const Camera &c = result.cams[i].cam;
        cams[i].in[0] = c.fx;
        cams[i].in[1] = c.fy;
        cams[i].in[2] = c.cx;
        cams[i].in[3] = c.cy;
        for (int q = 0; q < 4; q++) cams[i].d[q] = c.dist[size_t(q)];
        cams[i].k3 = c.dist[4];
        for (int q = 0; q < 3; q++)
            cams[i].aa[q] = result.cams[i].rvec[size_t(q)], cams[i].t[q] = result.cams[i].tvec[size_t(q)];
    }
    std::vector<std::vector<size_t>> by_frame(nframes);
    for (size_t k = 0; k < obs.size(); k++)
        if (obs[k].frame < nframes) by_frame[obs[k].frame].push_back(k);
    std::vector<WandFrame> out;
    const std::vector<bool> use(obs.size(), true);
    for (size_t f = 0; f < nframes; f++) {
        // names by the radii through each calibrated camera
        for (size_t i = 0; i < session.cameras.size(); i++) {
            std::vector<size_t> idx;
            for (size_t k : by_frame[f])
                if (obs[k].cam == i) idx.push_back(k);
            std::vector<Eigen::Vector3d> u(idx.size());
            std::vector<bool> ok(idx.size());
            for (size_t q = 0; q < idx.size(); q++)
                ok[q] = unit_centre(obs[idx[q]].edge, result.cams[i].cam, u[q]);
            const WandMatch m = name_by_radius(session.wand, u, ok);
            if (!m.found || (m.ambiguous && !session.wand.symmetric())) continue;
            for (size_t b = 0; b < m.sphere.size(); b++) obs[idx[size_t(m.sphere[b])]].ball = int(b);
        }
        // a symmetric bar: each camera's ends paired with the first camera's by the
        // rays' distances
        if (session.wand.symmetric()) {
            auto ray = [&](size_t k, Eigen::Vector3d &o, Eigen::Vector3d &d) {
                Eigen::Vector3d C;
                const size_t i = obs[k].cam;
                if (!unit_centre(obs[k].edge, result.cams[i].cam, C)) return false;
                const Eigen::Matrix3d R = rotation_matrix(cams[i].aa);
                o = -R.transpose() * Eigen::Vector3d(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
                d = R.transpose() * C.normalized();
                return true;
            };
            auto gap = [&](size_t ka, size_t kb) {
                Eigen::Vector3d oa, da, ob, db;
                if (!ray(ka, oa, da) || !ray(kb, ob, db)) return 1e9;
                const Eigen::Vector3d n = da.cross(db);
                return n.norm() > 1e-12 ? std::fabs((ob - oa).dot(n)) / n.norm() : (ob - oa).cross(da).norm();
            };
            std::vector<std::array<long, 2>> ends(session.cameras.size(), {-1, -1});
            for (size_t k : by_frame[f])
                if (obs[k].ball >= 0) ends[obs[k].cam][size_t(obs[k].ball)] = long(k);
            long ref = -1;
            for (size_t i = 0; i < ends.size(); i++) {
                if (ends[i][0] < 0 || ends[i][1] < 0) continue;
                if (ref < 0) {
                    ref = long(i);
                    continue;
                }
                const auto &e = ends[size_t(ref)];
                const double same = gap(size_t(e[0]), size_t(ends[i][0])) +
                                    gap(size_t(e[1]), size_t(ends[i][1])),
                             swapped = gap(size_t(e[0]), size_t(ends[i][1])) +
                                       gap(size_t(e[1]), size_t(ends[i][0]));
                if (swapped < same) {
                    obs[size_t(ends[i][0])].ball = 1;
                    obs[size_t(ends[i][1])].ball = 0;
                }
            }
        }
        WandFrame fr;
        fr.id = session.check_frames.size() > f ? session.check_frames[f].id : int(f);
        fr.length_error_mm = free_length_error(session, cams, obs, by_frame[f], use);
        if (!std::isfinite(fr.length_error_mm)) fr.why = "a ball was named in fewer than two cameras";
        out.push_back(fr);
    }
    return out;
}

} // namespace ballcal
