// The two camera calibrations as library calls (calibrate.h): measure, solve, score against a truth.
#include "camcal/calibrate.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>

#include <Eigen/Geometry>
#include <ceres/rotation.h>

#include "common/input.h"
#include "common/printable.h"
#include "common/rotation.h"

namespace ballcal
{

using nlohmann::json;

namespace
{

json read_truth(const std::string &path)
{
    return path.empty() ? json() : parse_json_input(read_input_file(path), path);
}

} // namespace

std::array<double, 3> json_vec3(const json &v)
{
    return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

CameraCalibration calibrate_camera(const CameraCalibrationOptions &opts)
{
    CameraCalibration c;
    c.options = opts;
    c.rig = opts.text.empty() ? load_rig(opts.rig) : parse_rig(opts.text, opts.rig);
    c.truth = read_truth(opts.truth);
    c.positions_known = c.rig.cameras[0].positions_known;
    SeenImages seen(opts.images); // one picture under two names is refused, across the cameras too
    for (const RigCamera &rc : c.rig.cameras) {
        if (opts.progress)
            std::fprintf(stderr, "  calibrate-camera: measuring %s (%zu frames)\n", rc.name.c_str(),
                         rc.frames.size());
        c.views.push_back(measure_rig_camera(rc, &seen, opts.images));
    }
    if (c.positions_known) {
        for (size_t ci = 0; ci < c.rig.cameras.size(); ci++) {
            const RigCamera &rc = c.rig.cameras[ci];
            c.cams.push_back(calibrate_camera_views(c.views[ci], c.rig.radius_mm, rc.width, rc.height,
                                                    rc.name, opts.max_rms_px));
        }
        return c;
    }
    c.cams = calibrate_rig_unknown(c.views, c.rig.radius_mm, c.rig.cameras);
    for (size_t ci = 0; ci < c.cams.size(); ci++)
        if (!(c.cams[ci].rms <= opts.max_rms_px))
            input_error(c.rig.cameras[ci].name,
                        "the outlines are left at " + sig3(c.cams[ci].rms) +
                            " px rms by the solve with unknown positions (over --max-rms-px " +
                            sig3(opts.max_rms_px) +
                            "): check radius_mm, that each image shows the same sphere, and the frames");
    return c;
}

// ---- calibrate-wand ---------------------------------------------------------------------------------

namespace
{

// --axis F1,F2: two frames of the solve, checked before anything is measured.
void check_axis_frames(const WandSession &session, const std::vector<int> &axis, const std::string &name)
{
    if (axis.size() != 2) return;
    for (int id : axis) {
        bool solve = false, check = false;
        for (const auto &f : session.frames) solve = solve || f.id == id;
        for (const auto &f : session.check_frames) check = check || f.id == id;
        if (!solve)
            input_error(session.path,
                        name + ": no frame " + std::to_string(id) + " among its frames" +
                            (check ? " (it is a check frame, which the solve does not use)" : ""));
    }
    if (axis[0] == axis[1])
        input_error(session.path, name + ": F1 and F2 are both frame " + std::to_string(axis[0]) +
                                      ": the axis needs the bar in two places");
}

// A mixed rig's RIG.json: stage-known positions, each camera one of WAND.json's by name and of its size.
Rig load_stage_rig(const std::string &path, const WandSession &session)
{
    Rig rig = load_rig(path);
    if (!rig.cameras[0].positions_known)
        input_error(path, "has no stage positions (its CSVs name images alone): a mixed rig needs "
                          "stage-known positions");
    for (const RigCamera &rc : rig.cameras) {
        size_t ci = session.cameras.size();
        for (size_t i = 0; i < session.cameras.size(); i++)
            if (session.cameras[i].name == rc.name) ci = i;
        if (ci == session.cameras.size())
            input_error(path, "camera '" + rc.name + "' is not one of WAND.json's cameras");
        if (rc.width != session.cameras[ci].width || rc.height != session.cameras[ci].height)
            input_error(path, "camera '" + rc.name + "' is " + std::to_string(rc.width) + " x " +
                                  std::to_string(rc.height) + " there and " +
                                  std::to_string(session.cameras[ci].width) + " x " +
                                  std::to_string(session.cameras[ci].height) + " in WAND.json");
    }
    return rig;
}

// The truth's cameras and held-out balls carried into the calibration's world, as score_camera reads them:
// per camera {fx, fy, cx, cy, heldout: [{stage_mm, u, v}]}. The calibration's world (camera 0's frame as
// solved) is the truth's camera 0 frame only up to the gauge the outlines leave (a small rotation that
// trades against the principal points): the truth's world is carried into it by the rigid motion that
// best fits the solve's ball centres of the frames it used to the truth's (Umeyama).
json wand_truth_camera(const json &truth, size_t ci, const Eigen::Matrix3d &R, const Eigen::Vector3d &t)
{
    json tc = truth["cameras"][ci];
    tc["heldout"] = json::array();
    const std::string cam = tc["name"].get<std::string>();
    for (const auto &f : truth["heldout"])
        for (const auto &b : f["balls"]) {
            const std::array<double, 3> c = json_vec3(b["center_mm"]);
            const Eigen::Vector3d X = R * Eigen::Vector3d(c[0], c[1], c[2]) + t;
            tc["heldout"].push_back(
                {{"stage_mm", {X(0), X(1), X(2)}}, {"u", b["proj"][cam][0]}, {"v", b["proj"][cam][1]}});
        }
    return tc;
}

// The rigid motion truth world -> the solve's world from the frames the solve used; its rms, mm.
double wand_alignment(const WandSession &session, const WandCalResult &result, const json &truth,
                      Eigen::Matrix3d &R, Eigen::Vector3d &t)
{
    std::map<int, const json *> tf;
    for (const auto &f : truth["frames"]) tf[f["frame"].get<int>()] = &f;
    std::vector<Eigen::Vector3d> a, b;
    for (size_t f = 0; f < session.frames.size(); f++) {
        if (result.frames[f].rejected || !tf.count(session.frames[f].id)) continue;
        const json &balls = (*tf[session.frames[f].id])["balls"];
        std::vector<Eigen::Vector3d> T, E;
        for (size_t k = 0; k < session.wand.balls.size() && k < balls.size(); k++) {
            const auto P = wand_ball(session, result, f, k);
            const std::array<double, 3> c = json_vec3(balls[k]["center_mm"]);
            T.emplace_back(c[0], c[1], c[2]);
            E.emplace_back(P[0], P[1], P[2]);
        }
        if (session.wand.symmetric() && T.size() == 2) { // its ends are not named: the middle
            a.push_back(0.5 * (T[0] + T[1]));
            b.push_back(0.5 * (E[0] + E[1]));
        } else {
            a.insert(a.end(), T.begin(), T.end());
            b.insert(b.end(), E.begin(), E.end());
        }
    }
    const RigidMotion m = fit_rigid_motion(a, b);
    R = m.R;
    t = m.t;
    return m.rms;
}

// The cameras of one wand solve against the truth: f, principal point, relative pose, held-out centres.
json wand_scores(const WandSession &session, const WandCalResult &result, const json &truth)
{
    json out = json::array();
    Eigen::Matrix3d Ra;
    Eigen::Vector3d ta;
    const double arms = wand_alignment(session, result, truth, Ra, ta);
    for (size_t i = 0; i < result.cams.size() && i < truth["cameras"].size(); i++) {
        const CamScore sc = score_camera(result.cams[i].cam, result.cams[i].rvec, result.cams[i].tvec,
                                         wand_truth_camera(truth, i, Ra, ta));
        json j = {{"name", result.cams[i].name},
                  {"f_error_percent", sc.f_err_pct},
                  {"fy_error_percent", sc.fy_err_pct},
                  {"cx_error_px", sc.cx_err},
                  {"cy_error_px", sc.cy_err},
                  {"heldout_rms_px", sc.heldout_rms},
                  {"heldout_worst_px", sc.heldout_worst},
                  {"heldout", sc.heldout},
                  {"ball_centres_rms_mm", arms}};
        if (i > 0) {
            const json &c0 = truth["cameras"][0], &ci = truth["cameras"][i];
            const RelativePose p = relative_pose(result.cams[0], result.cams[i]);
            j["rotation_error_deg"] = rotation_error_deg(p, json_vec3(c0["rvec"]), json_vec3(ci["rvec"]));
            // the true relative translation: t_i - R_rel t_0 (X_i = R_i R_0^T (X_0 - t_0) + t_i)
            const std::array<double, 3> rv0 = json_vec3(c0["rvec"]), rvi = json_vec3(ci["rvec"]), t0 = json_vec3(c0["tvec"]),
                                        ti = json_vec3(ci["tvec"]);
            const std::array<double, 3> nrv0 = {-rv0[0], -rv0[1], -rv0[2]};
            const double mt0[3] = {-t0[0], -t0[1], -t0[2]};
            double R0t[3], Rit[3];
            ceres::AngleAxisRotatePoint(nrv0.data(), mt0, R0t);
            ceres::AngleAxisRotatePoint(rvi.data(), R0t, Rit);
            const double tt[3] = {Rit[0] + ti[0], Rit[1] + ti[1], Rit[2] + ti[2]};
            const double e = std::hypot(p.tvec_mm[0] - tt[0], p.tvec_mm[1] - tt[1], p.tvec_mm[2] - tt[2]);
            j["translation_error_percent"] = 100 * e / std::hypot(tt[0], tt[1], tt[2]);
        }
        out.push_back(j);
    }
    return out;
}

} // namespace

WandCalibration calibrate_wand(const WandCalibrationOptions &opts)
{
    WandCalibration w;
    w.options = opts;
    w.session = opts.text.empty() ? load_wand_session(opts.wand) : parse_wand_session(opts.text, opts.wand);
    const WandSession &s = w.session;
    check_axis_frames(s, opts.axis, opts.axis_name);
    w.truth = read_truth(opts.truth);
    const Rig rig = opts.stage.empty() ? Rig{} : load_stage_rig(opts.stage, s);
    // every image measured before the solve, check frames too: one picture under two names is refused
    SeenImages seen(opts.images);
    const std::vector<WandObs> obs = measure_wand_frames(s, s.frames, opts.progress, &seen, opts.images);
    const std::vector<WandObs> cobs =
        measure_wand_frames(s, s.check_frames, opts.progress, &seen, opts.images);
    WandCalOptions opt;
    opt.max_rms_px = opts.max_rms_px;
    if (!opts.stage.empty()) { // a mixed rig: the stage's spheres, each camera's by its name in WAND.json
        w.stage.radius_mm = rig.radius_mm;
        w.stage.views.resize(s.cameras.size());
        for (const RigCamera &rc : rig.cameras)
            for (size_t i = 0; i < s.cameras.size(); i++)
                if (s.cameras[i].name == rc.name)
                    w.stage.views[i] = measure_rig_camera(rc, &seen, opts.images);
        opt.stage = &w.stage;
    }
    w.result = calibrate_wand(s, obs, opt);
    // everything the output holds is computed before anything is written: the axis frame, the check frames
    if (opts.axis.size() == 2) w.axis = wand_axis(s, w.result, opts.axis[0], opts.axis[1]);
    if (!s.check_frames.empty()) w.check_frames = check_wand_frames(s, w.result, cobs, s.check_frames.size());
    if (!w.truth.is_null()) w.scores = wand_scores(s, w.result, w.truth);
    if (opts.centres) { // the anchor method on the same frames
        w.centres_run = true;
        WandCalOptions co;
        co.centres_only = true;
        co.max_rms_px = 10;
        try {
            w.centres = calibrate_wand(s, obs, co);
            if (!w.truth.is_null()) w.centres_scores = wand_scores(s, w.centres, w.truth);
        } catch (const std::runtime_error &e) {
            w.centres_error = e.what();
        }
    }
    return w;
}

} // namespace ballcal
