// `ballcal board session`: Gu 2012's calibration session on any capture board, from what a rig has: the
// sphere centres at each stage position (CSV), the camera (OpenCV YAML) and the stage-to-camera pose
// (from calibrate-camera). `ballcal board sim-rig` writes those three files for a sim-board stage scene,
// so the sim session is this command with the scene's truth hidden from the host (docs/workflows.md).
#include "board/session.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>

#include <unistd.h>

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "ballcal/bc_le.h"
#include "board/link.h"
#include "common/camera.h"
#include "common/exit_codes.h"
#include "common/input.h"
#include "common/progress.h"
#include "common/stats.h"
#include "sim/scene.h"
#include "sphere/bias.h"
#include "sphere/correction.h"
#include "sphere/engine.h"

namespace ballcal
{

using nlohmann::json;

// ---- the rig: positions, camera, pose ----------------------------------------------------------

namespace
{

struct Ideal {
    double u, v;   // the centre's image (distortion included): the reference
    double eu, ev; // where the uncorrected ellipse centre should be: the reference plus the exact bias
};

struct Rig {
    Camera cam;
    double radius_mm = 0;
    std::vector<std::vector<Ideal>> ideal;                     // per stage position, per sphere
    std::vector<std::vector<std::array<double, 3>>> camera_mm; // each sphere's centre in the camera frame
    size_t spheres = 0;
};

Rig make_rig(const BoardOpts &opts)
{
    Rig rig;
    rig.cam = load_camera_yaml(opts.camera);
    rig.radius_mm = opts.radius_mm;
    // no part of a sphere on or behind the camera's plane
    const StagePoints sp = project_stage_positions(opts.positions, rig.cam, opts.pose, opts.radius_mm);
    for (size_t k = 0; k < sp.ideal_px.size(); k++) {
        std::vector<Ideal> row;
        for (size_t i = 0; i < sp.ideal_px[k].size(); i++) {
            const auto &u = sp.ideal_px[k][i];
            const SphereImage im = sphere_image(rig.cam, sp.camera_mm[k][i], opts.radius_mm);
            row.push_back({u[0], u[1], u[0] + im.eu - im.u, u[1] + im.ev - im.v});
        }
        rig.spheres += row.size();
        rig.ideal.push_back(std::move(row));
        rig.camera_mm.push_back(sp.camera_mm[k]);
    }
    return rig;
}

// ---- the passes -------------------------------------------------------------------------------

struct Pass {
    std::string name;
    std::vector<std::vector<SphereRecord>> frames; // per stage position
    std::vector<bool> seen;
    uint32_t frames_failed = 0, extra_frames = 0, frames_retried = 0;
    std::map<std::string, uint32_t> stats; // the board's counters over the pass (RESET clears them)
};

// Runs the user's stage command for position k (host-triggered sessions with --move).
void move_stage(const BoardOpts &opts, size_t k)
{
    if (opts.move.empty()) return;
    setenv("BALLCAL_POSITION", std::to_string(k).c_str(), 1);
    const int st = std::system(opts.move.c_str());
    if (st != 0)
        throw std::runtime_error("--move '" + opts.move + "' failed for stage position " + std::to_string(k) +
                                 " (status " + std::to_string(st) +
                                 "): the session stopped before triggering it");
}

// The stage position whose predicted ellipse centres a frame's spheres fit best: the median distance of
// each unflagged sphere to the nearest predicted centre, for every position; the best and second best.
struct Match {
    size_t k = 0;
    double best = 1e30, second = 1e30;
};
Match best_position(const Rig &rig, const std::vector<SphereRecord> &ms)
{
    Match m;
    for (size_t k = 0; k < rig.ideal.size(); k++) {
        std::vector<double> d;
        for (const auto &r : ms) {
            if (r.flags & ~BC_FLAGS_MEASURED) continue;
            double b = 1e30;
            for (const auto &q : rig.ideal[k]) b = std::min(b, std::hypot(r.ecx - q.eu, r.ecy - q.ev));
            d.push_back(b);
        }
        if (d.empty()) return m;
        const double med = median(d);
        if (med < m.best) {
            m.second = m.best;
            m.best = med;
            m.k = k;
        } else
            m.second = std::min(m.second, med);
    }
    return m;
}

// Host-triggered: the board is reset (its frame count back to 0, the sim stage to position 0), then for
// each position the stage is moved (--move) and the board triggered. Stage-triggered: the board streams
// one frame per stage trigger; the first frame streamed is position 0, and each later one the next by its
// frame number (a missed trigger skips a number, so it skips a position, never shifts the rest). With
// --cycle the stage repeats its positions without a start the host sees (the sim board's free-running
// stage): the position of the first frame that matches one position clearly (its spheres' median distance
// to that position's predicted ellipse centres within the gate, the next best at least 5 times further)
// fixes the order, and frame n + j is that position + j mod N.
// Over 80 lines: the triggering, the frames' collection and the positions' matching share the state of
// one stream (frame numbers, retries, the --cycle offset).
Pass run_pass(BoardClient &c, const Rig &rig, const BoardOpts &opts, const std::string &name)
{
    Pass p;
    p.name = name;
    const size_t n = rig.ideal.size();
    p.frames.resize(n);
    p.seen.assign(n, false);
    Progress pr(name + ": stage positions", n, !opts.json_out);
    c.command(BC_MSG_RESET);
    if (opts.trigger == "host") {
        for (size_t k = 0; k < n; k++) {
            move_stage(opts, k);
            const std::vector<uint8_t> a = c.command(BC_MSG_TRIGGER);
            size_t off = 0;
            const uint32_t frame = a.size() >= 4 ? bc_le_get32(a.data(), &off) : 0;
            ResultRecord r;
            if (!wait_frame(c, frame, r, 10000))
                throw LinkError(c.transport().name() + ": no result for the frame of stage position " +
                                std::to_string(k));
            check_result(r, rig.cam.width, rig.cam.height);
            if (r.status)
                p.frames_failed++;
            else
                p.frames[k] = r.spheres;
            p.seen[k] = true;
            pr.update(k + 1);
        }
    } else {
        std::vector<uint8_t> start(8);
        size_t off = 0;
        bc_le_put32(start.data(), &off, 0);
        bc_le_put32(start.data(), &off, uint32_t(opts.debounce_us));
        c.command(BC_MSG_STREAM_START, start);
        if (!opts.json_out)
            std::fprintf(stderr, "  %s: run the stage through its %zu positions (one trigger each)\n",
                         name.c_str(), n);
        const auto t0 = std::chrono::steady_clock::now();
        size_t done = 0;
        std::map<uint32_t, std::pair<ResultRecord, int>> parts; // a frame's parts so far, and how many
        bool have_first = false;
        uint32_t first_seq = 0; // the frame number of position 0
        while (done < n) {
            const double left =
                opts.seconds - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            if (left <= 0) break;
            LinkFrame f;
            if (!c.next_async(f, int(std::min(left, 0.5) * 1000) + 1) || f.type != BC_MSG_RESULT) continue;
            const ResultRecord r = parse_result(f.payload);
            auto &acc = parts[r.frame_seq];
            if (acc.second++ == 0)
                acc.first = r;
            else
                acc.first.spheres.insert(acc.first.spheres.end(), r.spheres.begin(), r.spheres.end());
            if (acc.second < r.nparts) continue;
            const ResultRecord whole = acc.first;
            parts.erase(r.frame_seq);
            check_result(whole, rig.cam.width, rig.cam.height);
            if (!have_first) {
                if (opts.cycle) {
                    const Match m = best_position(rig, whole.spheres);
                    if (!(m.best <= opts.gate_px && m.second >= 5 * m.best)) continue; // not clear yet
                    first_seq = r.frame_seq - uint32_t(m.k);
                } else
                    first_seq = r.frame_seq;
                have_first = true;
            }
            const uint32_t j = r.frame_seq - first_seq;
            if (j >= n && !opts.cycle) {
                p.extra_frames++;
                continue;
            }
            const size_t k = size_t(j % n);
            if (whole.status && opts.cycle) { // the stage comes back to it: wait for its next frame
                p.frames_retried++;
                continue;
            }
            if (!p.seen[k]) {
                if (whole.status)
                    p.frames_failed++;
                else
                    p.frames[k] = whole.spheres;
                p.seen[k] = true;
                pr.update(++done);
            }
        }
        c.command(BC_MSG_STREAM_STOP);
        std::string missing;
        int nmiss = 0;
        for (size_t k = 0; k < n; k++)
            if (!p.seen[k] && nmiss++ < 10) missing += (missing.empty() ? "" : ", ") + std::to_string(k);
        if (nmiss)
            throw std::runtime_error(
                name + " pass: no frame for " + std::to_string(nmiss) + " of the " + std::to_string(n) +
                " stage positions (" + missing + (nmiss > 10 ? ", ..." : "") + ") within " +
                std::to_string(int(opts.seconds)) +
                " s (--seconds): check the stage's trigger line, and that it ran every position once");
    }
    pr.done();
    const auto stv = parse_stats(c.command(BC_MSG_STATS));
    p.stats = std::map<std::string, uint32_t>(stv.begin(), stv.end());
    if (!opts.json_out)
        std::fprintf(
            stderr, "  %s: %zu stage positions measured%s\n", name.c_str(), n,
            p.extra_frames
                ? (", " + std::to_string(p.extra_frames) + " frames past the last position ignored").c_str()
                : "");
    return p;
}

// ---- pairing measured spheres with their ideal points --------------------------------------------

struct Unpaired {
    std::string pass;
    size_t position;
    int sphere = -1; // an ideal point not seen (its index), or -1: a measured sphere without an ideal point
    double u = 0, v = 0; // where it was (measured) or should have been (ideal)
    double nearest_px = 0;
    bool flagged = false;
    uint32_t flags = 0; // the flagged sphere's (enum bc_sphere_flag)
};

struct Pairing {
    // per position: the measured sphere paired with each ideal point (-1: none)
    std::vector<std::vector<int>> of;
    std::vector<Unpaired> unpaired;
    std::vector<double> dist; // ellipse centre to its predicted place, the paired spheres
    int measured = 0, flagged = 0;
};

// Each position's unflagged spheres, nearest first (measured ellipse centre to the predicted one), within
// the gate; each ideal point takes at most one sphere. What is left over on either side is named.
Pairing pair_spheres(const Rig &rig, const Pass &p, double gate)
{
    Pairing out;
    out.of.resize(rig.ideal.size());
    for (size_t k = 0; k < rig.ideal.size(); k++) {
        const auto &id = rig.ideal[k];
        const auto &ms = p.frames[k];
        out.of[k].assign(id.size(), -1);
        struct Cand {
            double d;
            int i, m;
        };
        std::vector<Cand> cand;
        std::vector<bool> used(ms.size(), false);
        for (size_t m = 0; m < ms.size(); m++) {
            if (ms[m].flags & ~BC_FLAGS_MEASURED) {
                out.flagged++;
                used[m] = true;
                continue;
            }
            out.measured++;
            for (size_t i = 0; i < id.size(); i++)
                cand.push_back({std::hypot(ms[m].ecx - id[i].eu, ms[m].ecy - id[i].ev), int(i), int(m)});
        }
        std::sort(cand.begin(), cand.end(), [](const Cand &a, const Cand &b) { return a.d < b.d; });
        for (const Cand &cd : cand) {
            if (cd.d > gate) break;
            if (out.of[k][size_t(cd.i)] >= 0 || used[size_t(cd.m)]) continue;
            out.of[k][size_t(cd.i)] = cd.m;
            used[size_t(cd.m)] = true;
            out.dist.push_back(cd.d);
        }
        for (size_t m = 0; m < ms.size(); m++) {
            if (used[m]) continue;
            double best = 1e30;
            for (const auto &q : id) best = std::min(best, std::hypot(ms[m].ecx - q.eu, ms[m].ecy - q.ev));
            out.unpaired.push_back({p.name, k, -1, ms[m].ecx, ms[m].ecy, best, false, 0});
        }
        if (!p.seen[k]) continue;
        for (size_t i = 0; i < id.size(); i++) {
            if (out.of[k][i] >= 0) continue;
            double best = 1e30;
            uint32_t flags = 0;
            for (const auto &m : ms) {
                const double d = std::hypot(m.ecx - id[i].eu, m.ecy - id[i].ev);
                if (d < best) {
                    best = d;
                    flags = m.flags & ~BC_FLAGS_MEASURED;
                }
            }
            out.unpaired.push_back(
                {p.name, k, int(i), id[i].u, id[i].v, best, flags != 0 && best <= gate, flags});
        }
    }
    return out;
}

std::string join_flags(uint32_t flags)
{
    std::string j;
    for (const std::string &n : flag_names(flags)) j += (j.empty() ? "" : ", ") + n;
    return j;
}

std::string describe(const Unpaired &u, double gate)
{
    char b[400];
    if (u.sphere < 0)
        std::snprintf(
            b, sizeof b,
            "%s pass, stage position %zu: a sphere measured at (%.2f, %.2f) px has no ideal point within "
            "%.1f px (the nearest is %.2f px away)",
            u.pass.c_str(), u.position, u.u, u.v, gate, u.nearest_px);
    else if (u.flagged)
        std::snprintf(
            b, sizeof b,
            "%s pass, stage position %zu: sphere %d (ideal point (%.2f, %.2f) px) was measured but flagged "
            "untrusted (%s)",
            u.pass.c_str(), u.position, u.sphere, u.u, u.v, join_flags(u.flags).c_str());
    else
        std::snprintf(
            b, sizeof b,
            "%s pass, stage position %zu: sphere %d was not seen near its ideal point (%.2f, %.2f) px "
            "(the nearest measured sphere is %s)",
            u.pass.c_str(), u.position, u.sphere, u.u, u.v,
            u.nearest_px < 1e29 ? (std::to_string(u.nearest_px).substr(0, 6) + " px away").c_str() : "none");
    return b;
}

// The board must show the rig the host was told: on the uncorrected pass the paired ellipse centres lie
// where the camera, pose and radius put them. Measured on stage_session.json: a median of 0.018 px with
// the scene's own files, 0.81 px and 24 of 384 spheres unpaired on a board running another scene. Refused:
// a median over 0.2 px, or more than 2 % of the measured spheres unpaired.
void check_rig(const Pairing &pr, const BoardOpts &opts, double gate)
{
    int unpaired_measured = 0;
    const Unpaired *first = nullptr;
    for (const auto &u : pr.unpaired)
        if (u.sphere < 0) {
            unpaired_measured++;
            if (!first) first = &u;
        }
    const double med = pr.dist.empty() ? NAN : median(pr.dist);
    if (pr.measured == 0 || unpaired_measured > pr.measured / 50 || !(med <= 0.2)) {
        char b[400];
        std::snprintf(
            b, sizeof b,
            "the board's frames do not show the rig of %s, %s and %s: %d of %d measured spheres within "
            "%.1f px of where they should be, their median distance %.3f px (at most 0.2 px expected)%s%s",
            opts.positions.c_str(), opts.camera.c_str(), opts.pose.c_str(), pr.measured - unpaired_measured,
            pr.measured, gate, med, first ? "; " : "", first ? describe(*first, gate).c_str() : "");
        throw std::runtime_error(
            std::string(b) +
            ": check that the files are this rig's (camera, pose from calibrate-camera, positions in "
            "the stage's order), and --radius-mm");
    }
}

// The radius the board's frames imply: the centre bias grows with the square of the sphere's apparent size
// (docs/geometry.md §1), so the measured ellipse-centre offsets from the ideal points are s times those the
// given radius predicts, R <- R sqrt(s) until it settles (least squares over the paired spheres, its 1 sigma
// from their scatter). Measured on stage_session.json (15 mm spheres): 13.67 +- 0.011 mm from
// --radius-mm 7.5, 15 or 30 alike (the estimate does not depend on the radius given; it reads 9 % low, the
// ellipse centres' own 0.018 px of misfit to the model being a share of offsets of 0.1-0.3 px). A radius more
// than 25 % and 5 sigma from the one the frames imply is refused: the exact correction would carry the error
// into every centre, and the rig check below cannot see it (a 7.5 mm radius moves the predicted ellipse
// centres by less than its 0.2 px median).
struct ImpliedRadius {
    double mm = NAN, sigma_mm = NAN;
    int n = 0;
};
ImpliedRadius implied_radius(const Rig &rig, const Pass &p, const Pairing &pr)
{
    struct Obs {
        double mu, mv;              // measured ellipse centre minus the ideal point, px
        std::array<double, 3> c_mm; // the centre in the camera frame
    };
    std::vector<Obs> obs;
    for (size_t k = 0; k < rig.ideal.size(); k++)
        for (size_t i = 0; i < rig.ideal[k].size(); i++) {
            const int m = pr.of[k][i];
            if (m < 0) continue;
            const Ideal &q = rig.ideal[k][i];
            const SphereRecord &r = p.frames[k][size_t(m)];
            obs.push_back({r.ecx - q.u, r.ecy - q.v, rig.camera_mm[k][i]});
        }
    ImpliedRadius out;
    out.n = int(obs.size());
    if (obs.size() < 3) return out;
    // the offsets are nearly proportional to R^2: R <- R sqrt(s), with s the least-squares scale of the
    // offsets predicted at the current R, until it settles (3-4 rounds from a radius 2x off)
    double R = rig.radius_mm, sigma_s = NAN, sc = NAN;
    for (int it = 0; it < 8; it++) {
        double mp = 0, pp = 0, rr = 0;
        std::vector<std::array<double, 2>> pred;
        for (const Obs &o : obs) {
            const SphereImage im = sphere_image(rig.cam, o.c_mm, R);
            pred.push_back({im.eu - im.u, im.ev - im.v});
            mp += o.mu * pred.back()[0] + o.mv * pred.back()[1];
            pp += pred.back()[0] * pred.back()[0] + pred.back()[1] * pred.back()[1];
        }
        if (!(pp > 0)) return out;
        sc = mp / pp;
        for (size_t j = 0; j < obs.size(); j++)
            rr += std::pow(obs[j].mu - sc * pred[j][0], 2) + std::pow(obs[j].mv - sc * pred[j][1], 2);
        sigma_s = std::sqrt(rr / double(2 * obs.size() - 1) / pp);
        if (!(sc > 0)) return out;
        const double next = R * std::sqrt(sc);
        const bool settled = std::fabs(next - R) < 1e-6 * R;
        R = next;
        if (settled) break;
    }
    out.mm = R;
    out.sigma_mm = R * sigma_s / 2;
    return out;
}

void check_radius(const ImpliedRadius &ir, const BoardOpts &opts)
{
    if (ir.n < 3) return;
    const double dev = std::fabs(ir.mm - opts.radius_mm);
    if (!std::isfinite(ir.mm) || (dev > 0.25 * ir.mm && dev > 5 * ir.sigma_mm))
        throw std::runtime_error(
            "--radius-mm " + sig3(opts.radius_mm) + ": the board's frames show spheres of radius about " +
            (std::isfinite(ir.mm) ? sig3(ir.mm) + " mm" : std::string("(no positive value)")) +
            " (from the centre bias of " + std::to_string(ir.n) +
            " spheres, which grows with the square of the radius; the check resolves about 10 % of a "
            "radius and refuses one 25 % off): give the spheres' true radius");
}

struct Score : ErrorStats {
    int unpaired = 0, flagged = 0;
};

bool is_test(size_t k, int every)
{
    return int(k % size_t(every)) == every - 1;
}

// A pass's trusted spheres on the held-out positions against their ideal points.
Score score(const Rig &rig, const Pass &p, const Pairing &pr, bool ellipse, int every)
{
    Score s;
    for (size_t k = 0; k < rig.ideal.size(); k++) {
        if (!is_test(k, every)) continue;
        for (size_t i = 0; i < rig.ideal[k].size(); i++) {
            const int m = pr.of[k][i];
            if (m < 0) {
                s.unpaired++;
                continue;
            }
            const SphereRecord &r = p.frames[k][size_t(m)];
            s.add(std::hypot((ellipse ? r.ecx : r.u) - rig.ideal[k][i].u,
                             (ellipse ? r.ecy : r.v) - rig.ideal[k][i].v));
        }
        for (const auto &r : p.frames[k]) s.flagged += (r.flags & ~BC_FLAGS_MEASURED) != 0;
    }
    return s;
}

json score_json(const Score &s)
{
    return {{"rms_px", s.rms()},
            {"worst_px", s.worst},
            {"n", s.n},
            {"flagged", s.flagged},
            {"unpaired", s.unpaired}};
}

} // namespace

// Over 80 lines on purpose: the session's steps in the order they run on the board (flash, pass, pair,
// check, fit, flash, pass, score), each on the last one's results; docs/workflows.md lists the same steps.
BoardSession run_board_session(const BoardOpts &opts)
{
    if (opts.radius_mm <= 0)
        throw UsageError("--radius-mm: the spheres' radius is needed for the exact model");
    if (opts.trigger != "host" && opts.trigger != "stage")
        throw UsageError("--trigger must be host or stage, not '" + opts.trigger + "'");
    if (!opts.move.empty() && opts.trigger != "host") throw UsageError("--move goes with --trigger host");
    const Rig rig = make_rig(opts);
    const size_t n = rig.ideal.size();
    if (n < 20)
        input_error(opts.positions,
                    "a calibration session needs at least 20 stage positions, this has " + std::to_string(n));
    BoardClient c = connect_board(opts.device);
    const BoardInfo info = parse_info(c.command(BC_MSG_INFO));
    if (info.width != rig.cam.width || info.height != rig.cam.height)
        input_error(opts.camera, "its camera is " + std::to_string(rig.cam.width) + "x" +
                                     std::to_string(rig.cam.height) + ", the board's sensor (" + info.board +
                                     ") " + std::to_string(info.width) + "x" + std::to_string(info.height));
    const auto t0 = std::chrono::steady_clock::now();
    // 1. Every position with the plain ellipse centre, checked against the rig.
    Params base;
    base.camera = rig.cam;
    base.correction = "none";
    base.radius_mm = rig.radius_mm;
    flash_params(c, to_fixed(base, "session"));
    const Pass p0 = run_pass(c, rig, opts, "uncorrected");
    const Pairing q0 = pair_spheres(rig, p0, opts.gate_px);
    // The rig first (frames of another rig say nothing of the radius), naming the radius the frames imply
    // when it is far from --radius-mm (a radius 2x off can fail the rig check itself); then the radius.
    const ImpliedRadius ir = implied_radius(rig, p0, q0);
    try {
        check_rig(q0, opts, opts.gate_px);
    } catch (const std::runtime_error &e) {
        if (std::isfinite(ir.mm) && std::fabs(ir.mm - opts.radius_mm) > 0.25 * ir.mm)
            throw std::runtime_error(std::string(e.what()) +
                                     " (the centre bias of the paired spheres implies a "
                                     "radius of about " +
                                     sig3(ir.mm) + " mm)");
        throw;
    }
    check_radius(ir, opts);
    // 2. Gu 2012's polynomial on the calibration positions, flashed with K (read back and compared).
    std::vector<Pair> pairs;
    for (size_t k = 0; k < n; k++) {
        if (is_test(k, opts.test_every)) continue;
        for (size_t i = 0; i < rig.ideal[k].size(); i++)
            if (q0.of[k][i] >= 0) {
                const SphereRecord &m = p0.frames[k][size_t(q0.of[k][i])];
                pairs.push_back({rig.ideal[k][i].u, rig.ideal[k][i].v, m.ecx, m.ecy});
            }
    }
    // flashed with K, the board applies eq. 12 to the undistorted ellipse centre: fitted there
    const PolyFitReport fit = fit_poly(undistort_pairs(pairs, rig.cam), rig.cam.cx, rig.cam.cy);
    Params poly = base;
    poly.poly = fit.poly;
    poly.correction = "poly";
    const uint32_t seq_poly = flash_params(c, to_fixed(poly, "session"));
    const Pass p1 = run_pass(c, rig, opts, "poly");
    // 3. The exact model (K, distortion and the radius).
    Params exact = base;
    exact.correction = "exact";
    const uint32_t seq_exact = flash_params(c, to_fixed(exact, "session"));
    const Pass p2 = run_pass(c, rig, opts, "exact");
    // the board's counters over the three passes
    std::map<std::string, uint32_t> st;
    double busy_us = 0;
    for (const Pass *p : {&p0, &p1, &p2}) {
        for (const char *key : {"frames", "overruns", "crc_errors", "duplicates"})
            st[key] += p->stats.at(key);
        st["worst_us"] = std::max(st["worst_us"], p->stats.at("worst_us"));
        busy_us += double(p->stats.at("mean_us")) * p->stats.at("frames");
    }
    st["mean_us"] = st["frames"] ? uint32_t(std::lround(busy_us / st["frames"])) : 0;
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Pairing q1 = pair_spheres(rig, p1, opts.gate_px), q2 = pair_spheres(rig, p2, opts.gate_px);
    const Score s0 = score(rig, p0, q0, true, opts.test_every),
                s1 = score(rig, p1, q1, false, opts.test_every),
                s2 = score(rig, p2, q2, false, opts.test_every);
    size_t ntest = 0;
    for (size_t k = 0; k < n; k++) ntest += is_test(k, opts.test_every);
    std::vector<Unpaired> unpaired = q0.unpaired;
    unpaired.insert(unpaired.end(), q1.unpaired.begin(), q1.unpaired.end());
    unpaired.insert(unpaired.end(), q2.unpaired.begin(), q2.unpaired.end());
    json jun = json::array();
    for (const auto &u : unpaired)
        jun.push_back({{"pass", u.pass},
                       {"stage_position", u.position},
                       {"sphere", u.sphere < 0 ? json(nullptr) : json(u.sphere)},
                       {"what", u.sphere < 0 ? "measured, no ideal point"
                                : u.flagged  ? "flagged"
                                             : "not seen"},
                       {"u", u.u},
                       {"v", u.v},
                       {"nearest_px", u.nearest_px < 1e29 ? json(u.nearest_px) : json(nullptr)},
                       {"message", describe(u, opts.gate_px)}});
    json jpoly = score_json(s1), jexact = score_json(s2);
    jpoly["param_seq"] = seq_poly;
    jexact["param_seq"] = seq_exact;
    json summary = {{"positions", opts.positions},
                    {"camera", opts.camera},
                    {"pose", opts.pose},
                    {"radius_mm", rig.radius_mm},
                    {"trigger", opts.trigger},
                    {"stage_positions", n},
                    {"calibration_positions", n - ntest},
                    {"test_positions", ntest},
                    {"spheres", rig.spheres},
                    {"pairs", pairs.size()},
                    {"rig_check_median_px", median(q0.dist)},
                    {"implied_radius_mm", {{"value", ir.mm}, {"sigma", ir.sigma_mm}}},
                    {"fit", {{"rms_u_px", fit.rms_u}, {"rms_v_px", fit.rms_v}, {"loo_rms_px", fit.loo_rms}}},
                    {"uncorrected", score_json(s0)},
                    {"poly", jpoly},
                    {"exact", jexact},
                    {"unpaired", jun},
                    {"extra_frames", p0.extra_frames + p1.extra_frames + p2.extra_frames},
                    {"frames_failed", p0.frames_failed + p1.frames_failed + p2.frames_failed},
                    {"frames_retried", p0.frames_retried + p1.frames_retried + p2.frames_retried},
                    {"board",
                     {{"frames", st["frames"]},
                      {"overruns", st["overruns"]},
                      {"mean_us", st["mean_us"]},
                      {"worst_us", st["worst_us"]},
                      {"crc_errors", st["crc_errors"]},
                      {"duplicates", st["duplicates"]}}},
                    {"client", {{"commands", c.stats().commands}, {"retries", c.stats().retries}}},
                    {"seconds", seconds}};
    BoardSession out;
    out.summary = std::move(summary);
    out.poly = poly;
    out.exact = exact;
    for (const auto &u : unpaired) out.unpaired.push_back(describe(u, opts.gate_px));
    out.ok = s0.n > 0 && s1.n > 0 && s2.n > 0 && p0.frames_failed + p1.frames_failed + p2.frames_failed == 0;
    return out;
}

void write_board_session(const BoardSession &s, const std::string &dir)
{
    std::filesystem::create_directories(dir);
    std::ofstream(dir + "/session.json") << s.summary.dump(1) << "\n";
    std::ofstream(dir + "/PARAMS_poly.json") << params_to_json(s.poly).dump(1) << "\n";
    std::ofstream(dir + "/PARAMS_exact.json") << params_to_json(s.exact).dump(1) << "\n";
}

// ---- the sim board's rig files ---------------------------------------------------------------

SimRigFiles write_sim_rig(const std::string &scene, const std::string &dir)
{
    const sim_scene sc = load_sim_scene(scene);
    if (!sc.staged) input_error(scene, "not a stage scene (it has no \"stage\")");
    std::filesystem::create_directories(dir);
    const Camera cam = camera_of(sc.base.cam);
    save_camera_yaml(dir + "/camera.yaml", cam);
    {
        cv::FileStorage fs(dir + "/pose.yaml", cv::FileStorage::WRITE);
        if (!fs.isOpened()) throw std::runtime_error(dir + "/pose.yaml: cannot create file");
        cv::Mat R(3, 3, CV_64F), rvec;
        for (int i = 0; i < 9; i++) R.at<double>(i / 3, i % 3) = sc.R[i];
        cv::Rodrigues(R, rvec);
        fs << "rvec" << rvec << "tvec" << (cv::Mat_<double>(3, 1) << sc.T[0], sc.T[1], sc.T[2]);
    }
    std::ofstream f(dir + "/positions.csv");
    if (!f) throw std::runtime_error(dir + "/positions.csv: cannot create file");
    f << "position,x_mm,y_mm,z_mm\n";
    char b[128];
    double radius = 0;
    for (int k = 0; k < sc.npos; k++)
        for (int i = 0; i < sc.base.nspheres; i++) {
            const auto &s = sc.base.s[i];
            std::snprintf(b, sizeof b, "%d,%.6f,%.6f,%.6f\n", k, s.c[0] + sc.pos[k][0], s.c[1] + sc.pos[k][1],
                          s.c[2] + sc.pos[k][2]);
            f << b;
            if (radius > 0 && s.r != radius)
                input_error(scene, "its spheres differ in radius (" + std::to_string(radius) + " and " +
                                       std::to_string(s.r) + " mm): a session takes one radius");
            radius = s.r;
        }
    SimRigFiles files;
    files.positions = dir + "/positions.csv";
    files.camera = dir + "/camera.yaml";
    files.pose = dir + "/pose.yaml";
    files.radius_mm = radius;
    files.stage_positions = sc.npos;
    files.spheres_per_position = sc.base.nspheres;
    return files;
}

} // namespace ballcal
