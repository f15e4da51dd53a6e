// `ballcal sphere detect | render | score`: the command bodies of the sphere tool on files.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <memory>

#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "common/camera.h"
#include "common/stats.h"
#include "common/image_io.h"
#include "common/input.h"
#include "sim/scene.h"
#include "sphere/engine.h"
#include "sphere/photometric.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

json sphere_json(const SphereOut &s)
{
    json j = {
        {"u", s.u},
        {"v", s.v},
        {"u_undistorted", s.u_und},
        {"v_undistorted", s.v_und},
        {"ellipse", {{"cx", s.ecx}, {"cy", s.ecy}, {"a", s.ea}, {"b", s.eb}, {"angle_deg", s.eangle}}},
        {"edge_points", s.edge_points},
        {"rays", s.rays},
        {"arc_coverage_deg", s.arc_deg},
        {"fit_rms_px", s.fit_rms},
        {"contrast", s.contrast},
        // the centre's pull from shading, 6.5 px per unit of the harmonic (4-9 measured, docs/accuracy.md)
        {"shade",
         {{"cos", s.shade[0]},
          {"sin", s.shade[1]},
          {"sigma", s.shade_noise},
          {"shift_px_estimate", 6.5 * std::hypot(s.shade[0], s.shade[1])}}},
        {"flags", flag_names(s.flags)}};
    if (s.has_3d) j["center_mm"] = s.center_mm;
    return j;
}

// Why a frame gave no blobs at all: its two grey classes are too close.
std::string frame_flat_reason(const Image &img, const bc_params &bp)
{
    return "the frame's dark and bright classes differ by less than min_contrast " +
           std::to_string(bp.det.min_contrast) + " DN at 8-bit scale (the data is " +
           std::to_string(img.bits) + "-bit; set --bits or --min-contrast if that is wrong)";
}

// The correction and camera a detect run uses, from its options; EXIT_USAGE with a message when they
// do not fit together.
int detect_params(const DetectOpts &o, Params &dp)
{
    if (!o.params.empty()) dp = load_params_json(o.params);
    if (!o.camera.empty()) dp.camera = load_camera_yaml(o.camera);
    if (o.radius_mm > 0) dp.radius_mm = o.radius_mm;
    if (o.polarity != "auto") dp.polarity = o.polarity;
    if (o.min_contrast >= 0) dp.min_contrast = o.min_contrast;
    // Default correction: exact with --camera, poly with --params alone (the
    // file's own setting when it has no poly block), else none.
    if (!o.correction.empty())
        dp.correction = o.correction;
    else if (!o.camera.empty())
        dp.correction = "exact";
    else if (!o.params.empty())
        dp.correction = dp.poly ? "poly" : dp.correction;
    else
        dp.correction = "none";
    if (dp.correction == "exact" && !dp.camera) {
        std::cerr
            << "ballcal: --correction exact needs a camera (--camera CAM.yaml or a camera in --params)\n";
        return EXIT_USAGE;
    }
    if (o.refine == "photometric" && (dp.correction != "exact" || !dp.camera)) {
        std::cerr << "ballcal: --refine photometric needs --camera CAM.yaml and exact correction\n";
        return EXIT_USAGE;
    }
    if (dp.correction == "poly" && !dp.poly) {
        std::cerr << "ballcal: --correction poly needs --params with a poly block\n";
        return EXIT_USAGE;
    }
    // the 3D centre comes from the cone fit: a radius without it would be silently ignored
    if (o.radius_mm > 0 && dp.correction != "exact") {
        std::cerr << "ballcal: --radius-mm gives the 3D centre of the exact correction: it needs --camera "
                     "CAM.yaml (and --correction exact, the default with a camera)\n";
        return EXIT_USAGE;
    }
    return EXIT_OK_;
}

