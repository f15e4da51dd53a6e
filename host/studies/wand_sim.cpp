#include "studies/wand_sim.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <stdexcept>

#include <Eigen/Geometry>

#include "common/camera.h"
#include "common/exit_codes.h"
#include "common/image_io.h"
#include "common/progress.h"
#include "common/stats.h"
#include "sim/scene.h"

namespace ballcal
{

using nlohmann::json;

namespace
{

// The bar's motion, as a hand waves it: its middle on a smooth closed curve through the volume (three
// sines of incommensurate rates), its direction turning smoothly over the whole sphere of directions.
struct WandPath {
    double w[3], p[3], wd[2], pd[2];
    explicit WandPath(uint64_t seed)
    {
        std::mt19937_64 rng(seed);
        std::uniform_real_distribution<double> U(0, 2 * M_PI);
        const double rates[3] = {1.0, 1.618, 2.414}, drates[2] = {0.73, 1.31};
        for (int k = 0; k < 3; k++) {
            w[k] = rates[k];
            p[k] = U(rng);
        }
        for (int k = 0; k < 2; k++) {
            wd[k] = drates[k];
            pd[k] = U(rng);
        }
    }
    Eigen::Vector3d middle(double t) const
    {
        return {260 * std::sin(w[0] * t + p[0]), 190 * std::sin(w[1] * t + p[1]),
                170 * std::sin(w[2] * t + p[2])};
    }
    Eigen::Vector3d direction(double t) const
    {
        const double az = 3.0 * std::sin(wd[0] * t + pd[0]) + wd[1] * t,
                     el = 1.2 * std::sin(wd[1] * t + pd[1]);
        return {std::cos(el) * std::cos(az), std::sin(el), std::cos(el) * std::sin(az)};
    }
};

// Both balls wholly in every camera's frame and apart in every image (their outlines 8 px clear of each
// other, so that each is measured on its own).
bool seen_apart(const std::vector<SimCam> &cams, const Eigen::Vector3d &a, double ra,
                const Eigen::Vector3d &b, double rb)
{
    for (const auto &c : cams) {
        double ua, va, ub, vb;
        if (!sphere_visible(c, a, ra, &ua, &va) || !sphere_visible(c, b, rb, &ub, &vb)) return false;
        const double za = (c.R * a + c.t)(2), zb = (c.R * b + c.t)(2);
        const double pa = c.cam.fx * ra / za * 1.1, pb = c.cam.fx * rb / zb * 1.1;
        if (std::hypot(ua - ub, va - vb) < pa + pb + 8) return false;
    }
    return true;
}

json ball_truth(const std::vector<SimCam> &cams, const char *name, const Eigen::Vector3d &P, double r)
{
    json proj = json::object();
    for (size_t i = 0; i < cams.size(); i++) {
        bcr_scene sc;
        bcr_scene_default(&sc);
        sc.cam = cams[i].cam;
        sc.nspheres = 1;
        const Eigen::Vector3d X = cams[i].R * P + cams[i].t;
        sc.s[0] = {{X(0), X(1), X(2)}, r};
        double u, v, uu, vu;
        bcr_truth(&sc, 0, &u, &v, &uu, &vu);
        proj["cam" + std::to_string(i)] = {u, v};
    }
    return {{"name", name}, {"radius_mm", r}, {"center_mm", {P(0), P(1), P(2)}}, {"proj", proj}};
}

} // namespace

WandLayout wand_layout(const WandSimSpec &spec)
{
    const RigSimSpec &r = spec.rig;
    if (r.cameras < 2 || r.cameras > 8) throw UsageError("wand-simulate: 2..8 cameras");
    if (spec.frames < 1 || spec.heldout < 0)
        throw UsageError("wand-simulate: --frames 1 or more, --heldout 0 or more");
    if (!(spec.radius_a_mm > 0 && spec.radius_b_mm > 0))
        throw UsageError("wand-simulate: positive ball radii");
    if (!(spec.length_mm > spec.radius_a_mm + spec.radius_b_mm))
        throw UsageError(
            "wand-simulate: --length-mm must exceed the sum of the radii (the balls would touch)");
    WandLayout L;
    for (int i = 0; i < r.cameras; i++) L.cams.push_back(sim_camera(r, i));
    const WandPath path(r.seed);
    // Sample the path at a hand's pace, keeping the poses every camera sees with the balls apart.
    const int want = spec.frames + spec.heldout;
    for (int k = 0; k < 200000 && int(L.poses.size()) < want; k++) {
        const double t = 0.0377 * k;
        const Eigen::Vector3d m = path.middle(t), d = path.direction(t);
        const Eigen::Vector3d a = m - 0.5 * spec.length_mm * d, b = m + 0.5 * spec.length_mm * d;
        if (seen_apart(L.cams, a, spec.radius_a_mm, b, spec.radius_b_mm)) L.poses.emplace_back(a, b);
    }
    if (int(L.poses.size()) < want)
        throw std::runtime_error(
            "wand-simulate: only " + std::to_string(L.poses.size()) + " of " + std::to_string(want) +
            " poses are seen by every camera: fewer cameras, a smaller --separation-deg or a "
            "shorter --length-mm");
    return L;
}

bcr_scene wand_scene(const WandSimSpec &spec, const SimCam &sim_cam,
                     const std::pair<Eigen::Vector3d, Eigen::Vector3d> &p, uint64_t seed)
{
    bcr_scene sc;
    bcr_scene_default(&sc);
    sc.cam = sim_cam.cam;
    sc.noise = spec.rig.noise_dn;
    sc.blur = spec.rig.blur_px;
    sc.bits = spec.rig.bits;
    sc.seed = seed;
    sc.nspheres = 2;
    const Eigen::Vector3d Xa = sim_cam.R * p.first + sim_cam.t, Xb = sim_cam.R * p.second + sim_cam.t;
    sc.s[0] = {{Xa(0), Xa(1), Xa(2)}, spec.radius_a_mm};
    sc.s[1] = {{Xb(0), Xb(1), Xb(2)}, spec.radius_b_mm};
    return sc;
}

json simulate_wand(const WandSimSpec &spec, const std::string &dir, bool progress)
{
    const RigSimSpec &r = spec.rig;
    const WandLayout L = wand_layout(spec);
    const std::vector<SimCam> &cams = L.cams;
    const auto &poses = L.poses;
    const int want = spec.frames + spec.heldout;
    std::filesystem::create_directories(dir);
    json wand = {{"format", "ballcal-wand"},
                 {"version", 1},
                 {"wand",
                  {{"balls",
                    {{{"name", "A"}, {"radius_mm", spec.radius_a_mm}},
                     {{"name", "B"}, {"radius_mm", spec.radius_b_mm}}}},
                   {"lengths",
                    {{{"balls", {"A", "B"}}, {"mm", spec.length_mm}, {"sigma_mm", spec.length_sigma_mm}}}}}},
                 {"cameras", json::array()},
                 {"frames", json::array()},
                 {"check_frames", json::array()}};
    json truth = {{"format", "ballcal-wand-truth"},
                  {"cameras", json::array()},
                  {"frames", json::array()},
                  {"heldout", json::array()}};
    for (int i = 0; i < r.cameras; i++) {
        const SimCam &c = cams[size_t(i)];
        const std::string name = "cam" + std::to_string(i);
        std::filesystem::create_directories(dir + "/" + name);
        wand["cameras"].push_back({{"name", name}, {"width", r.width}, {"height", r.height}});
        truth["cameras"].push_back(sim_camera_truth(c, name));
        save_camera_yaml(dir + "/" + name + ".truth.yaml", camera_of(c.cam));
    }
    Progress pr("wand-simulate: frames", size_t(want), progress);
    for (int k = 0; k < want; k++) {
        const auto &[a, b] = poses[size_t(k)];
        json ft = {{"frame", k},
                   {"balls",
                    {ball_truth(cams, "A", a, spec.radius_a_mm), ball_truth(cams, "B", b, spec.radius_b_mm)}},
                   {"length_mm", (a - b).norm()}};
        // held out: rendered, but listed as check frames, which the calibration measures only after its solve
        truth[k >= spec.frames ? "heldout" : "frames"].push_back(ft);
        json images = json::object();
        for (int i = 0; i < r.cameras; i++) {
            const bcr_scene sc = wand_scene(spec, cams[size_t(i)], poses[size_t(k)],
                                            r.seed * 1000003 + uint64_t(i) * 1009 + uint64_t(k));
            char fn[64];
            std::snprintf(fn, sizeof fn, "cam%d/f%04d.pgm", i, k);
            save_pgm(dir + "/" + fn, render_image(sc));
            images["cam" + std::to_string(i)] = fn;
        }
        wand[k >= spec.frames ? "check_frames" : "frames"].push_back({{"frame", k}, {"images", images}});
        pr.update(size_t(k + 1));
    }
    pr.done();
    std::ofstream(dir + "/wand.json") << wand.dump(1) << "\n";
    std::ofstream(dir + "/truth.json") << truth.dump(1) << "\n";
    return {{"dir", dir},           {"wand", dir + "/wand.json"}, {"truth", dir + "/truth.json"},
            {"cameras", r.cameras}, {"frames", spec.frames},      {"heldout", spec.heldout}};
}

} // namespace ballcal

