// The rig renderer (sphere rig-simulate) and the Monte Carlo check of calibrate-camera's 1 sigma
// (sphere rig-study).
#include "studies/rig_sim.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <opencv2/calib3d.hpp>
#include <unistd.h>

#include "bc_render.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "common/progress.h"
#include "common/stats.h"
#include "common/exit_codes.h"
#include "common/input.h"
#include "common/lens.h"
#include "common/plot.h"
#include "sim/scene.h"

namespace ballcal
{

using nlohmann::json;

// ---- the rig renderer ---------------------------------------------------------------------

SimCam sim_camera(const RigSimSpec &spec, int i)
{
    SimCam c{};
    c.cam.width = spec.width;
    c.cam.height = spec.height;
    c.cam.fx = spec.f * (1 + 0.04 * i);
    c.cam.fy = c.cam.fx * 1.0003;
    c.cam.cx = (spec.width - 1) / 2.0 + 7.3 - 11.0 * i;
    c.cam.cy = (spec.height - 1) / 2.0 - 5.1 + 4.0 * i;
    c.cam.dist[0] = spec.k1 * (1 - 0.3 * i);
    c.cam.dist[1] = 0.06;
    c.cam.dist[2] = 0.0004;
    c.cam.dist[3] = -0.0003;
    c.cam.dist[4] = 0;
    const double th = (i - (spec.cameras - 1) / 2.0) * spec.sep_deg * M_PI / 180;
    const Eigen::Vector3d ctr(-spec.distance_mm * std::sin(th), 0,
                              -spec.distance_mm * std::cos(th)); // camera centre
    const Eigen::Vector3d z = -ctr.normalized(), y(0, 1, 0), x = y.cross(z);
    c.R.row(0) = x;
    c.R.row(1) = y;
    c.R.row(2) = z;
    c.t = -c.R * ctr;
    return c;
}

bool sphere_visible(const SimCam &sim_cam, const Eigen::Vector3d &P, double radius_mm, double *u, double *v)
{
    const Eigen::Vector3d X = sim_cam.R * P + sim_cam.t;
    if (X(2) < 100) return false;
    double xd, yd;
    bcr_distort(&sim_cam.cam, X(0) / X(2), X(1) / X(2), &xd, &yd);
    *u = sim_cam.cam.fx * xd + sim_cam.cam.cx;
    *v = sim_cam.cam.fy * yd + sim_cam.cam.cy;
    const double rpx = sim_cam.cam.fx * radius_mm / X(2) * 1.15 + 12;
    return *u > rpx && *v > rpx && *u < sim_cam.cam.width - 1 - rpx && *v < sim_cam.cam.height - 1 - rpx;
}

namespace
{
// the cameras and the stage positions every camera sees (positions, then held-out ones)
void rig_layout(const RigSimSpec &spec, std::vector<SimCam> &cams, std::vector<Eigen::Vector3d> &pos)
{
    if (spec.cameras < 1 || spec.cameras > 8) throw std::runtime_error("rig-simulate: 1..8 cameras");
    if (spec.positions < 6) throw std::runtime_error("rig-simulate: 6 or more positions");
    for (int i = 0; i < spec.cameras; i++) cams.push_back(sim_camera(spec, i));
    // stage positions seen by every camera, spread through the volume
    std::mt19937_64 rng(spec.seed);
    std::uniform_real_distribution<double> U(-1, 1);
    for (int tries = 0; tries < 200000 && int(pos.size()) < spec.positions + spec.heldout; tries++) {
        const Eigen::Vector3d P(300 * U(rng), 220 * U(rng), 200 * U(rng));
        bool ok = true;
        for (const auto &c : cams) {
            double u, v;
            ok = ok && sphere_visible(c, P, spec.radius_mm, &u, &v);
        }
        if (ok) pos.push_back(P);
    }
    if (int(pos.size()) < spec.positions + spec.heldout)
        throw std::runtime_error(
            "rig-simulate: too few positions are seen by every camera; reduce --separation-deg");
}

bcr_scene frame_scene(const RigSimSpec &spec, const SimCam &sim_cam, const Eigen::Vector3d &P, uint64_t seed)
{
    bcr_scene sc;
    bcr_scene_default(&sc);
    sc.cam = sim_cam.cam;
    sc.noise = spec.noise_dn;
    sc.blur = spec.blur_px;
    sc.bits = spec.bits;
    sc.seed = seed;
    sc.nspheres = 1;
    const Eigen::Vector3d X = sim_cam.R * P + sim_cam.t;
    sc.s[0] = {{X(0), X(1), X(2)}, spec.radius_mm};
    return sc;
}
} // namespace

json sim_camera_truth(const SimCam &sim_cam, const std::string &name)
{
    Eigen::AngleAxisd aa(sim_cam.R);
    const Eigen::Vector3d rv = aa.angle() * aa.axis();
    return {{"name", name},
            {"fx", sim_cam.cam.fx},
            {"fy", sim_cam.cam.fy},
            {"cx", sim_cam.cam.cx},
            {"cy", sim_cam.cam.cy},
            {"dist",
             {sim_cam.cam.dist[0], sim_cam.cam.dist[1], sim_cam.cam.dist[2], sim_cam.cam.dist[3],
              sim_cam.cam.dist[4]}},
            {"rvec", {rv(0), rv(1), rv(2)}},
            {"tvec", {sim_cam.t(0), sim_cam.t(1), sim_cam.t(2)}}};
}

json simulate_rig(const RigSimSpec &spec, const std::string &dir, bool progress)
{
    std::vector<SimCam> cams;
    std::vector<Eigen::Vector3d> pos;
    rig_layout(spec, cams, pos);
    std::filesystem::create_directories(dir);
    json rig = {{"radius_mm", spec.radius_mm}, {"cameras", json::array()}};
    json truth = {{"cameras", json::array()}, {"radius_mm", spec.radius_mm}};
    Progress pr("rig-simulate: frames", size_t(spec.cameras) * pos.size(), progress);
    for (int i = 0; i < spec.cameras; i++) {
        const SimCam &c = cams[size_t(i)];
        const std::string name = "cam" + std::to_string(i);
        std::filesystem::create_directories(dir + "/" + name);
        std::ofstream csv(dir + "/" + name + ".csv");
        csv << (spec.unknown_positions ? "image\n" : "image,x_mm,y_mm,z_mm\n");
        json held = json::array();
        for (size_t k = 0; k < pos.size(); k++) {
            bcr_scene sc = frame_scene(spec, c, pos[k], spec.seed * 1000003 + uint64_t(i) * 1009 + k);
            double u, v, uu, vu;
            bcr_truth(&sc, 0, &u, &v, &uu, &vu);
            if (int(k) >= spec.positions) { // held out: truth only
                held.push_back({{"stage_mm", {pos[k](0), pos[k](1), pos[k](2)}}, {"u", u}, {"v", v}});
                continue;
            }
            char fn[64];
            std::snprintf(fn, sizeof fn, "%s/p%03zu.pgm", name.c_str(), k);
            save_pgm(dir + "/" + fn, render_image(sc));
            if (spec.unknown_positions)
                csv << fn << "\n";
            else
                csv << fn << "," << pos[k](0) << "," << pos[k](1) << "," << pos[k](2) << "\n";
            pr.update(size_t(i) * pos.size() + k + 1, name);
        }
        rig["cameras"].push_back({{"name", name},
                                  {"positions", name + ".csv"},
                                  {"width", spec.width},
                                  {"height", spec.height},
                                  {"f_guess", std::round(spec.f)}});
        json ct = sim_camera_truth(c, name);
        ct["heldout"] = held;
        truth["cameras"].push_back(ct);
    }
    pr.done();
    std::ofstream(dir + "/rig.json") << rig.dump(1) << "\n";
    std::ofstream(dir + "/truth.json") << truth.dump(1) << "\n";
    return truth;
}

namespace
{
// One trial's views: fresh noise (seeded by trial and position) over the noise-free renders, each frame
// measured by the double engine; frames without exactly one sphere are left out.
std::vector<SphereView> trial_views(const RigSimSpec &spec, const std::vector<bcr_scene> &sc,
                                    const std::vector<std::vector<float>> &clean,
                                    const std::vector<Eigen::Vector3d> &pos, int t, bc_workspace &ws)
{
    Params dp;
    dp.correction = "none";
    const bc_params bp = to_fixed(dp);
    const size_t npx = size_t(spec.width) * size_t(spec.height);
    std::vector<uint16_t> px(npx);
    std::vector<SphereView> views;
    for (int k = 0; k < spec.positions; k++) {
        bcr_quantise_f(&sc[size_t(k)], clean[size_t(k)].data(), px.data(),
                       spec.seed * 7919 + uint64_t(t) * 104729 + uint64_t(k));
        Image img;
        img.width = uint32_t(spec.width);
        img.height = uint32_t(spec.height);
        img.bits = uint8_t(spec.bits);
        img.data.resize(npx);
        for (size_t i = 0; i < npx; i++) img.data[i] = uint8_t(px[i]);
        const FrameOut fo = detect_float(img, bp, from_fixed(bp), ws);
        if (fo.spheres.size() != 1) continue;
        SphereView v;
        v.pos_mm = {pos[size_t(k)](0), pos[size_t(k)](1), pos[size_t(k)](2)};
        v.edge = fo.spheres[0].edge;
        v.ecx = fo.spheres[0].ecx;
        v.ecy = fo.spheres[0].ecy;
        views.push_back(v);
    }
    return views;
}

// The two fixed stage points of the study: where the true camera images the image centre and (15 %, 15 %) of
// the frame, at the first trial's mean depth.
std::array<std::array<double, 3>, 2> study_points(const RigSimSpec &spec, const SimCam &sim_cam,
                                                  const CamCalResult &cr)
{
    CamCalResult tr = cr;
    tr.cam = camera_of(sim_cam.cam);
    Eigen::AngleAxisd aa(sim_cam.R);
    const Eigen::Vector3d rv = aa.angle() * aa.axis();
    tr.rvec = {rv(0), rv(1), rv(2)};
    tr.tvec = {sim_cam.t(0), sim_cam.t(1), sim_cam.t(2)};
    return {stage_point_at(tr, 0.5 * (spec.width - 1), 0.5 * (spec.height - 1), cr.mean_depth_mm),
            stage_point_at(tr, 0.15 * (spec.width - 1), 0.15 * (spec.height - 1), cr.mean_depth_mm)};
}

} // namespace

CamMc camcal_monte_carlo(const RigSimSpec &spec, int trials, bool progress)
{
    std::vector<SimCam> cams;
    std::vector<Eigen::Vector3d> pos;
    rig_layout(spec, cams, pos);
    const SimCam &c = cams[0];
    // noise-free renders once; each trial draws fresh noise over them
    std::vector<bcr_scene> sc;
    std::vector<std::vector<float>> clean;
    const size_t npx = size_t(spec.width) * size_t(spec.height);
    std::vector<double> work(2 * npx);
    for (int k = 0; k < spec.positions; k++) {
        sc.push_back(frame_scene(spec, c, pos[size_t(k)], 0));
        if (bcr_render_clean(&sc.back(), work.data()) != 0)
            throw std::runtime_error("monte carlo: render failed");
        clean.emplace_back(work.begin(), work.begin() + long(npx));
    }
    bc_workspace ws{};
    Progress mc("rig-study: trials", size_t(trials), progress);
    CamMc r;
    r.trials = trials;
    std::vector<std::vector<double>> est;
    std::vector<double> sig2;
    std::array<std::array<double, 3>, 2> X{};
    std::array<std::vector<std::array<double, 2>>, 2> uv;
    std::array<double, 2> psig2{};
    for (int t = 0; t < trials; t++) {
        const CamCalResult cr = calibrate_camera_views(trial_views(spec, sc, clean, pos, t, ws),
                                                       spec.radius_mm, spec.width, spec.height, "mc");
        if (t == 0) {
            r.names.assign(cr.names.begin(), cr.names.begin() + 8);
            est.assign(8, {});
            sig2.assign(8, 0.0);
            X = study_points(spec, c, cr);
        }
        for (size_t i = 0; i < 8; i++) {
            est[i].push_back(cr.values[i]);
            sig2[i] += cr.sigma[i] * cr.sigma[i] / trials;
        }
        for (int q = 0; q < 2; q++) {
            uv[size_t(q)].push_back(project_center(cr.cam, cr.rvec, cr.tvec, X[size_t(q)]));
            const double ps = projection_sigma(cr, X[size_t(q)]);
            psig2[size_t(q)] += ps * ps / trials;
        }
        mc.update(size_t(t + 1));
    }
    mc.done();
    for (size_t i = 0; i < 8; i++) {
        r.observed.push_back(sample_sd(est[i]));
        r.predicted.push_back(std::sqrt(sig2[i]));
    }
    for (int q = 0; q < 2; q++) {
        std::vector<double> a, b;
        for (const auto &p : uv[size_t(q)]) {
            a.push_back(p[0]);
            b.push_back(p[1]);
        }
        r.proj_observed[size_t(q)] = std::hypot(sample_sd(a), sample_sd(b));
        r.proj_predicted[size_t(q)] = std::sqrt(psig2[size_t(q)]);
    }
    return r;
}

} // namespace ballcal
