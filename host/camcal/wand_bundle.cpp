// The wand calibration's bundle adjustment (camcal/wand_solve.h): every camera's K, distortion and pose and
// every frame's bar pose fitted on the outline points (the exact sphere model), the bar's lengths holding as
// hard constraints, stage-known positions beside them; the residuals; the free triangulation of a frame's
// bar; the cameras' covariance through the Schur complement; and one attempt from a start with its robust
// passes.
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

// One outline point of ball b in one frame: the ball's centre is ball 0's (pos) plus s along the bar's unit
// direction (dir, on the sphere manifold), and the residual is OutlineCost's.
struct WandOutlineCost {
    double u, v, radius_mm, s;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *pos,
                    const T *dir, T *res) const
    {
        const T P[3] = {pos[0] + T(s) * dir[0], pos[1] + T(s) * dir[1], pos[2] + T(s) * dir[2]};
        return OutlineCost{u, v, radius_mm}.eval(T(radius_mm), in, d, k3, eb, aa, t, P, res);
    }
};

// The same with the bar's length free (a parameter, len): the check of the length against the radii. Ball
// b's centre is ball 0's plus len times `frac` (its place along the bar over the first length) along dir.
struct WandOutlineCostFreeLength {
    double u, v, radius_mm, frac;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *pos,
                    const T *dir, const T *len, T *res) const
    {
        const T sb = T(frac) * len[0];
        const T P[3] = {pos[0] + sb * dir[0], pos[1] + sb * dir[1], pos[2] + sb * dir[2]};
        return OutlineCost{u, v, radius_mm}.eval(T(radius_mm), in, d, k3, eb, aa, t, P, res);
    }
};

// One outline point of a sphere at a stage-known position P (stage frame, mm): the stage's pose in the world
// (saa, st: stage -> camera 0) carries it to the world, and the residual is OutlineCost's.
struct StageOutlineCost {
    double u, v, radius_mm, P[3];
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *saa,
                    const T *st, T *res) const
    {
        const T Ps[3] = {T(P[0]), T(P[1]), T(P[2])};
        T Pw[3];
        ceres::AngleAxisRotatePoint(saa, Ps, Pw);
        for (int k = 0; k < 3; k++) Pw[k] += st[k];
        return OutlineCost{u, v, radius_mm}.eval(T(radius_mm), in, d, k3, eb, aa, t, Pw, res);
    }
};

// The anchor method's residual: the ball's centre projected (pinhole and distortion) minus its ellipse
// centre, px: what easyWand and OpenLPT fit.
struct WandCentreCost {
    double u, v, s;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *aa, const T *t, const T *pos, const T *dir,
                    T *res) const
    {
        const T P[3] = {pos[0] + T(s) * dir[0], pos[1] + T(s) * dir[1], pos[2] + T(s) * dir[2]};
        T C[3];
        ceres::AngleAxisRotatePoint(aa, P, C);
        for (int k = 0; k < 3; k++) C[k] += t[k];
        T xd, yd;
        lens::distort(d, k3[0], C[0] / C[2], C[1] / C[2], xd, yd);
        res[0] = in[0] * xd + in[2] - T(u);
        res[1] = in[1] * yd + in[3] - T(v);
        return true;
    }
};

// The point nearest, in least squares, to rays o_k + s d_k (d unit); false for fewer than two rays or rays
// too near parallel.
bool triangulate(const std::vector<Eigen::Vector3d> &o, const std::vector<Eigen::Vector3d> &d,
                 Eigen::Vector3d &X)
{
    if (o.size() < 2) return false;
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < o.size(); k++) {
        const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d[k] * d[k].transpose();
        A += P;
        b += P * o[k];
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(A);
    if (!(es.eigenvalues()(0) > 1e-6 * es.eigenvalues()(2))) return false;
    X = A.ldlt().solve(b);
    return true;
}

} // namespace