// ---- the Monte Carlo check of calibrate-wand's 1 sigma ----------------------------------------------

namespace ballcal
{

namespace
{

// The session as calibrate_wand reads it, in memory: the spec's bar and cameras, the frames' ids.
WandSession study_session(const WandSimSpec &spec)
{
    WandSession ses;
    ses.path = "wand-study";
    ses.wand.balls = {{"A", spec.radius_a_mm}, {"B", spec.radius_b_mm}};
    ses.wand.lengths = {{0, 1, spec.length_mm, spec.length_sigma_mm}};
    for (int i = 0; i < spec.rig.cameras; i++)
        ses.cameras.push_back({"cam" + std::to_string(i), spec.rig.width, spec.rig.height, 0});
    for (int k = 0; k < spec.frames; k++) {
        WandSession::Frame f;
        f.id = k;
        for (int i = 0; i < spec.rig.cameras; i++) {
            char fn[64];
            std::snprintf(fn, sizeof fn, "cam%d/f%04d", i, k);
            f.images.push_back(fn);
        }
        ses.frames.push_back(f);
    }
    return ses;
}
} // namespace

WandMc wand_monte_carlo(const WandSimSpec &spec, int trials, bool progress)
{
    if (trials < 2) throw UsageError("wand-study: --trials 2 or more");
    const WandLayout L = wand_layout(spec);
    const WandSession ses = study_session(spec);
    // per parameter: every trial's estimate and reported 1 sigma
    std::vector<std::string> names;
    std::vector<std::vector<double>> est, sig;
    WandMc r;
    bc_workspace ws{};
    Progress pr("wand-study: trials", size_t(trials), progress);
    for (int t = 0; t < trials; t++) {
        std::vector<WandObs> obs;
        for (int k = 0; k < spec.frames; k++)
            for (int i = 0; i < spec.rig.cameras; i++) {
                const bcr_scene sc = wand_scene(spec, L.cams[size_t(i)], L.poses[size_t(k)],
                                                spec.rig.seed * 7919 + uint64_t(t) * 104729 +
                                                    uint64_t(i) * 1009 + uint64_t(k));
                measure_wand_image(render_image(sc), size_t(k), size_t(i), ws, obs);
            }
        WandCalResult cr;
        try {
            cr = calibrate_wand(ses, obs, WandCalOptions{});
        } catch (const std::runtime_error &e) {
            r.failed.push_back("trial " + std::to_string(t) + ": " + e.what());
            pr.update(size_t(t + 1));
            continue;
        }
        std::vector<std::pair<std::string, std::pair<double, double>>> row;
        for (size_t i = 0; i < cr.cams.size(); i++) {
            const CamCalResult &c = cr.cams[i];
            for (size_t q : {size_t(0), size_t(1), size_t(2), size_t(3), size_t(4)})
                row.push_back({c.name + "." + c.names[q], {c.values[q], c.sigma[q]}});
            if (i > 0)
                for (size_t q = 8; q < 14; q++)
                    row.push_back({c.name + "." + c.names[q], {c.values[q], c.sigma[q]}});
        }
        if (names.empty()) {
            for (const auto &x : row) names.push_back(x.first);
            est.assign(names.size(), {});
            sig.assign(names.size(), {});
        }
        for (size_t q = 0; q < row.size() && q < names.size(); q++) {
            est[q].push_back(row[q].second.first);
            sig[q].push_back(row[q].second.second);
        }
        r.trials++;
        pr.update(size_t(t + 1));
    }
    pr.done();
    if (r.trials < 2)
        throw std::runtime_error("wand-study: fewer than two trials calibrated:\n  " +
                                 (r.failed.empty() ? std::string() : r.failed[0]));
    for (size_t q = 0; q < names.size(); q++) {
        double s2 = 0;
        for (double x : sig[q]) s2 += x * x / double(sig[q].size());
        r.rows.push_back({names[q], std::sqrt(s2), sample_sd(est[q])});
    }
    return r;
}

} // namespace ballcal
