// The bodies of `ballcal sphere calibrate-camera` and `calibrate-wand` (docs/camcal.md): options in, one call
// for the solve and one for the report (camcal/calibrate.h), then what the terminal shows.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>
#include <unistd.h>

#include "camcal/calibrate.h"
#include "cli/commands.h"
#include "common/input.h"
#include "common/printable.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

void print_camera(const std::string &name, const CamCalResult &result, const json &jc, bool known,
                  const std::vector<std::string> &warnings)
{
    std::printf("%s: %d spheres, %d outline points; rms %.4f px, worst %.4f px, %d outliers\n", name.c_str(),
                result.spheres, result.points, result.rms, result.worst, result.outliers);
    std::printf("  start (%s): f %.1f %.1f, principal point %.1f %.1f\n",
                known ? "DLT on the ellipse centres" : result.init_note.c_str(), result.init.fx,
                result.init.fy, result.init.cx, result.init.cy);
    for (size_t i = 0; i < 8; i++)
        std::printf("  %-6s %s\n", result.names[i].c_str(),
                    value_pm(result.values[i], result.sigma[i]).c_str());
    std::printf("  edge blur %s px^2 (the PSF's variance with the pixel and edge operator)\n",
                value_pm(result.edge_blur, result.edge_blur_sigma).c_str());
    if (!result.grid_sigma.empty())
        std::printf("  projection 1 sigma at %s: %s px at the centre, %s px worst over the image\n",
                    depth_text(result.mean_depth_mm).c_str(),
                    sig3(result.grid_sigma[result.grid_sigma.size() / 2]).c_str(),
                    sig3(*std::max_element(result.grid_sigma.begin(), result.grid_sigma.end())).c_str());
    if (jc.contains("truth")) {
        const json &t = jc["truth"];
        std::printf("  against truth: f %+.4f%%, principal point %+.3f, %+.3f px; ",
                    t["f_error_percent"].get<double>(), t["cx_error_px"].get<double>(),
                    t["cy_error_px"].get<double>());
        if (t["heldout"].get<int>() > 0)
            std::printf("held-out centres %.4f px rms (worst %.4f, %d)\n", t["heldout_rms_px"].get<double>(),
                        t["heldout_worst_px"].get<double>(), t["heldout"].get<int>());
        else
            std::printf("no held-out positions\n");
    }
    if (jc.contains("opencv_ellipse_centres"))
        std::printf("  OpenCV calibrateCamera on ellipse centres: f %+.4f%%, principal point %+.3f, "
                    "%+.3f px; "
                    "held-out centres %.4f px rms\n",
                    jc["opencv_ellipse_centres"]["f_error_percent"].get<double>(),
                    jc["opencv_ellipse_centres"]["cx_error_px"].get<double>(),
                    jc["opencv_ellipse_centres"]["cy_error_px"].get<double>(),
                    jc["opencv_ellipse_centres"]["heldout_rms_px"].get<double>());
    for (const auto &w : warnings) std::printf("  warning: %s\n", w.c_str());
}

// A relative pose's line, from its entry in the report.
void print_relative_pose(const json &jp)
{
    std::printf("relative pose %s -> %s: rotation %.4f deg +- %.5f, translation %.2f %.2f %.2f mm",
                jp["from"].get<std::string>().c_str(), jp["to"].get<std::string>().c_str(),
                jp["rotation_deg"].get<double>(), jp["rotation_sigma_deg"].get<double>(),
                jp["tvec_mm"][0].get<double>(), jp["tvec_mm"][1].get<double>(),
                jp["tvec_mm"][2].get<double>());
    if (jp.contains("rotation_error_deg"))
        std::printf("; against truth %.5f deg", jp["rotation_error_deg"].get<double>());
    std::printf("\n");
}

std::vector<std::string> warnings_of(const json &jc)
{
    return jc["warnings"].get<std::vector<std::string>>();
}

} // namespace