namespace wand_detail
{

// Free triangulation of each ball in one frame from the calibrated cameras' centre rays (the cone axes of
// the undistorted outlines); the first length's error, mm (NAN when a ball has fewer than two rays).
double free_length_error(const WandSession &session, const std::vector<WandCam> &cams,
                         const std::vector<WandObs> &obs, const std::vector<size_t> &idx,
                         const std::vector<bool> &use)
{
    const size_t nb = session.wand.balls.size();
    std::vector<std::vector<Eigen::Vector3d>> o(nb), d(nb);
    for (size_t k : idx) {
        const WandObs &ob = obs[k];
        if (ob.ball < 0 || !use[k]) continue;
        Eigen::Vector3d C;
        if (!unit_centre(ob.edge, cams[ob.cam].camera(session.cameras[ob.cam]), C)) continue;
        const Eigen::Matrix3d R = rotation_matrix(cams[ob.cam].aa);
        const Eigen::Vector3d t(cams[ob.cam].t[0], cams[ob.cam].t[1], cams[ob.cam].t[2]);
        o[size_t(ob.ball)].push_back(-R.transpose() * t);
        d[size_t(ob.ball)].push_back(R.transpose() * C.normalized());
    }
    const Wand::Length &l = session.wand.lengths[0];
    Eigen::Vector3d A, B;
    if (!triangulate(o[l.a], d[l.a], A) || !triangulate(o[l.b], d[l.b], B)) return NAN;
    return (A - B).norm() - l.mm;
}

// The covariance of the cameras' blocks, the frames' blocks eliminated (Schur complement): J'J over
// [cameras | frames] is [[A, B], [B', D]] with D block-diagonal, one block per frame, so the cameras'
// covariance is (A - B D^-1 B')^-1. Columns scaled to unit norm first, as scaled_covariance does; empty
// when the reduced matrix's reciprocal condition is under 1e-14.
Eigen::MatrixXd schur_covariance(ceres::Problem &prob, const std::vector<double *> &cam_blocks,
                                 const std::vector<std::vector<double *>> &frame_blocks)
{
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = cam_blocks;
    long nc = 0;
    for (double *b : cam_blocks) nc += prob.ParameterBlockTangentSize(b);
    std::vector<long> group; // per column past nc: its frame group
    std::vector<long> g0;    // per group: its first column
    for (size_t g = 0; g < frame_blocks.size(); g++) {
        g0.push_back(nc + long(group.size()));
        for (double *b : frame_blocks[g]) {
            eo.parameter_blocks.push_back(b);
            for (int q = 0; q < prob.ParameterBlockTangentSize(b); q++) group.push_back(long(g));
        }
    }
    ceres::CRSMatrix J;
    if (!prob.Evaluate(eo, nullptr, nullptr, nullptr, &J)) return {};
    const size_t G = frame_blocks.size();
    std::vector<long> gsz(G, 0);
    for (long g : group) gsz[size_t(g)]++;
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(nc, nc);
    std::vector<Eigen::MatrixXd> B(G), D(G);
    for (size_t g = 0; g < G; g++) {
        B[g] = Eigen::MatrixXd::Zero(nc, gsz[g]);
        D[g] = Eigen::MatrixXd::Zero(gsz[g], gsz[g]);
    }
    for (int r = 0; r < J.num_rows; r++) {
        const int a0 = J.rows[size_t(r)], a1 = J.rows[size_t(r) + 1];
        for (int a = a0; a < a1; a++) {
            const long ca = J.cols[size_t(a)];
            const double va = J.values[size_t(a)];
            for (int b = a0; b < a1; b++) {
                const long cb = J.cols[size_t(b)];
                const double v = va * J.values[size_t(b)];
                if (ca < nc && cb < nc)
                    A(ca, cb) += v;
                else if (ca < nc) {
                    const size_t g = size_t(group[size_t(cb - nc)]);
                    B[g](ca, cb - g0[g]) += v;
                } else if (cb >= nc) {
                    const size_t g = size_t(group[size_t(ca - nc)]);
                    if (size_t(group[size_t(cb - nc)]) == g) D[g](ca - g0[g], cb - g0[g]) += v;
                }
            }
        }
    }
    Eigen::VectorXd sa(nc);
    for (long q = 0; q < nc; q++) {
        if (!(A(q, q) > 0)) return {};
        sa[q] = 1 / std::sqrt(A(q, q));
    }
    Eigen::MatrixXd S = sa.asDiagonal() * A * sa.asDiagonal();
    for (size_t g = 0; g < G; g++) {
        Eigen::VectorXd sd(gsz[g]);
        for (long q = 0; q < gsz[g]; q++) {
            if (!(D[g](q, q) > 0)) return {};
            sd[q] = 1 / std::sqrt(D[g](q, q));
        }
        const Eigen::MatrixXd Bs = sa.asDiagonal() * B[g] * sd.asDiagonal(),
                              Ds = sd.asDiagonal() * D[g] * sd.asDiagonal();
        const Eigen::LDLT<Eigen::MatrixXd> ld(Ds);
        if (ld.info() != Eigen::Success || !(ld.vectorD().minCoeff() > 1e-14 * ld.vectorD().maxCoeff()))
            return {};
        S -= Bs * ld.solve(Bs.transpose());
    }
    return scaled_inverse(0.5 * (S + S.transpose()), sa);
}

std::pair<double, size_t> WandSolve::residual_squares() const
{
    double s2 = 0;
    size_t n = 0;
    for (size_t k = 0; k < obs.size(); k++)
        if (use[k] && obs[k].ball >= 0 && frame_ok[obs[k].frame])
            for (double d : obs_dist(k)) s2 += d * d, n++;
    if (stage)
        for (size_t i = 0; i < cams.size(); i++)
            for (size_t k = 0; k < stage->views[i].size(); k++)
                if (stage_use[i][k])
                    for (double d : stage_dist(i, k)) s2 += d * d, n++;
    return {s2, n};
}

std::array<double, 3> WandSolve::ball(size_t f, size_t b) const
{
    const double sb = free_length && offs[b] != 0 ? offs[b] / offs[1] * length : offs[b];
    return {pos[f][0] + sb * dir[f][0], pos[f][1] + sb * dir[f][1], pos[f][2] + sb * dir[f][2]};
}

ceres::Solver::Summary WandSolve::solve(Eigen::MatrixXd *cov, std::vector<std::array<long, 5>> *col,
                             bool fix_lens)
{
    // a frame whose views show one ball alone leaves the bar's direction free: it leaves the solve
    for (size_t f = 0; f < s.frames.size(); f++) {
        if (!frame_ok[f]) continue;
        std::vector<bool> seen(s.wand.balls.size(), false);
        for (size_t k : by_frame[f])
            if (use[k] && obs[k].ball >= 0) seen[size_t(obs[k].ball)] = true;
        if (std::count(seen.begin(), seen.end(), true) < 2) {
            frame_ok[f] = false;
            frame_why[f] =
                "fewer than two of the bar's balls are named in its views: its direction is free";
        }
    }
    ceres::Problem prob;
    std::vector<bool> in_prob(s.frames.size(), false);
    for (size_t k = 0; k < obs.size(); k++) {
        if (!use[k] || obs[k].ball < 0 || !frame_ok[obs[k].frame]) continue;
        WandCam &c = cams[obs[k].cam];
        const size_t f = obs[k].frame;
        const double sb = offs[size_t(obs[k].ball)];
        if (opt.centres_only)
            prob.AddResidualBlock(new ceres::AutoDiffCostFunction<WandCentreCost, 2, 4, 4, 1, 3, 3, 3, 3>(
                                      new WandCentreCost{obs[k].ecx, obs[k].ecy, sb}),
                                  new ceres::HuberLoss(1.0), c.in, c.d, &c.k3, c.aa, c.t, pos[f].data(),
                                  dir[f].data());
        else if (free_length && sb != 0) {
            const double radius_mm = s.wand.balls[size_t(obs[k].ball)].radius_mm;
            for (const auto &e : obs[k].edge)
                prob.AddResidualBlock(new ceres::AutoDiffCostFunction<WandOutlineCostFreeLength, 2, 4, 4,
                                                                      1, 1, 3, 3, 3, 3, 1>(
                                          new WandOutlineCostFreeLength{e[0], e[1], radius_mm, sb / offs[1]}),
                                      new ceres::HuberLoss(1.0), c.in, c.d, &c.k3, &c.eb, c.aa, c.t,
                                      pos[f].data(), dir[f].data(), &length);
        } else {
            const double radius_mm = s.wand.balls[size_t(obs[k].ball)].radius_mm;
            for (const auto &e : obs[k].edge)
                prob.AddResidualBlock(
                    new ceres::AutoDiffCostFunction<WandOutlineCost, 2, 4, 4, 1, 1, 3, 3, 3, 3>(
                        new WandOutlineCost{e[0], e[1], radius_mm, sb}),
                    new ceres::HuberLoss(1.0), c.in, c.d, &c.k3, &c.eb, c.aa, c.t, pos[f].data(),
                    dir[f].data());
        }
        if (!in_prob[f]) {
            prob.SetManifold(dir[f].data(), new ceres::SphereManifold<3>());
            in_prob[f] = true;
        }
    }
    if (stage)
        for (size_t i = 0; i < cams.size(); i++)
            for (size_t k = 0; k < stage->views[i].size(); k++) {
                if (!stage_use[i][k]) continue;
                const SphereView &sv = stage->views[i][k];
                WandCam &c = cams[i];
                for (const auto &e : sv.edge)
                    prob.AddResidualBlock(
                        new ceres::AutoDiffCostFunction<StageOutlineCost, 2, 4, 4, 1, 1, 3, 3, 3, 3>(
                            new StageOutlineCost{e[0],
                                                 e[1],
                                                 stage->radius_mm,
                                                 {sv.pos_mm[0], sv.pos_mm[1], sv.pos_mm[2]}}),
                        new ceres::HuberLoss(1.0), c.in, c.d, &c.k3, &c.eb, c.aa, c.t, saa, st);
            }
    for (size_t i = 0; i < cams.size(); i++) {
        if (!prob.HasParameterBlock(cams[i].in))
            input_error(s.cameras[i].name, "sees no ball in any frame the solve uses");
        prob.SetParameterBlockConstant(&cams[i].k3);
        if (fix_lens) {
            prob.SetParameterBlockConstant(cams[i].d);
            if (!opt.centres_only) prob.SetParameterBlockConstant(&cams[i].eb);
        }
    }
    prob.SetParameterBlockConstant(cams[0].aa); // camera 0 is the world frame
    prob.SetParameterBlockConstant(cams[0].t);
    const ceres::Solver::Summary sum = solve_outlines(prob, ceres::DENSE_SCHUR, 200);
    if (cov) {
        std::vector<double *> cb;
        std::vector<std::vector<double *>> fb;
        col->assign(cams.size(), {-1, -1, -1, -1, -1});
        long nc = 0;
        for (size_t i = 0; i < cams.size(); i++) {
            double *b[5] = {cams[i].in, cams[i].d, &cams[i].eb, cams[i].aa, cams[i].t};
            const long sz[5] = {4, 4, 1, 3, 3};
            for (int q = 0; q < 5; q++) {
                if ((i == 0 && q >= 3) || (q == 2 && opt.centres_only)) continue;
                (*col)[i][size_t(q)] = nc;
                cb.push_back(b[q]);
                nc += sz[q];
            }
        }
        if (stage && prob.HasParameterBlock(saa)) {
            stage_col = nc;
            cb.push_back(saa);
            cb.push_back(st);
            nc += 6;
        }
        if (free_length && prob.HasParameterBlock(&length)) {
            length_col = nc;
            cb.push_back(&length);
            nc += 1;
        }
        for (size_t f = 0; f < s.frames.size(); f++)
            if (in_prob[f]) fb.push_back({pos[f].data(), dir[f].data()});
        *cov = schur_covariance(prob, cb, fb);
    }
    return sum;
}

std::vector<double> WandSolve::stage_dist(size_t i, size_t k) const
{
    std::vector<double> out;
    const SphereView &sv = stage->views[i][k];
    const WandCam &c = cams[i];
    for (const auto &e : sv.edge) {
        double res[2];
        StageOutlineCost{e[0], e[1], stage->radius_mm, {sv.pos_mm[0], sv.pos_mm[1], sv.pos_mm[2]}}(
            c.in, c.d, &c.k3, &c.eb, c.aa, c.t, saa, st, res);
        out.push_back(std::hypot(res[0], res[1]));
    }
    return out;
}

std::vector<double> WandSolve::obs_dist(size_t k) const
{
    std::vector<double> out;
    const WandObs &o = obs[k];
    if (o.ball < 0 || !frame_ok[o.frame]) return out;
    const WandCam &c = cams[o.cam];
    const std::array<double, 3> P = ball(o.frame, size_t(o.ball));
    if (opt.centres_only) {
        const auto uv =
            project_center(camera(o.cam), {c.aa[0], c.aa[1], c.aa[2]}, {c.t[0], c.t[1], c.t[2]}, P);
        out.push_back(std::hypot(uv[0] - o.ecx, uv[1] - o.ecy));
        return out;
    }
    const double radius_mm = s.wand.balls[size_t(o.ball)].radius_mm;
    for (const auto &e : o.edge) {
        double res[2];
        OutlineCost{e[0], e[1], radius_mm}(c.in, c.d, &c.k3, &c.eb, c.aa, c.t, P.data(), res);
        out.push_back(std::hypot(res[0], res[1]));
    }
    return out;
}

Attempt attempt(const WandSession &session, const std::vector<WandObs> &obs, const WandCalOptions &opts,
                bool iac_first)
{
    Attempt at;
    at.w = std::make_unique<WandSolve>(session, opts, obs);
    WandSolve &w = *at.w;
    w.obs_rejected_.assign(obs.size(), false);
    at.start = w.start(iac_first);
    for (bool b : w.frame_ok) at.nframes0 += b;
    if (at.nframes0 < 5)
        input_error(session.path, "only " + std::to_string(at.nframes0) +
                                      " frames have the whole bar named in a camera: at least 5 are needed");
    w.solve(nullptr, nullptr, true);
    w.solve(nullptr, nullptr);
    at.renamed = w.rename_by_projection();
    std::vector<bool> &frame_rejected = at.frame_rejected;
    frame_rejected.assign(session.frames.size(), false);
    for (int pass = 0; pass < 6; pass++) {
        w.solve(nullptr, nullptr);
        if (pass == 0) at.renamed += w.rename_by_projection();
        // per view (frame, camera) rms
        std::map<std::pair<size_t, size_t>, std::pair<double, size_t>> vs;
        for (size_t k = 0; k < w.obs.size(); k++) {
            if (!w.use[k]) continue;
            for (double d : w.obs_dist(k)) {
                auto &e = vs[{w.obs[k].frame, w.obs[k].cam}];
                e.first += d * d;
                e.second++;
            }
        }
        std::vector<double> rms;
        for (const auto &e : vs)
            rms.push_back(std::sqrt(e.second.first / double(std::max<size_t>(1, e.second.second))));
        const double med = median(rms);
        const double vfloor = opts.centres_only ? 0.5 : 0.1;
        int newly = 0;
        size_t q = 0;
        for (const auto &e : vs) {
            const double x = rms[q++];
            if (x > std::max(vfloor, 8 * med)) {
                char why[200];
                std::snprintf(
                    why, sizeof why,
                    "its outline is %.3g px rms from the predicted one, %.3g times the median view's "
                    "(%.3g px): a bad detection, or a sphere that is not the bar's",
                    x, x / std::max(med, 1e-12), med);
                for (size_t k : w.by_frame[e.first.first])
                    if (w.obs[k].cam == e.first.second && w.use[k]) {
                        w.use[k] = false;
                        w.obs_rejected_[k] = true;
                        w.obs_why[k] = why;
                    }
                newly++;
            }
        }
        // per frame: the free triangulation's length error
        std::vector<double> le(session.frames.size(), NAN), ale;
        for (size_t f = 0; f < session.frames.size(); f++) {
            if (!w.frame_ok[f]) continue;
            le[f] = free_length_error(session, w.cams, w.obs, w.by_frame[f], w.use);
            if (std::isfinite(le[f])) ale.push_back(std::fabs(le[f]));
        }
        const double lmed = median(ale);
        for (size_t f = 0; f < session.frames.size(); f++) {
            if (!w.frame_ok[f] || !std::isfinite(le[f])) continue;
            if (std::fabs(le[f]) > std::max(2e-4 * session.wand.lengths[0].mm, 8 * lmed)) {
                char why[240];
                std::snprintf(why, sizeof why,
                              "the bar triangulated freely is %+.3g mm off its length, %.3g times the median "
                              "frame's (%.3g mm): a bad detection or a wrong match in one of its images",
                              le[f], std::fabs(le[f]) / std::max(lmed, 1e-12), lmed);
                w.frame_ok[f] = false;
                frame_rejected[f] = true;
                w.frame_why[f] = why;
                newly++;
            }
        }
        // stage views: the same rule over the stage's images
        if (w.stage) {
            std::vector<double> srms;
            std::vector<std::pair<size_t, size_t>> sidx;
            for (size_t i = 0; i < session.cameras.size(); i++)
                for (size_t k = 0; k < w.stage->views[i].size(); k++) {
                    if (!w.stage_use[i][k]) continue;
                    double ss = 0;
                    const std::vector<double> dk = w.stage_dist(i, k);
                    for (double d : dk) ss += d * d;
                    srms.push_back(std::sqrt(ss / double(std::max<size_t>(1, dk.size()))));
                    sidx.push_back({i, k});
                }
            const double smed = median(srms);
            for (size_t sq = 0; sq < srms.size(); sq++)
                if (srms[sq] > std::max(0.1, 8 * smed)) {
                    char why[240];
                    std::snprintf(
                        why, sizeof why,
                        "its outline is %.3g px rms from the predicted one, %.3g times the median stage "
                        "image's (%.3g px): its stage position or its sphere disagree with the rest",
                        srms[sq], srms[sq] / std::max(smed, 1e-12), smed);
                    w.stage_use[sidx[sq].first][sidx[sq].second] = false;
                    w.stage_why[sidx[sq].first][sidx[sq].second] = why;
                    newly++;
                }
        }
        if (!newly) break;
    }
    // how well the solution explains the outlines, against how well ellipses do
    if (!opts.centres_only)
        for (size_t i = 0; i < session.cameras.size(); i++) {
            std::vector<double> fit;
            double s2 = 0;
            size_t n = 0;
            for (size_t k = 0; k < w.obs.size(); k++) {
                if (w.obs[k].cam != i || !w.use[k] || !w.frame_ok[w.obs[k].frame]) continue;
                fit.push_back(w.obs[k].fit_rms);
                for (double d : w.obs_dist(k)) s2 += d * d, n++;
            }
            const double mf = median(fit);
            if (n && mf > 0) at.fit_ratio = std::max(at.fit_ratio, std::sqrt(s2 / double(n)) / mf);
        }
    return at;
}

} // namespace wand_detail

} // namespace ballcal