// One frame's result as one JSON Lines record: the spheres, and every candidate or blob not trusted
// with its reasons.
json detection_json(const std::string &path, const Image &img, const FrameOut &fo,
                    const std::vector<PhotoFit> &photo, const DetectOpts &o, const Params &dp,
                    const bc_params &bp)
{
    json j = {{"image", path},
              {"width", img.width},
              {"height", img.height},
              {"engine", o.engine},
              {"correction", dp.correction},
              {"threshold", fo.threshold},
              {"polarity", fo.polarity == BC_POL_DARK ? "dark" : "bright"}};
    j["spheres"] = json::array();
    j["rejected"] = json::array();
    for (size_t k = 0; k < fo.spheres.size(); k++) {
        json sj = sphere_json(fo.spheres[k]);
        if (k < photo.size()) sj["photometric"] = photometric_json(photo[k]);
        j["spheres"].push_back(sj);
        if (fo.spheres[k].flags & ~BC_FLAGS_INFO)
            j["rejected"].push_back({{"sphere", k},
                                     {"u", fo.spheres[k].u},
                                     {"v", fo.spheres[k].v},
                                     {"reasons", flag_reasons(fo.spheres[k], bp.det.min_contrast)}});
    }
    if (fo.too_small)
        j["rejected"].push_back(
            {{"blobs", fo.too_small},
             {"reasons", {"smaller than min_radius_px " + std::to_string(bp.det.min_radius_px)}}});
    if (fo.too_large)
        j["rejected"].push_back(
            {{"blobs", fo.too_large},
             {"reasons", {"larger than max_radius_px " + std::to_string(bp.det.max_radius_px)}}});
    if (fo.dropped)
        j["rejected"].push_back(
            {{"blobs", fo.dropped},
             {"reasons", {"beyond the " + std::to_string(BC_MAX_SPHERES) + " spheres a frame reports"}}});
    if (fo.flat) j["rejected"].push_back({{"frame", true}, {"reasons", {frame_flat_reason(img, bp)}}});
    j["bits"] = img.bits;
    return j;
}

void print_detection_table(const std::string &path, const Image &img, const FrameOut &fo, const DetectOpts &o,
                           const Params &dp)
{
    std::printf("%s: %ux%u, %zu spheres (threshold %u, %s on %s, correction %s, engine %s)\n", path.c_str(),
                img.width, img.height, fo.spheres.size(), fo.threshold,
                fo.polarity == BC_POL_DARK ? "dark" : "bright",
                fo.polarity == BC_POL_DARK ? "bright" : "dark", dp.correction.c_str(), o.engine.c_str());
    std::printf("  %3s %11s %11s %8s %8s %6s %5s %8s  %s\n", "#", "u", "v", "a", "b", "pts", "arc", "rms",
                "flags");
    int i = 0;
    for (const auto &s : fo.spheres) {
        std::string fl;
        for (const auto &n : flag_names(s.flags)) fl += (fl.empty() ? "" : ",") + n;
        std::printf("  %3d %11.4f %11.4f %8.3f %8.3f %6d %5d %8.4f  %s\n", i++, s.u, s.v, s.ea, s.eb,
                    s.edge_points, s.arc_deg, s.fit_rms, fl.empty() ? "ok" : fl.c_str());
    }
}

// A capacity of the core reached is never silent: on stderr as well as in the JSON's "rejected".
void warn_capacity(const std::string &path, const FrameOut &fo)
{
    std::fflush(stdout);
    if (fo.dropped)
        std::fprintf(stderr,
                     "ballcal: %s: %u more spheres were found than the %u a frame reports (BC_MAX_SPHERES); "
                     "they are not measured: crop the frame or split the scene\n",
                     path.c_str(), unsigned(fo.dropped), unsigned(BC_MAX_SPHERES));
    if (fo.label_overflow)
        std::fprintf(stderr,
                     "ballcal: %s: the frame has more blobs than the core's label table holds; some were not "
                     "searched (a noisy or textured background: raise detect.threshold)\n",
                     path.c_str());
}