int cmd_calibrate_camera(const CalibrateCameraOpts &cmd)
{
    OutDir out(cmd.out);
    CameraCalibrationOptions o = cmd.cal;
    o.progress = !cmd.json_out && isatty(2);
    const CameraCalibration c = calibrate_camera(o);
    for (const CamCalResult &r : c.cams)
        for (const auto &x : r.rejected)
            std::fprintf(stderr, "ballcal: %s: %s: left out of the solve: %s\n", r.name.c_str(),
                         printable(x.first).c_str(), x.second.c_str());
    const json jr = report_camera_calibration(c, out);
    if (cmd.json_out) {
        std::cout << jr.dump() << "\n";
        return 0;
    }
    for (size_t ci = 0; ci < c.cams.size(); ci++) {
        const json &jc = jr["cameras"][ci];
        print_camera(c.cams[ci].name, c.cams[ci], jc, c.positions_known, warnings_of(jc));
    }
    for (const json &jp : jr["relative_poses"]) print_relative_pose(jp);
    return 0;
}

namespace
{

void print_wand_cameras(const WandCalibration &cal, const json &jr)
{
    const WandCalResult &r = cal.result;
    for (size_t i = 0; i < r.cams.size(); i++) {
        const json &jc = jr["cameras"][i];
        print_camera(r.cams[i].name, r.cams[i], json::object(), false, warnings_of(jc));
        if (!cal.scores.is_null()) {
            const json &t = cal.scores[i];
            std::printf(
                "  against truth: f %+.4f%%, principal point %+.3f, %+.3f px; held-out centres %.4f px "
                "rms (worst %.4f, %d)\n",
                t["f_error_percent"].get<double>(), t["cx_error_px"].get<double>(),
                t["cy_error_px"].get<double>(), t["heldout_rms_px"].get<double>(),
                t["heldout_worst_px"].get<double>(), t["heldout"].get<int>());
        }
    }
    for (const json &jp : jr["relative_poses"]) {
        print_relative_pose(jp);
        if (jp.contains("translation_error_percent"))
            std::printf("  translation against truth: %.4f %% of the baseline\n",
                        jp["translation_error_percent"].get<double>());
    }
}

void print_wand_stage(const WandCalibration &cal, const json &sj)
{
    const WandCalResult &r = cal.result;
    std::printf(
        "stage (%s): pose in the world rvec %.6f %.6f %.6f (1 sigma %.2g %.2g %.2g rad), tvec %.3f %.3f "
        "%.3f mm (1 sigma %.2g %.2g %.2g)",
        cal.options.stage.c_str(), r.stage_rvec[0], r.stage_rvec[1], r.stage_rvec[2], r.stage_rvec_sigma[0],
        r.stage_rvec_sigma[1], r.stage_rvec_sigma[2], r.stage_tvec[0], r.stage_tvec[1], r.stage_tvec[2],
        r.stage_tvec_sigma[0], r.stage_tvec_sigma[1], r.stage_tvec_sigma[2]);
    if (sj.contains("truth"))
        std::printf("; against truth %.5f deg, %.4f mm", sj["truth"]["rotation_error_deg"].get<double>(),
                    sj["truth"]["translation_error_mm"].get<double>());
    std::printf("\n");
    for (size_t i = 0; i < r.stage_views.size(); i++)
        if (r.stage_views[i])
            std::printf("  %s: %d stage images, outline rms %.4f px\n", cal.session.cameras[i].name.c_str(),
                        r.stage_views[i], r.stage_rms[i]);
    for (const auto &x : r.stage_rejected)
        std::printf("  left out: %s: %s\n", x.first.c_str(), x.second.c_str());
}

void print_wand_views(const WandCalibration &cal, const json &jr)
{
    const WandCalResult &r = cal.result;
    std::printf("start: %s\n", r.start.c_str());
    std::printf("frames: %d of %zu used; the bar triangulated freely: %.4f mm rms off its length; %d names "
                "corrected by projection\n",
                r.frames_used, cal.session.frames.size(), r.length_rms_mm, r.renamed);
    for (const auto &x : jr["rejected"])
        std::printf("  left out: %s (frame %d, %s): %s\n", x["image"].get<std::string>().c_str(),
                    x["frame"].get<int>(), x["camera"].get<std::string>().c_str(),
                    x["why"].get<std::string>().c_str());
    for (const auto &x : jr["notes"])
        std::printf("  note: %s (frame %d): %s\n", x["image"].get<std::string>().c_str(),
                    x["frame"].get<int>(), x["note"].get<std::string>().c_str());
    if (!jr["worst_views"].empty())
        std::printf("  worst view used: %s, %.4f px rms\n",
                    jr["worst_views"][0]["image"].get<std::string>().c_str(),
                    jr["worst_views"][0]["rms_px"].get<double>());
}

// The anchor method against the outlines, both against the truth.
void print_wand_centres(const WandCalibration &cal)
{
    if (!cal.centres_error.empty()) {
        std::printf("the anchor method failed: %s\n", cal.centres_error.c_str());
        return;
    }
    if (cal.truth.is_null()) return;
    std::printf("against the anchor method (ellipse centres), errors against truth, outlines / centres:\n");
    for (size_t i = 0; i < cal.centres.cams.size(); i++) {
        const json &o = cal.scores[i], &c = cal.centres_scores[i];
        std::printf(
            "  %s: f %+.4f / %+.4f %%, cx %+.3f / %+.3f px, cy %+.3f / %+.3f px, held-out %.4f / %.4f px",
            cal.centres.cams[i].name.c_str(), o["f_error_percent"].get<double>(),
            c["f_error_percent"].get<double>(), o["cx_error_px"].get<double>(),
            c["cx_error_px"].get<double>(), o["cy_error_px"].get<double>(), c["cy_error_px"].get<double>(),
            o["heldout_rms_px"].get<double>(), c["heldout_rms_px"].get<double>());
        if (i > 0)
            std::printf(", rotation %.5f / %.5f deg, translation %.4f / %.4f %%",
                        o["rotation_error_deg"].get<double>(), c["rotation_error_deg"].get<double>(),
                        o["translation_error_percent"].get<double>(),
                        c["translation_error_percent"].get<double>());
        std::printf("\n");
    }
}

} // namespace

