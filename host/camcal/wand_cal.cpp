// Wand calibration (docs/camcal.md "Wand sessions"): WAND.json as a session, the measurement of its frames,
// the starts (the bar's length across frames, beside the absolute conic), naming the balls, the bundle
// adjustment with the bar's lengths as hard constraints, the robust pass that names what it leaves out,
// the free triangulation of each frame, and the cameras' covariance through the Schur complement.
#include "camcal/wand_cal.h"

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
#include "common/stats.h"
#include "sphere/engine.h"

namespace ballcal
{

using nlohmann::json;
using namespace bundle;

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

std::vector<WandObs> measure_wand_frames(const WandSession &s, const std::vector<WandSession::Frame> &frames,
                                         bool progress, SeenImages *seen)
{
    std::vector<WandObs> out;
    bc_workspace ws{};
    Progress pr("calibrate-wand: measuring", frames.size(), progress);
    for (size_t f = 0; f < frames.size(); f++) {
        for (size_t i = 0; i < s.cameras.size(); i++) {
            const std::string &path = frames[f].images[i];
            if (path.empty()) continue;
            const Image img = load_image(path);
            const WandSession::Cam &c = s.cameras[i];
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

// ---- geometry helpers ------------------------------------------------------------------------------

namespace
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

Eigen::Matrix3d rot(const double *aa)
{
    double R[9];
    ceres::AngleAxisToRotationMatrix(aa, R); // column-major
    Eigen::Matrix3d M;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) M(a, b) = R[3 * b + a];
    return M;
}
void to_aa(const Eigen::Matrix3d &R, double *aa)
{
    double Rc[9];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) Rc[3 * b + a] = R(a, b);
    ceres::RotationMatrixToAngleAxis(Rc, aa);
}

// Each ball's place along the bar from ball 0 (mm, signed): the bar is straight.
std::vector<double> bar_offsets(const Wand &w)
{
    std::vector<double> s(w.balls.size(), 0);
    auto len = [&](size_t a, size_t b) {
        for (const auto &l : w.lengths)
            if ((l.a == a && l.b == b) || (l.a == b && l.b == a)) return l.mm;
        return double(NAN);
    };
    s[1] = len(0, 1);
    if (w.balls.size() == 3) {
        const double l02 = len(0, 2), l12 = len(1, 2);
        s[2] = std::fabs(std::fabs(s[1] - l02) - l12) < std::fabs(s[1] + l02 - l12) ? l02 : -l02;
    }
    return s;
}

// The unit-radius centre of a sphere in a camera (K, distortion): the cone of its undistorted outline,
// the direction over the sine of its half-angle. false when the outline fits no cone.
bool unit_centre(const std::vector<std::array<double, 2>> &edge, const Camera &c, Eigen::Vector3d &C)
{
    std::vector<double> xs, ys;
    const double d[4] = {c.dist[0], c.dist[1], c.dist[2], c.dist[3]};
    for (const auto &e : edge) {
        double x, y;
        lens::undistort(d, c.dist[4], (e[0] - c.cx) / c.fx, (e[1] - c.cy) / c.fy, x, y);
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
WandMatch name_by_radius(const Wand &w, const std::vector<Eigen::Vector3d> &unit, const std::vector<bool> &ok)
{
    std::vector<SphereOut> sp(unit.size());
    for (size_t k = 0; k < unit.size(); k++) {
        sp[k].has_3d = ok[k];
        sp[k].flags = ok[k] ? 0 : BC_FLAG_NO_CENTER;
        sp[k].center_mm = {unit[k](0), unit[k](1), unit[k](2)};
    }
    return match_wand(w, sp);
}

// A camera's state in the bundle.
struct WandCam {
    double in[4] = {0, 0, 0, 0}, d[4] = {0, 0, 0, 0}, k3 = 0, eb = kEdgeBlurStart, aa[3] = {0, 0, 0},
           t[3] = {0, 0, 0};
    Camera camera(const WandSession::Cam &c) const
    {
        Camera m;
        m.width = c.width;
        m.height = c.height;
        m.fx = in[0];
        m.fy = in[1];
        m.cx = in[2];
        m.cy = in[3];
        m.dist = {d[0], d[1], d[2], d[3], k3};
        return m;
    }
};

// One outline point of ball b in one frame: the ball's centre is ball 0's (pos) plus s along the bar's unit
// direction (dir, on the sphere manifold), and the residual is OutlineCost's.
struct WandOutlineCost {
    double u, v, rho, s;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *pos,
                    const T *dir, T *res) const
    {
        const T P[3] = {pos[0] + T(s) * dir[0], pos[1] + T(s) * dir[1], pos[2] + T(s) * dir[2]};
        return OutlineCost{u, v, rho}.eval(T(rho), in, d, k3, eb, aa, t, P, res);
    }
};
// The same with the bar's length free (a parameter, len): the check of the length against the radii. Ball
// b's centre is ball 0's plus len times `frac` (its place along the bar over the first length) along dir.
struct WandOutlineCostFreeLength {
    double u, v, rho, frac;
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *pos,
                    const T *dir, const T *len, T *res) const
    {
        const T sb = T(frac) * len[0];
        const T P[3] = {pos[0] + sb * dir[0], pos[1] + sb * dir[1], pos[2] + sb * dir[2]};
        return OutlineCost{u, v, rho}.eval(T(rho), in, d, k3, eb, aa, t, P, res);
    }
};
// One outline point of a sphere at a stage-known position P (stage frame, mm): the stage's pose in the world
// (saa, st: stage -> camera 0) carries it to the world, and the residual is OutlineCost's.
struct StageOutlineCost {
    double u, v, rho, P[3];
    template <class T>
    bool operator()(const T *in, const T *d, const T *k3, const T *eb, const T *aa, const T *t, const T *saa,
                    const T *st, T *res) const
    {
        const T Ps[3] = {T(P[0]), T(P[1]), T(P[2])};
        T Pw[3];
        ceres::AngleAxisRotatePoint(saa, Ps, Pw);
        for (int k = 0; k < 3; k++) Pw[k] += st[k];
        return OutlineCost{u, v, rho}.eval(T(rho), in, d, k3, eb, aa, t, Pw, res);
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

// Free triangulation of each ball in one frame from the calibrated cameras' centre rays (the cone axes of
// the undistorted outlines); the first length's error, mm (NAN when a ball has fewer than two rays).
double free_length_error(const WandSession &s, const std::vector<WandCam> &cams,
                         const std::vector<WandObs> &obs, const std::vector<size_t> &idx,
                         const std::vector<bool> &use)
{
    const size_t nb = s.wand.balls.size();
    std::vector<std::vector<Eigen::Vector3d>> o(nb), d(nb);
    for (size_t k : idx) {
        const WandObs &ob = obs[k];
        if (ob.ball < 0 || !use[k]) continue;
        Eigen::Vector3d C;
        if (!unit_centre(ob.edge, cams[ob.cam].camera(s.cameras[ob.cam]), C)) continue;
        const Eigen::Matrix3d R = rot(cams[ob.cam].aa);
        const Eigen::Vector3d t(cams[ob.cam].t[0], cams[ob.cam].t[1], cams[ob.cam].t[2]);
        o[size_t(ob.ball)].push_back(-R.transpose() * t);
        d[size_t(ob.ball)].push_back(R.transpose() * C.normalized());
    }
    const Wand::Length &l = s.wand.lengths[0];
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

// The start focal length (and k1) of one camera from the bar's fixed length: with f = s f0 (principal point
// at the image's centre), a sphere's unit centre moves as (x, y, s) / sqrt(1 + (x^2 + y^2) / s^2) /
// sin(alpha) from its values at f0, and the bar's lengths across the frames agree with the wand's only at
// the right s. The cost: per frame, the best naming's RMS length error over the length, squared and capped
// at 10 %. First with no distortion, a log grid over s in [0.2, 5] (with f_guess, [1/1.5, 1.5] about it),
// then golden section; then k1 from -0.4 to 0.2 with s within 25 % of that (a barrel lens shrinks the
// balls off axis by 1 + 3 k1 r^2 radially: at k1 -0.2 and r 0.5, 15 %, which pulls f 10-20 % low with no
// k1). 0 when fewer than 5 frames show the bar.
double f_from_length(const Wand &w, const WandSession::Cam &c, const std::vector<WandObs> &obs,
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
            if (v.size() >= w.balls.size() && v.size() <= 6) fr.push_back(v);
        }
        return fr;
    };
    double L2 = 0;
    for (const auto &l : w.lengths) L2 += l.mm * l.mm;
    const double Lrms = std::sqrt(L2 / double(w.lengths.size()));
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
            const WandMatch m = name_by_radius(w, u, ok);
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
    const double f0 = c.f_guess > 0 ? c.f_guess : double(std::max(c.width, c.height));
    Camera k0 = centred_camera(c.width, c.height, f0);
    const std::vector<std::vector<S0>> fr = frames_at(k0);
    *frames_used = int(fr.size());
    *k1 = 0;
    if (fr.size() < 5) return 0;
    double cbest;
    const double f1 =
        f0 * best_s(fr, c.f_guess > 0 ? 1 / 1.5 : 0.2, c.f_guess > 0 ? 2.25 : 25.0, 161, &cbest);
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

// Umeyama without scale: X_b = R X_a + t from matched points.
void umeyama(const std::vector<Eigen::Vector3d> &a, const std::vector<Eigen::Vector3d> &b, Eigen::Matrix3d &R,
             Eigen::Vector3d &t)
{
    Eigen::Matrix3Xd A(3, long(a.size())), B(3, long(b.size()));
    for (size_t k = 0; k < a.size(); k++) {
        A.col(long(k)) = a[k];
        B.col(long(k)) = b[k];
    }
    const Eigen::Matrix4d T = Eigen::umeyama(A, B, false);
    R = T.topLeftCorner<3, 3>();
    t = T.topRightCorner<3, 1>();
}

} // namespace

// ---- the calibration ----------------------------------------------------------------------------

namespace
{
// Everything the solve works on, and its passes.
struct WandSolve {
    const WandSession &s;
    const WandCalOptions &opt;
    std::vector<WandObs> obs;
    std::vector<std::vector<size_t>> by_frame;
    std::vector<WandCam> cams;
    std::vector<std::array<double, 3>> pos, dir; // per frame
    std::vector<bool> frame_ok;                  // the frame has a bar pose and is in the solve
    std::vector<bool> use;                       // per observation: in the solve
    std::vector<std::string> obs_why;            // per observation: why it is out, or what changed
    std::vector<double> offs;                    // each ball's place along the bar
    std::vector<std::string> frame_why;

    WandSolve(const WandSession &s_, const WandCalOptions &o, const std::vector<WandObs> &ob)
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

    Camera camera(size_t i) const { return cams[i].camera(s.cameras[i]); }

    // Names the balls in each camera's view of each frame by their radii through the current cameras.
    void name_by_radii()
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

    // The start: each camera's f from the bar's length (the absolute conic's beside it), the principal
    // point at the centre; names; poses through the shared ball sightings (Umeyama, breadth first from
    // camera 0); each frame's bar from the cameras that named all its balls.
    std::string start(bool iac_first)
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
                std::snprintf(
                    buf, sizeof buf,
                    "%s: f %.1f px from the absolute conic (the bar's length gave %.1f px, from which "
                    "the solve fitted worse)",
                    c.name.c_str(), f, fl);
                how = buf;
            } else if (fl > 0) {
                std::snprintf(buf, sizeof buf,
                              "%s: f %.1f px and k1 %.2f from the bar's length over %d frames%s",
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
                input_error(c.name,
                            "no start: fewer than 5 frames show the whole bar, the absolute conic gives "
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
        std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>>
            cen; // (frame, ball) -> cam -> C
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
                input_error(s.cameras[bj].name,
                            "shares fewer than 4 frames of the whole bar with the cameras "
                            "already placed: it cannot be placed in the rig");
            Eigen::Matrix3d R;
            Eigen::Vector3d t;
            umeyama(a, b, R, t);
            const Eigen::Matrix3d Ri = rot(cams[bi].aa);
            const Eigen::Vector3d ti(cams[bi].t[0], cams[bi].t[1], cams[bi].t[2]);
            to_aa(R * Ri, cams[bj].aa);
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
            const Eigen::Matrix3d Rsi = rot(stage_dlt[0].second.first.data()), Ri = rot(cams[i].aa);
            const Eigen::Vector3d tsi(stage_dlt[0].second.second[0], stage_dlt[0].second.second[1],
                                      stage_dlt[0].second.second[2]),
                ti(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
            to_aa(Ri.transpose() * Rsi, saa);
            const Eigen::Vector3d tw = Ri.transpose() * (tsi - ti);
            for (int q = 0; q < 3; q++) st[q] = tw(q);
        }
        return note;
    }

    // A symmetric bar's ends named alike in every view of a frame: each camera's two centres, carried into
    // the world, are paired with the first camera's (in index order) that saw both, and swapped when the
    // other pairing is nearer.
    void consistent_ends(std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen)
    {
        auto world = [&](size_t i, const Eigen::Vector3d &C) {
            const Eigen::Vector3d t(cams[i].t[0], cams[i].t[1], cams[i].t[2]);
            return Eigen::Vector3d(rot(cams[i].aa).transpose() * (C - t));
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

    // A frame's bar from the cameras that named every ball in it: the balls' world centres averaged.
    void init_bar(size_t f, const std::map<std::pair<size_t, size_t>, std::map<size_t, Eigen::Vector3d>> &cen)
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
            const Eigen::Matrix3d R = rot(cams[i].aa);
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

    // Renames each view's spheres by the bar's predicted images: a sphere is the ball whose predicted centre
    // is within its predicted image radius (and 2 px) and whose image radius is within 35 % of it (the
    // nearest such sphere when two claim one ball); a sphere near no ball is a stray. Returns how many names
    // changed.
    int rename_by_projection()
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
                    const Eigen::Vector3d X = rot(cams[i].aa) * Eigen::Vector3d(P[0], P[1], P[2]) +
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
                        obs_why[k] = now < 0
                                         ? "near none of the bar's predicted balls: a stray sphere, not used"
                                     : was < 0 ? "named " + s.wand.balls[size_t(now)].name +
                                                     " by the first solve's projection"
                                               : "renamed " + s.wand.balls[size_t(was)].name + " -> " +
                                                     s.wand.balls[size_t(now)].name +
                                                     " by the first solve's projection";
                    }
                    obs[k].ball = now;
                    if (!obs_rejected_[k]) use[k] = now >= 0;
                }
            }
        }
        return changed;
    }
    std::vector<bool> obs_rejected_;
    std::vector<WandCam> start_cams; // the start of each camera
    // stage positions (opt.stage, not in the anchor method): the stage's pose, and which views are used
    const WandStage *stage = nullptr;
    std::vector<std::pair<size_t, std::pair<std::array<double, 3>, std::array<double, 3>>>> stage_dlt;
    double saa[3] = {0, 0, 0}, st[3] = {0, 0, 0};
    std::vector<std::vector<bool>> stage_use;
    long stage_col = -1; // the stage pose's first column in the covariance
    std::vector<std::vector<std::string>> stage_why;
    std::vector<std::string> start_note; // and how it was found
    // the check of the length against the radii: the first length free (ball 1's place along the bar)
    bool free_length = false;
    double length = 0;
    long length_col = -1;
    // the sum of the squared residual distances of everything in the solve, and their count
    std::pair<double, size_t> residual_squares() const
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

    std::array<double, 3> ball(size_t f, size_t b) const
    {
        const double sb = free_length && offs[b] != 0 ? offs[b] / offs[1] * length : offs[b];
        return {pos[f][0] + sb * dir[f][0], pos[f][1] + sb * dir[f][1], pos[f][2] + sb * dir[f][2]};
    }

    // One bundle adjustment over the observations in use; `fix_lens` holds the distortion and edge blur (the
    // first stage from a start, which may be 20 % off in f: distortion free there can run away). With `cov`,
    // the cameras' covariance too.
    ceres::Solver::Summary solve(Eigen::MatrixXd *cov, std::vector<std::array<long, 5>> *col,
                                 bool fix_lens = false)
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
                const double rho = s.wand.balls[size_t(obs[k].ball)].radius_mm;
                for (const auto &e : obs[k].edge)
                    prob.AddResidualBlock(new ceres::AutoDiffCostFunction<WandOutlineCostFreeLength, 2, 4, 4,
                                                                          1, 1, 3, 3, 3, 3, 1>(
                                              new WandOutlineCostFreeLength{e[0], e[1], rho, sb / offs[1]}),
                                          new ceres::HuberLoss(1.0), c.in, c.d, &c.k3, &c.eb, c.aa, c.t,
                                          pos[f].data(), dir[f].data(), &length);
            } else {
                const double rho = s.wand.balls[size_t(obs[k].ball)].radius_mm;
                for (const auto &e : obs[k].edge)
                    prob.AddResidualBlock(
                        new ceres::AutoDiffCostFunction<WandOutlineCost, 2, 4, 4, 1, 1, 3, 3, 3, 3>(
                            new WandOutlineCost{e[0], e[1], rho, sb}),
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

    // A stage view's outline distances through the current solution.
    std::vector<double> stage_dist(size_t i, size_t k) const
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

    // Each observation's residuals through the current solution: outline points' distances (centres: the
    // centre's distance).
    std::vector<double> obs_dist(size_t k) const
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
        const double rho = s.wand.balls[size_t(o.ball)].radius_mm;
        for (const auto &e : o.edge) {
            double res[2];
            OutlineCost{e[0], e[1], rho}(c.in, c.d, &c.k3, &c.eb, c.aa, c.t, P.data(), res);
            out.push_back(std::hypot(res[0], res[1]));
        }
        return out;
    }
};
} // namespace

std::array<double, 3> wand_ball(const WandSession &s, const WandCalResult &r, size_t f, size_t b)
{
    const std::vector<double> offs = bar_offsets(s.wand);
    return {r.bar_pos[f][0] + offs[b] * r.bar_dir[f][0], r.bar_pos[f][1] + offs[b] * r.bar_dir[f][1],
            r.bar_pos[f][2] + offs[b] * r.bar_dir[f][2]};
}

namespace
{
// One start and its solves: the first solve, names from its projections, then the robust passes (a view
// whose outlines stand out from the others', or a frame whose bar, triangulated freely, is not the wand's
// length, is left out and named, and the solve repeated).
struct Attempt {
    std::unique_ptr<WandSolve> w;
    std::vector<bool> frame_rejected;
    int renamed = 0, nframes0 = 0;
    std::string start;
    double fit_ratio = 0; // the worst camera's outline rms over its spheres' own ellipse fits' (median)
};

Attempt attempt(const WandSession &s, const std::vector<WandObs> &obs, const WandCalOptions &o,
                bool iac_first)
{
    Attempt at;
    at.w = std::make_unique<WandSolve>(s, o, obs);
    WandSolve &w = *at.w;
    w.obs_rejected_.assign(obs.size(), false);
    at.start = w.start(iac_first);
    for (bool b : w.frame_ok) at.nframes0 += b;
    if (at.nframes0 < 5)
        input_error(s.path, "only " + std::to_string(at.nframes0) +
                                " frames have the whole bar named in a camera: at least 5 are needed");
    w.solve(nullptr, nullptr, true);
    w.solve(nullptr, nullptr);
    at.renamed = w.rename_by_projection();
    std::vector<bool> &frame_rejected = at.frame_rejected;
    frame_rejected.assign(s.frames.size(), false);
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
        const double vfloor = o.centres_only ? 0.5 : 0.1;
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
        std::vector<double> le(s.frames.size(), NAN), ale;
        for (size_t f = 0; f < s.frames.size(); f++) {
            if (!w.frame_ok[f]) continue;
            le[f] = free_length_error(s, w.cams, w.obs, w.by_frame[f], w.use);
            if (std::isfinite(le[f])) ale.push_back(std::fabs(le[f]));
        }
        const double lmed = median(ale);
        for (size_t f = 0; f < s.frames.size(); f++) {
            if (!w.frame_ok[f] || !std::isfinite(le[f])) continue;
            if (std::fabs(le[f]) > std::max(2e-4 * s.wand.lengths[0].mm, 8 * lmed)) {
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
            for (size_t i = 0; i < s.cameras.size(); i++)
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
    if (!o.centres_only)
        for (size_t i = 0; i < s.cameras.size(); i++) {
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
} // namespace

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
HypFit fit_hypothesis(const Wand &w, const std::vector<TwoSpheres> &v, double f0, Hyp h, double f_lo,
                      double f_hi)
{
    HypFit out;
    if (v.size() < 6) return out;
    const double ra = w.balls[w.lengths[0].a].radius_mm, rb = w.balls[w.lengths[0].b].radius_mm,
                 L = w.lengths[0].mm;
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

WandStartCheck check_wand_start(const WandSession &s, const std::vector<WandObs> &obs)
{
    WandStartCheck out;
    const Wand &w = s.wand;
    if (w.balls.size() != 2) return out;
    std::vector<std::vector<size_t>> by_frame(s.frames.size());
    for (size_t k = 0; k < obs.size(); k++)
        if (obs[k].frame < s.frames.size()) by_frame[obs[k].frame].push_back(k);
    const size_t N = s.cameras.size();
    const Wand::Length &l = w.lengths[0];
    const std::string na = w.balls[l.a].name, nb = w.balls[l.b].name;
    std::vector<std::array<HypFit, 4>> fit(N);
    std::vector<HypFit> within(N); // as given, f within f_guess's window
    char buf[600];
    auto g = [](double v) {
        char b[40];
        std::snprintf(b, sizeof b, "%.4g", v);
        return std::string(b);
    };
    std::vector<std::vector<TwoSpheres>> views(N);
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
            out.tests.push_back(c.name + ": " + std::to_string(views[i].size()) +
                                " views show two spheres (6 are needed): not tested");
            continue;
        }
        std::snprintf(
            buf, sizeof buf,
            "%s: as given %.3g %% rms (f %.0f px, k1 %.2f); the length free %.3g %% (x %.4f); %s's radius "
            "free %.3g %% (x %.4f); %s's %.3g %% (x %.4f)",
            c.name.c_str(), 100 * fi[0].rms, fi[0].f, fi[0].k1, 100 * fi[1].rms, fi[1].p, na.c_str(),
            100 * fi[2].rms, fi[2].p, nb.c_str(), 100 * fi[3].rms, fi[3].p);
        out.tests.push_back(buf);
    }
    // a hypothesis the data points at: every camera that has the views fits it at under half the rms
    // of the wand as given and clearly better than the other factors, with one factor (within a quarter
    // of its distance from 1) 3 % or more from 1: the first-order lens model of these tests puts good
    // sessions' factors within 2 % of 1 (+0.5 to +2.0 % for the length, -3.1 to +0.5 % for a radius, over
    // 11 renders); smaller errors are the solve's to find (the length against the radii after it)
    auto decisive = [&](int h, double &factor) {
        std::vector<double> ps;
        for (size_t i = 0; i < N; i++) {
            const auto &fi = fit[i];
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
    };
    double fac;
    if (decisive(kLength, fac)) {
        std::string list;
        for (size_t i = 0; i < N; i++)
            if (std::isfinite(fit[i][1].rms))
                list += (list.empty() ? "" : ", ") + s.cameras[i].name + " " + g(fit[i][1].p * l.mm);
        std::snprintf(
            buf, sizeof buf,
            "wand.lengths[0]: the bar's length and the balls' radii disagree: with the radii as given "
            "(%s %s mm, %s %s mm) the outlines put the centres %s mm apart (%s), not %s mm (%+.3g "
            "%%); %s's views fit that to %s %% rms of the length, against %s %% at %s mm: check the "
            "length, or both radii (a wrong unit, a diameter for a radius)",
            na.c_str(), g(w.balls[l.a].radius_mm).c_str(), nb.c_str(), g(w.balls[l.b].radius_mm).c_str(),
            g(fac * l.mm).c_str(), list.c_str(), g(l.mm).c_str(), 100 * (fac - 1), s.cameras[0].name.c_str(),
            sig3(100 * fit[0][1].rms).c_str(), sig3(100 * fit[0][0].rms).c_str(), g(l.mm).c_str());
        out.cause = buf;
        return out;
    }
    for (int h : {int(kRadiusA), int(kRadiusB)})
        if (decisive(h, fac)) {
            const Wand::Ball &b = w.balls[h == kRadiusA ? l.a : l.b];
            std::string list;
            for (size_t i = 0; i < N; i++)
                if (std::isfinite(fit[i][size_t(h)].rms))
                    list += (list.empty() ? "" : ", ") + s.cameras[i].name + " " +
                            g(fit[i][size_t(h)].p * b.radius_mm);
            std::snprintf(
                buf, sizeof buf,
                "wand.balls: ball %s's radius: the outlines fit %s mm (%s), not %s mm; at %s mm %s's "
                "views fit the bar's length to %s %% rms, against %s %% as given: check %s's radius",
                b.name.c_str(), g(fac * b.radius_mm).c_str(), list.c_str(), g(b.radius_mm).c_str(),
                g(fac * b.radius_mm).c_str(), s.cameras[0].name.c_str(),
                sig3(100 * fit[0][size_t(h)].rms).c_str(), sig3(100 * fit[0][0].rms).c_str(), b.name.c_str());
            out.cause = buf;
            return out;
        }
    // f_guess: the bar's length fits f far outside the window f_guess sets
    for (size_t i = 0; i < N; i++) {
        const WandSession::Cam &c = s.cameras[i];
        if (!(c.f_guess > 0) || !std::isfinite(fit[i][0].rms) || !std::isfinite(within[i].rms)) continue;
        const double f = fit[i][0].f;
        if ((f < c.f_guess / 1.5 || f > c.f_guess * 1.5) && fit[i][0].rms < 0.5 * within[i].rms) {
            std::snprintf(
                buf, sizeof buf,
                "%s: f_guess %s px is off: the bar's length fits f %s px (its frames' lengths to %s %% "
                "rms, against %s %% within a factor 1.5 of f_guess, where the start searches): "
                "correct f_guess or leave it out",
                c.name.c_str(), g(c.f_guess).c_str(), g(f).c_str(), sig3(100 * fit[i][0].rms).c_str(),
                sig3(100 * within[i].rms).c_str());
            out.cause = buf;
            return out;
        }
    }
    // a camera out of step: its views' balls fit camera 0's of another frame far better (a similarity,
    // which a wrong f in either camera leaves possible), each camera through its fit as given
    const size_t F = s.frames.size();
    std::vector<std::vector<std::array<Eigen::Vector3d, 2>>> balls(N);
    std::vector<std::vector<bool>> has(N, std::vector<bool>(F, false));
    for (size_t i = 0; i < N; i++) {
        balls[i].resize(F);
        const HypFit &fi = fit[i][0];
        if (!std::isfinite(fi.rms)) continue;
        const double f0 = double(std::max(s.cameras[i].width, s.cameras[i].height));
        for (const auto &t : views[i]) {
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
        Eigen::Matrix3Xd A(3, long(a.size())), B(3, long(b.size()));
        for (size_t k = 0; k < a.size(); k++) A.col(long(k)) = a[k], B.col(long(k)) = b[k];
        const Eigen::Matrix4d T = Eigen::umeyama(B, A, true);
        double ss = 0;
        for (size_t k = 0; k < a.size(); k++)
            ss += (T.topLeftCorner<3, 3>() * b[k] + T.topRightCorner<3, 1>() - a[k]).squaredNorm();
        return std::sqrt(ss / double(a.size()));
    };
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
                      s.cameras[j].name.c_str(), s.cameras[0].name.c_str(), g(r0).c_str());
        out.tests.push_back(buf);
        if (bd != 0 && bn >= 6 && br < 0.3 * r0) {
            std::snprintf(buf, sizeof buf,
                          "%s: its frames are out of step with %s's by %ld: the image it lists as frame k "
                          "shows the bar where %s sees it in frame k%+ld (the balls' centres of the two "
                          "cameras fit %s mm rms that way, %s mm as listed): check the cameras' "
                          "synchronisation, or the images listed for %s",
                          s.cameras[j].name.c_str(), s.cameras[0].name.c_str(), std::labs(bd),
                          s.cameras[0].name.c_str(), -bd, g(br).c_str(), g(r0).c_str(),
                          s.cameras[j].name.c_str());
            out.cause = buf;
            return out;
        }
    }
    return out;
}

WandCalResult calibrate_wand(const WandSession &s, const std::vector<WandObs> &obs, const WandCalOptions &o)
{
    if (s.wand.balls.size() != 2)
        input_error(s.path,
                    "a three-ball wand: calibrate-wand solves two-ball bars only (sphere detect --wand "
                    "names a three-ball wand's balls)");
    // The likely causes of a session that cannot start, tested on the data first (a second or so): the
    // length against the radii, each radius, f_guess, a camera out of step. One the data points at is
    // refused by name before any solve.
    WandStartCheck pre;
    if (!o.centres_only) {
        pre = check_wand_start(s, obs);
        if (!pre.cause.empty()) input_error(s.path, pre.cause + " (tested before the solve)");
    }
    std::string tested;
    for (const auto &t : pre.tests) tested += (tested.empty() ? "" : "; ") + t;
    if (!tested.empty())
        tested = ". Tested before the solve, none decisive (a factor 3 % or more from 1 that every camera's "
                 "views fit at under half the error as given, a camera out of step, f_guess): " +
                 tested;
    // The start from the bar's length first; when its solve explains the outlines clearly worse than
    // ellipses do (1.5 times), the absolute conic's start too, and the better kept.
    // A start whose solve fails (a camera left with no ball, too few frames) gives way to the other; when
    // both fail, both reasons are given.
    Attempt at;
    std::string first_error;
    try {
        at = attempt(s, obs, o, false);
    } catch (const std::runtime_error &e) {
        first_error = e.what();
    }
    if (!first_error.empty() || at.fit_ratio > 1.5) {
        try {
            Attempt b = attempt(s, obs, o, true);
            if (!first_error.empty() || b.fit_ratio < at.fit_ratio) at = std::move(b);
        } catch (const std::runtime_error &e) {
            if (!first_error.empty())
                input_error(s.path,
                            "no start leads to a solve. From the bar's length: " + first_error +
                                ". From the absolute conic: " + e.what() +
                                ". Give each camera an f_guess (px) in WAND.json, or wave the bar through "
                                "more of the volume and at every depth" +
                                tested);
        }
    }
    if (at.fit_ratio > 2)
        input_error(s.path,
                    "the solve leaves the outlines at " + sig3(at.fit_ratio) +
                        " times the rms of their own ellipse fits: from these starts (" + at.start +
                        ") it did not find the rig. Give each camera an f_guess (px) in WAND.json, or "
                        "wave the bar through more of the volume and at every depth" +
                        tested);
    WandSolve &w = *at.w;
    WandCalResult r;
    r.start_tests = pre.tests;
    r.start = at.start;
    r.renamed = at.renamed;
    const int nframes0 = at.nframes0;
    std::vector<bool> &frame_rejected = at.frame_rejected;
    int used = 0, rejected_frames = 0;
    for (size_t f = 0; f < s.frames.size(); f++) {
        used += w.frame_ok[f];
        rejected_frames += frame_rejected[f];
    }
    if (rejected_frames > 0.2 * double(nframes0)) {
        std::string list;
        for (size_t f = 0; f < s.frames.size() && list.size() < 4000; f++)
            if (frame_rejected[f])
                list += "\n  frame " + std::to_string(s.frames[f].id) + ": " + w.frame_why[f];
        input_error(s.path,
                    std::to_string(rejected_frames) + " of " + std::to_string(nframes0) +
                        " frames disagree with the rest, more than 20 %: check the wand's lengths and "
                        "radii and the frames' synchronisation" +
                        list);
    }
    Eigen::MatrixXd cov;
    std::vector<std::array<long, 5>> col;
    const ceres::Solver::Summary sum = w.solve(&cov, &col);
    // The length against the radii: both fix the scale (the radii through each ball's apparent size), so
    // a second solve from this one with the length free says what the outlines put it at, with its 1 sigma.
    if (!o.centres_only && s.wand.balls.size() == 2 && cov.size()) {
        WandSolve chk = w;
        chk.free_length = true;
        chk.length = s.wand.lengths[0].mm;
        Eigen::MatrixXd cv;
        std::vector<std::array<long, 5>> cl;
        chk.solve(&cv, &cl);
        const auto [s2, n] = chk.residual_squares();
        const double dof = double(n) - 15.0 * double(s.cameras.size()) - 5.0 * used - (chk.stage ? 6 : 0);
        r.length_free_mm = chk.length;
        if (cv.size() && chk.length_col >= 0 && dof > 0)
            r.length_free_sigma_mm = std::sqrt(std::max(0.0, s2 / dof * cv(chk.length_col, chk.length_col)));
    }
    r.frames_used = used;
    r.bar_pos = w.pos;
    r.bar_dir = w.dir;
    // scale: 1 sigma of the lengths combined
    double inf = 0;
    for (const auto &l : s.wand.lengths)
        if (l.sigma_mm > 0) inf += (l.mm / l.sigma_mm) * (l.mm / l.sigma_mm);
    r.scale_sigma_rel = inf > 0 ? 1 / std::sqrt(inf) : 0;
    // views and frames
    ErrorStats lstat;
    for (size_t f = 0; f < s.frames.size(); f++) {
        WandFrame fr;
        fr.id = s.frames[f].id;
        if (w.frame_ok[f] || frame_rejected[f])
            fr.length_error_mm = free_length_error(s, w.cams, w.obs, w.by_frame[f], w.use);
        fr.rejected = !w.frame_ok[f];
        fr.why = w.frame_why[f];
        if (w.frame_ok[f] && std::isfinite(fr.length_error_mm)) lstat.add(std::fabs(fr.length_error_mm));
        r.frames.push_back(fr);
        for (size_t i = 0; i < s.cameras.size(); i++) {
            WandView v;
            v.frame = f;
            v.cam = i;
            v.image = s.frames[f].images[i];
            double ss = 0;
            size_t n = 0;
            bool any = false, rej = false;
            std::string why;
            for (size_t k : w.by_frame[f]) {
                if (w.obs[k].cam != i) continue;
                any = true;
                if (w.obs[k].ball >= 0) v.balls++;
                if (w.obs_rejected_[k]) rej = true;
                if (!w.obs_why[k].empty() && why.find(w.obs_why[k]) == std::string::npos)
                    why += (why.empty() ? "" : "; ") + w.obs_why[k];
                for (double d : w.obs_dist(k)) ss += d * d, n++;
            }
            if (!any && v.image.empty()) continue;
            v.rms_px = n ? std::sqrt(ss / double(n)) : NAN;
            v.rejected = rej || !w.frame_ok[f];
            v.why = !w.frame_ok[f] && !w.frame_why[f].empty() ? w.frame_why[f] : why;
            if (!any) v.why = "no sphere measured in it";
            r.views.push_back(v);
        }
    }
    r.length_rms_mm = lstat.rms(0);
    // the stage: its pose, 1 sigma, views used and left out
    if (w.stage) {
        r.has_stage = true;
        double s2 = 0;
        size_t n = 0;
        for (size_t i = 0; i < s.cameras.size(); i++) {
            double si = 0;
            size_t ni = 0;
            int used_i = 0;
            for (size_t k = 0; k < w.stage->views[i].size(); k++) {
                if (!w.stage_use[i][k]) {
                    r.stage_rejected.push_back({w.stage->views[i][k].image, w.stage_why[i][k]});
                    continue;
                }
                used_i++;
                for (double d : w.stage_dist(i, k)) si += d * d, ni++;
            }
            r.stage_views.push_back(used_i);
            r.stage_rms.push_back(ni ? std::sqrt(si / double(ni)) : NAN);
            s2 += si;
            n += ni;
        }
        for (size_t k = 0; k < w.obs.size(); k++)
            if (w.use[k] && w.frame_ok[w.obs[k].frame] && w.obs[k].ball >= 0)
                for (double d : w.obs_dist(k)) s2 += d * d, n++;
        const double s2r = s2 / std::max(1.0, double(n) - 16.0 * double(s.cameras.size()) - 5.0 * used - 6);
        for (int q = 0; q < 3; q++) {
            r.stage_rvec[size_t(q)] = w.saa[q];
            r.stage_tvec[size_t(q)] = w.st[q];
            if (cov.size() && w.stage_col >= 0) {
                r.stage_rvec_sigma[size_t(q)] =
                    std::sqrt(std::max(0.0, s2r * cov(w.stage_col + q, w.stage_col + q)));
                r.stage_tvec_sigma[size_t(q)] =
                    std::sqrt(std::max(0.0, s2r * cov(w.stage_col + 3 + q, w.stage_col + 3 + q)));
            }
        }
    }
    // each camera's result
    const size_t N = s.cameras.size();
    for (size_t i = 0; i < N; i++) {
        const WandCam &c = w.cams[i];
        CamCalResult cr;
        cr.name = s.cameras[i].name;
        cr.cam = w.camera(i);
        cr.rvec = {c.aa[0], c.aa[1], c.aa[2]};
        cr.tvec = {c.t[0], c.t[1], c.t[2]};
        cr.edge_blur = o.centres_only ? NAN : c.eb;
        std::vector<double> dist;
        double zsum = 0;
        int zn = 0;
        Coverage &cv = cr.coverage;
        for (size_t k = 0; k < w.obs.size(); k++) {
            if (w.obs[k].cam != i || !w.use[k] || !w.frame_ok[w.obs[k].frame] || w.obs[k].ball < 0) continue;
            cr.spheres++;
            const std::vector<double> dk = w.obs_dist(k);
            for (size_t q = 0; q < dk.size(); q++) {
                dist.push_back(dk[q]);
                cv.add(o.centres_only ? w.obs[k].ecx : w.obs[k].edge[q][0],
                       o.centres_only ? w.obs[k].ecy : w.obs[k].edge[q][1], dk[q], s.cameras[i].width,
                       s.cameras[i].height);
            }
            cv.seen.push_back({w.obs[k].ecx, w.obs[k].ecy});
            const std::array<double, 3> P = w.ball(w.obs[k].frame, size_t(w.obs[k].ball));
            const Eigen::Vector3d X =
                rot(c.aa) * Eigen::Vector3d(P[0], P[1], P[2]) + Eigen::Vector3d(c.t[0], c.t[1], c.t[2]);
            zsum += X(2);
            zn++;
        }
        const std::string cw = cv.finish("ball", "wave the bar through them");
        if (!cw.empty()) cr.warnings.push_back(cw);
        double s2 = 0;
        for (double d : dist) s2 += d * d, cr.worst = std::max(cr.worst, d);
        cr.points = int(dist.size());
        cr.rms = std::sqrt(s2 / double(std::max<size_t>(1, dist.size())));
        cr.outliers = dist.empty() ? 0 : count_outliers(dist);
        cr.mean_depth_mm = zn ? zsum / zn : 0;
        cr.names = kParamNames;
        cr.values = {c.in[0], c.in[1], c.in[2], c.in[3], c.d[0], c.d[1], c.d[2],
                     c.d[3],  c.aa[0], c.aa[1], c.aa[2], c.t[0], c.t[1], c.t[2]};
        cr.sigma.assign(14, NAN);
        if (sum.termination_type != ceres::CONVERGENCE)
            cr.warnings.push_back("bundle adjustment: " + sum.message);
        // the residual variance: one degree of freedom per point (centres: two), less this camera's share
        const double dof = double(dist.size()) * (o.centres_only ? 2 : 1) - 14 - 5.0 * used / double(N);
        const double s2r = s2 * (o.centres_only ? 1 : 1) / std::max(1.0, dof);
        if (cov.size()) {
            Eigen::Matrix<double, 14, 14> c14;
            double veb;
            camera_block(cov, col[i], c14, veb);
            // the scale's share: every translation scales with the wand's length
            const Eigen::Vector3d t(c.t[0], c.t[1], c.t[2]);
            c14.block<3, 3>(11, 11) += (r.scale_sigma_rel * r.scale_sigma_rel / s2r) * t * t.transpose();
            set_uncertainty(cr, c14, veb, s2r);
        }
        cr.init = w.start_cams[i].camera(s.cameras[i]);
        cr.init_note = w.start_note[i];
        r.cams.push_back(cr);
    }
    if (std::isfinite(r.length_free_sigma_mm)) {
        // the implied length's 1 sigma, the stated one and the outline model's bias on the scale combined
        const Wand::Length &l = s.wand.lengths[0];
        const double d = r.length_free_mm - l.mm;
        r.length_check_sigma_mm =
            std::sqrt(r.length_free_sigma_mm * r.length_free_sigma_mm + l.sigma_mm * l.sigma_mm +
                      (kLengthModelSigma * l.mm) * (kLengthModelSigma * l.mm));
        r.length_sigmas = std::fabs(d) / r.length_check_sigma_mm;
        auto g = [](double v) {
            char b[40];
            std::snprintf(b, sizeof b, "%.6g", v);
            return std::string(b);
        };
        char buf[1200];
        std::snprintf(
            buf, sizeof buf,
            "wand.lengths[0]: the bar's length, %s mm (sigma_mm %s), and the balls' radii (%s %s mm, "
            "%s %s mm) disagree: with the length free the outlines put the centres %s mm apart "
            "(%+.3g %%), %.3g sigma from %s mm (1 sigma %s mm: the solve's, the stated one and "
            "%.3g %% for the outline model's scale)",
            g(l.mm).c_str(), g(l.sigma_mm).c_str(), s.wand.balls[l.a].name.c_str(),
            g(s.wand.balls[l.a].radius_mm).c_str(), s.wand.balls[l.b].name.c_str(),
            g(s.wand.balls[l.b].radius_mm).c_str(),
            value_pm(r.length_free_mm, r.length_free_sigma_mm).c_str(), 100 * d / l.mm, r.length_sigmas,
            g(l.mm).c_str(), sig3(r.length_check_sigma_mm).c_str(), 100 * kLengthModelSigma);
        if (r.length_sigmas > kLengthRefuseSigmas)
            input_error(s.path,
                        std::string(buf) + "; refused beyond " + g(kLengthRefuseSigmas) +
                            " sigma: held at a wrong length the solve bends f, the principal points and "
                            "the poses to fit it. Measure the bar again, or check the radii");
        if (r.length_sigmas > kLengthWarnSigmas)
            r.length_warning = std::string(buf) + " (over " + g(kLengthWarnSigmas) +
                               " sigma: check the bar's length and the radii)";
    }
    for (size_t i = 0; i < N; i++) {
        const CamCalResult &cr = r.cams[i];
        if (!(cr.rms <= o.max_rms_px))
            input_error(cr.name, "the outlines are left at " + sig3(cr.rms) +
                                     " px rms by the wand solve (over " + sig3(o.max_rms_px) +
                                     " px): check the wand's radii and lengths, and that the "
                                     "cameras' frames are synchronised");
        if (cov.size() == 0)
            input_error(cr.name,
                        "the wand's frames do not determine the cameras (the covariance of the solve is "
                        "rank-deficient): wave the bar through the whole volume, at every depth and "
                        "orientation");
        if (!(cr.sigma[0] <= 0.01 * cr.cam.fx))
            input_error(cr.name,
                        "the wand's frames determine the focal length only to " + sig3(cr.sigma[0]) +
                            " px (1 sigma; at most 1 % of f): wave the bar through more of the volume");
    }
    return r;
}

WandAxis wand_axis(const WandSession &s, const WandCalResult &r, int frame1, int frame2)
{
    auto frame = [&](int id) {
        for (size_t f = 0; f < s.frames.size(); f++)
            if (s.frames[f].id == id) {
                if (r.frames[f].rejected || !std::isfinite(r.bar_pos[f][0]))
                    input_error(s.path, "--axis: frame " + std::to_string(id) + " is not in the solve (" +
                                            (r.frames[f].why.empty() ? "no bar pose" : r.frames[f].why) +
                                            ")");
                return f;
            }
        input_error(s.path, "--axis: no frame " + std::to_string(id));
        return size_t(0);
    };
    const size_t f1 = frame(frame1), f2 = frame(frame2);
    auto P = [&](size_t f, size_t b) {
        const auto p = wand_ball(s, r, f, b);
        return Eigen::Vector3d(p[0], p[1], p[2]);
    };
    WandAxis a;
    a.origin = P(f1, 0);
    const Eigen::Vector3d ex = (P(f1, 1) - a.origin).normalized(), p = P(f2, 0) - a.origin;
    const Eigen::Vector3d q = p - p.dot(ex) * ex;
    if (!(q.norm() > 0.05 * p.norm()) || !(q.norm() > 1.0))
        input_error(s.path, "--axis: frame " + std::to_string(frame2) + "'s ball A is in line with frame " +
                                std::to_string(frame1) +
                                "'s bar (within 1 mm): it does not set the floor's plane");
    const Eigen::Vector3d ey = q.normalized(), ez = ex.cross(ey);
    a.R.row(0) = ex.transpose();
    a.R.row(1) = ey.transpose();
    a.R.row(2) = ez.transpose();
    for (const CamCalResult &c : r.cams) {
        const Eigen::Matrix3d Ri = rot(c.rvec.data()) * a.R.transpose();
        const Eigen::Vector3d ti =
            rot(c.rvec.data()) * a.origin + Eigen::Vector3d(c.tvec[0], c.tvec[1], c.tvec[2]);
        double aa[3];
        to_aa(Ri, aa);
        a.rvec.push_back({aa[0], aa[1], aa[2]});
        a.tvec.push_back({ti(0), ti(1), ti(2)});
    }
    return a;
}

std::vector<WandFrame> check_wand_frames(const WandSession &s, const WandCalResult &r,
                                         const std::vector<WandObs> &obs0, size_t nframes)
{
    std::vector<WandObs> obs = obs0;
    std::vector<WandCam> cams(s.cameras.size());
    for (size_t i = 0; i < cams.size(); i++) {
        const Camera &c = r.cams[i].cam;
        cams[i].in[0] = c.fx;
        cams[i].in[1] = c.fy;
        cams[i].in[2] = c.cx;
        cams[i].in[3] = c.cy;
        for (int q = 0; q < 4; q++) cams[i].d[q] = c.dist[size_t(q)];
        cams[i].k3 = c.dist[4];
        for (int q = 0; q < 3; q++)
            cams[i].aa[q] = r.cams[i].rvec[size_t(q)], cams[i].t[q] = r.cams[i].tvec[size_t(q)];
    }
    std::vector<std::vector<size_t>> by_frame(nframes);
    for (size_t k = 0; k < obs.size(); k++)
        if (obs[k].frame < nframes) by_frame[obs[k].frame].push_back(k);
    std::vector<WandFrame> out;
    const std::vector<bool> use(obs.size(), true);
    for (size_t f = 0; f < nframes; f++) {
        // names by the radii through each calibrated camera
        for (size_t i = 0; i < s.cameras.size(); i++) {
            std::vector<size_t> idx;
            for (size_t k : by_frame[f])
                if (obs[k].cam == i) idx.push_back(k);
            std::vector<Eigen::Vector3d> u(idx.size());
            std::vector<bool> ok(idx.size());
            for (size_t q = 0; q < idx.size(); q++)
                ok[q] = unit_centre(obs[idx[q]].edge, r.cams[i].cam, u[q]);
            const WandMatch m = name_by_radius(s.wand, u, ok);
            if (!m.found || (m.ambiguous && !s.wand.symmetric())) continue;
            for (size_t b = 0; b < m.sphere.size(); b++) obs[idx[size_t(m.sphere[b])]].ball = int(b);
        }
        // a symmetric bar: each camera's ends paired with the first camera's by the rays' distances
        if (s.wand.symmetric()) {
            auto ray = [&](size_t k, Eigen::Vector3d &o, Eigen::Vector3d &d) {
                Eigen::Vector3d C;
                const size_t i = obs[k].cam;
                if (!unit_centre(obs[k].edge, r.cams[i].cam, C)) return false;
                const Eigen::Matrix3d R = rot(cams[i].aa);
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
            std::vector<std::array<long, 2>> ends(s.cameras.size(), {-1, -1});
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
        fr.id = s.check_frames.size() > f ? s.check_frames[f].id : int(f);
        fr.length_error_mm = free_length_error(s, cams, obs, by_frame[f], use);
        if (!std::isfinite(fr.length_error_mm)) fr.why = "a ball was named in fewer than two cameras";
        out.push_back(fr);
    }
    return out;
}

} // namespace ballcal