// Never a silent empty result: when no sphere of the frame is trusted, say why on stderr.
void explain_untrusted(const std::string &path, const Image &img, const FrameOut &fo, const bc_params &bp)
{
    size_t trusted = 0;
    for (const auto &s : fo.spheres) trusted += !(s.flags & ~BC_FLAGS_INFO);
    if (trusted) return;
    std::string why;
    if (fo.flat) why = frame_flat_reason(img, bp);
    std::map<std::string, int> n;
    for (const auto &s : fo.spheres)
        for (const auto &r : flag_names(s.flags & ~BC_FLAGS_INFO)) n[r]++;
    for (const auto &kv : n) why += (why.empty() ? "" : ", ") + std::to_string(kv.second) + " " + kv.first;
    if (fo.too_small)
        why += (why.empty() ? "" : ", ") + std::to_string(fo.too_small) + " blobs below min_radius_px";
    if (fo.too_large)
        why += (why.empty() ? "" : ", ") + std::to_string(fo.too_large) + " blobs above max_radius_px";
    if (why.empty()) why = "no blob of the expected polarity";
    std::fflush(stdout);
    std::fprintf(stderr, "ballcal: %s: no trusted sphere (%zu candidates: %s)\n", path.c_str(),
                 fo.spheres.size(), why.c_str());
}

} // namespace

int cmd_detect(const DetectOpts &o)
{
    Params dp;
    if (int err = detect_params(o, dp)) return err;
    const bc_params bp = to_fixed(dp, o.params.empty() ? "options" : o.params);
    const Params fixed_view = from_fixed(bp); // what the board would hold
    auto ws = std::make_unique<bc_workspace>();
    int rc = EXIT_OK_;
    for (const auto &path : o.images) {
        Image img;
        try {
            img = load_image(path);
            if (o.bits) set_bits(img, o.bits, path);
        } catch (const std::exception &e) {
            std::cerr << "ballcal: " << e.what() << "\n";
            rc = EXIT_INPUT;
            continue;
        }
        if (dp.camera && dp.camera->width && dp.camera->height &&
            (uint32_t(dp.camera->width) != img.width || uint32_t(dp.camera->height) != img.height)) {
            std::cerr << "ballcal: " << path << ": image is " << img.width << "x" << img.height
                      << " but the camera (" << (o.camera.empty() ? o.params : o.camera) << ") is "
                      << dp.camera->width << "x" << dp.camera->height << "\n";
            rc = EXIT_INPUT;
            continue;
        }
        FrameOut fo =
            o.engine == "float" ? detect_float(img, bp, fixed_view, *ws) : detect_fixed(img, bp, *ws);
        std::vector<PhotoFit> photo;
        if (o.refine == "photometric")
            for (auto &s : fo.spheres) {
                photo.push_back(refine_photometric(img, *dp.camera, s, *ws));
                apply_photometric(photo.back(), *dp.camera, dp.radius_mm, s);
            }
        if (o.json_out) {
            std::cout << detection_json(path, img, fo, photo, o, dp, bp).dump() << "\n";
        } else {
            print_detection_table(path, img, fo, o, dp);
            explain_untrusted(path, img, fo, bp);
        }
        warn_capacity(path, fo);
    }
    return rc;
}

int cmd_render(const RenderOpts &o)
{
    bcr_scene s;
    if (!o.scene.empty()) {
        const json j = parse_json_input(read_input_file(o.scene), o.scene);
        s = scene_from_json(j, o.scene);
    } else {
        bcr_camera cam{};
        cam.width = o.width;
        cam.height = o.height;
        cam.fx = cam.fy = o.fx;
        cam.cx = (o.width - 1) / 2.0;
        cam.cy = (o.height - 1) / 2.0;
        cam.dist[0] = o.k1;
        s = random_scene(cam, o.random > 0 ? o.random : 12, o.radius_mm, o.z0, o.z1, o.seed);
    }
    if (o.noise >= 0) s.noise = o.noise;
    if (o.blur >= 0) s.blur = o.blur;
    if (o.bits) {
        const double k = std::ldexp(1.0, o.bits - s.bits);
        s.bg *= k;
        s.fg *= k;
        s.noise *= k;
        s.bits = o.bits;
    }
    const Image img = render_image(s);
    save_pgm(o.out, img);
    json t = scene_truth(s);
    if (!o.truth.empty()) {
        std::ofstream tf(o.truth);
        if (!tf) throw std::runtime_error(o.truth + ": cannot create truth file");
        tf << t.dump(1) << "\n";
        const Camera c = camera_of(s.cam);
        std::string cam_path = o.truth;
        const auto dot = cam_path.rfind(".json");
        cam_path = (dot != std::string::npos ? cam_path.substr(0, dot) : cam_path) + ".camera.yaml";
        save_camera_yaml(cam_path, c);
    }
    if (o.json_out)
        std::cout << json({{"image", o.out}, {"spheres", s.nspheres}, {"truth", o.truth}}).dump() << "\n";
    else
        std::printf("%s: %dx%d, %d spheres, %d-bit%s%s\n", o.out.c_str(), s.cam.width, s.cam.height,
                    s.nspheres, s.bits, o.truth.empty() ? "" : ", truth in ", o.truth.c_str());
    return 0;
}