int cmd_calibrate_wand(const CalibrateWandOpts &cmd)
{
    OutDir out(cmd.out);
    WandCalibrationOptions o = cmd.cal;
    o.progress = !cmd.json_out && isatty(2);
    const WandCalibration w = calibrate_wand(o);
    const WandCalResult &r = w.result;
    if (!r.length_warning.empty())
        std::fprintf(stderr, "ballcal: warning: %s: %s\n", w.session.path.c_str(), r.length_warning.c_str());
    const json jr = report_wand_calibration(w, out);
    if (cmd.json_out) {
        std::cout << jr.dump() << "\n";
        return 0;
    }
    print_wand_cameras(w, jr);
    if (std::isfinite(r.length_free_sigma_mm))
        std::printf("the length against the radii: with the length free the outlines put the centres %s mm "
                    "apart, %.3g sigma (1 sigma %s mm with the stated one and the model's) from the wand's "
                    "%.6g mm\n",
                    value_pm(r.length_free_mm, r.length_free_sigma_mm).c_str(), r.length_sigmas,
                    sig3(r.length_check_sigma_mm).c_str(), w.session.wand.lengths[0].mm);
    if (jr.contains("stage")) print_wand_stage(w, jr["stage"]);
    if (jr.contains("axis")) {
        const WandAxis &ax = w.axis;
        std::printf("axis frame (frames %d, %d): origin %.2f %.2f %.2f mm in %s's frame%s\n", o.axis[0],
                    o.axis[1], ax.origin(0), ax.origin(1), ax.origin(2), r.cams[0].name.c_str(),
                    out.on() ? "; <camera>.axis.pose.yaml written" : "");
    }
    print_wand_views(w, jr);
    if (jr.contains("check_frames")) {
        const json &cf = jr["check_frames"];
        std::printf("check frames: the bar's length in %d of %zu frames not in the solve: %.4f mm rms "
                    "(%.4f %% of %.6g mm), worst %.4f mm\n",
                    cf["measured"].get<int>(), w.check_frames.size(), cf["length_rms_mm"].get<double>(),
                    cf["length_rms_percent"].get<double>(), w.session.wand.lengths[0].mm,
                    cf["length_worst_mm"].get<double>());
    }
    if (w.centres_run) print_wand_centres(w);
    return 0;
}

} // namespace ballcal::cli