// Scores `sphere detect --json` output against a ground-truth file
// (`sphere render --truth`, or the POV-Ray truth): each trusted sphere (no flag but "occluded") is
// matched to the nearest true centre image within match_px.
int cmd_score(const ScoreOpts &o)
{
    const json truth = parse_json_input(read_input_file(o.truth), o.truth);
    if (!truth.contains("spheres") || !truth["spheres"].is_array())
        throw std::runtime_error(o.truth + ": no \"spheres\" array");
    // JSON Lines, one frame per line (at most 64 MiB: 1e5 frames of detect output)
    std::istringstream df(read_input_file(o.detections, size_t(64) << 20));
    std::string line;
    int line_no = 0;
    ErrorStats trusted_err, ellipse_err,
        flagged_err; // trusted centres, their ellipse centres, flagged centres
    int flagged = 0, unmatched = 0, frames = 0;
    json errors = json::array(), flagged_errors = json::array();
    while (std::getline(df, line)) {
        line_no++;
        if (line.empty()) continue;
        const json d = parse_json_input(line, o.detections + ": line " + std::to_string(line_no));
        frames++;
        for (const auto &s : d["spheres"]) {
            // "occluded" describes a trusted centre (fitted on the sphere's own arc); every
            // other flag means "do not trust"
            bool trusted = true, centre = true;
            for (const auto &f : s["flags"]) {
                if (f != "occluded") trusted = false;
                if (f == "no_center") centre = false;
            }
            double best = 1e30, ell = 0;
            for (const auto &t : truth["spheres"]) {
                const double du = t["proj"][0].get<double>() - s["u"].get<double>();
                const double dv = t["proj"][1].get<double>() - s["v"].get<double>();
                if (std::hypot(du, dv) < best) {
                    best = std::hypot(du, dv);
                    ell = std::hypot(t["proj"][0].get<double>() - s["ellipse"]["cx"].get<double>(),
                                     t["proj"][1].get<double>() - s["ellipse"]["cy"].get<double>());
                }
            }
            if (!trusted) {
                flagged++;
                if (centre && best <= o.match_px) {
                    flagged_err.add(best);
                    flagged_errors.push_back(best);
                }
                continue;
            }
            if (best > o.match_px) {
                unmatched++;
                continue;
            }
            trusted_err.add(best);
            ellipse_err.add(ell);
            errors.push_back(best);
        }
    }
    const int n = trusted_err.n;
    const double rms = trusted_err.rms(0), rmse = ellipse_err.rms(0), worst = trusted_err.worst;
    if (o.json_out) {
        std::cout << json({{"frames", frames},
                           {"matched", n},
                           {"flagged", flagged},
                           {"unmatched", unmatched},
                           {"truth_spheres", truth["spheres"].size()},
                           {"rms_px", rms},
                           {"worst_px", worst},
                           {"ellipse_center_rms_px", rmse},
                           {"errors_px", errors},
                           {"flagged_with_centre", flagged_err.n},
                           {"flagged_rms_px", flagged_err.rms(0)},
                           {"flagged_worst_px", flagged_err.worst},
                           {"flagged_errors_px", flagged_errors}})
                         .dump()
                  << "\n";
    } else {
        std::printf(
            "score: %d of %zu true spheres matched (%d flagged, %d unmatched); centre rms %.4f px, worst "
            "%.4f px; uncorrected ellipse-centre rms %.4f px\n",
            n, truth["spheres"].size() * size_t(frames), flagged, unmatched, rms, worst, rmse);
    }
    return unmatched ? EXIT_NO_RESULT : EXIT_OK_;
}

} // namespace ballcal::cli
