// `ballcal sphere detect | render | score`: the command bodies of the sphere tool on files.
#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <thread>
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
#include "sphere/detector.h"
#include "sphere/engine.h"
#include "sphere/overlay.h"
#include "common/printable.h"
#include "common/progress.h"
#include "sphere/photometric.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

// The table a terminal user reads for one frame: every sphere's centre and outline, with --radius-mm or
// --wand its 3D centre, with --wand the ball each sphere is, and the wand's lengths.
std::string detection_table(const std::string &path, const FrameReport &r, uint32_t w, uint32_t h,
                            const DetectConfig &config)
{
    const FrameOut &fo = r.fo;
    const nlohmann::json *wand = r.record.contains("wand") ? &r.record["wand"] : nullptr;
    std::vector<std::string> ball(fo.spheres.size());
    if (wand && wand->value("found", false))
        for (const auto &b : (*wand)["balls"]) {
            const size_t k = b["sphere"].get<size_t>();
            if (k < ball.size()) ball[k] = printable(b["name"].get<std::string>());
        }
    bool three_d = false;
    for (const auto &s : fo.spheres) three_d = three_d || s.has_3d;
    three_d = three_d || config.settings.radius_mm > 0 || wand; // the columns of every frame of a run alike
    std::string t;
    char line[512];
    std::snprintf(
        line, sizeof line, "%s: %ux%u, %zu spheres (threshold %u, %s on %s, correction %s, engine %s)\n",
        printable(path).c_str(), w, h, fo.spheres.size(), fo.threshold,
        fo.polarity == BC_POL_DARK ? "dark" : "bright", fo.polarity == BC_POL_DARK ? "bright" : "dark",
        config.dp.correction.c_str(), config.settings.engine.c_str());
    t += line;
    std::snprintf(line, sizeof line, "  %3s %11s %11s %8s %8s %6s %5s %8s", "#", "u", "v", "a", "b", "pts",
                  "arc", "rms");
    t += line;
    if (three_d) {
        std::snprintf(line, sizeof line, " %10s %10s %10s", "x_mm", "y_mm", "z_mm");
        t += line;
    }
    if (wand) {
        std::snprintf(line, sizeof line, "  %-8s", "ball");
        t += line;
    }
    t += "  flags\n";
    int i = 0;
    for (size_t k = 0; k < fo.spheres.size(); k++) {
        const SphereOut &s = fo.spheres[k];
        std::string fl;
        for (const auto &n : flag_names(s.flags)) fl += (fl.empty() ? "" : ",") + n;
        std::snprintf(line, sizeof line, "  %3d %11.4f %11.4f %8.3f %8.3f %6d %5d %8.4f", i++, s.u, s.v, s.ea,
                      s.eb, s.edge_points, s.arc_deg, s.fit_rms);
        t += line;
        if (three_d) {
            if (s.has_3d)
                std::snprintf(line, sizeof line, " %10.3f %10.3f %10.3f", s.center_mm[0], s.center_mm[1],
                              s.center_mm[2]);
            else
                std::snprintf(line, sizeof line, " %10s %10s %10s", "-", "-", "-");
            t += line;
        }
        if (wand) {
            std::snprintf(line, sizeof line, "  %-8s", ball[k].empty() ? "-" : ball[k].c_str());
            t += line;
        }
        t += "  " + (fl.empty() ? std::string("ok") : fl) + "\n";
    }
    if (wand) {
        std::string wl = "  wand: ";
        if (!wand->value("found", false))
            wl += std::string(wand->value("ambiguous", false) ? "ambiguous" : "not found") + " (" +
                  std::to_string(wand->value("candidates", 0)) + " trusted spheres with a centre)";
        else {
            std::string balls;
            for (const auto &b : (*wand)["balls"])
                balls += (balls.empty() ? "" : ", ") + printable(b["name"].get<std::string>()) + " #" +
                         std::to_string(b["sphere"].get<int>());
            wl += balls;
            const auto &len = (*wand)["lengths_mm"], &err = (*wand)["length_errors_mm"];
            for (size_t l = 0; l < len.size() && l < config.wand->lengths.size(); l++) {
                char v[160];
                std::snprintf(v, sizeof v, "; %s-%s %.3f mm (error %+.3f mm)",
                              printable(config.wand->balls[config.wand->lengths[l].a].name).c_str(),
                              printable(config.wand->balls[config.wand->lengths[l].b].name).c_str(),
                              len[l].get<double>(), err[l].get<double>());
                wl += v;
            }
        }
        t += wl + "\n";
    }
    return t;
}

// The files a detect run measures: each argument, and for a directory its images, sorted by name.
std::vector<std::string> expand_images(const std::vector<std::string> &args)
{
    std::vector<std::string> out;
    for (const auto &a : args) {
        std::error_code ec;
        if (!std::filesystem::is_directory(a, ec)) {
            out.push_back(a);
            continue;
        }
        const auto in = list_images(a);
        out.insert(out.end(), in.begin(), in.end());
    }
    return out;
}

// `path` in canonical form when it can be had (its missing tail kept as given), for comparing folders.
std::filesystem::path canonical_or_given(const std::string &path)
{
    // weakly_canonical resolves the part that exists and leaves the rest as written: "in/sub/.." with no
    // "sub" stays so, and would slip past a comparison with "in". The rest is what mkdir -p will make, so
    // its ".." is the folder before it: normalised lexically, without a trailing separator.
    std::error_code ec;
    auto p = std::filesystem::weakly_canonical(std::filesystem::absolute(path, ec), ec);
    if (ec) p = std::filesystem::path(path);
    p = p.lexically_normal();
    if (!p.has_filename() && p.has_parent_path()) p = p.parent_path();
    return p;
}

bool is_image_name(const std::filesystem::path &p)
{
    std::string e = p.extension().string();
    for (auto &ch : e) ch = char(std::tolower(static_cast<unsigned char>(ch)));
    return e == ".pgm" || e == ".png" || e == ".tif" || e == ".tiff";
}

// --overlay DIR must not be where the inputs come from: overlays written into an input folder (or next to
// an input file) are PNG files the next run over that folder measures as frames, and a folder named as an
// image inside an input folder stops that run. A plain sub-folder is not read (the listing does not
// recurse) and is allowed.
void check_overlay_dir(const std::string &overlay, const std::vector<std::string> &args,
                       const std::vector<std::string> &files)
{
    namespace fs = std::filesystem;
    const fs::path ov = canonical_or_given(overlay);
    auto refuse = [&](const std::string &why) {
        throw UsageError("--overlay " + printable(overlay) + ": " + why +
                         ": give a directory outside the input folders (e.g. a sibling of them)");
    };
    for (const auto &a : args) {
        std::error_code ec;
        if (!fs::is_directory(a, ec)) continue;
        const fs::path in = canonical_or_given(a);
        if (ov == in)
            refuse("is the input folder " + printable(a) +
                   ": the overlays (*.overlay.png) would be measured as frames by the next run over it");
        const fs::path rel = ov.lexically_relative(in);
        if (!rel.empty() && *rel.begin() != ".." && *rel.begin() != "." && is_image_name(*rel.begin()))
            refuse("is inside the input folder " + printable(a) + " under " +
                   printable((fs::path(a) / *rel.begin()).string()) +
                   ", a folder named as an image: the next run over " + printable(a) + " would refuse it");
    }
    for (const auto &f : files) {
        const fs::path dir = canonical_or_given(f).parent_path();
        if (ov == dir)
            refuse("is the folder of the input " + printable(f) +
                   ": its overlays would sit beside the frames and be measured as frames by a run over the "
                   "folder");
    }
}

// One frame's output, as the run prints it: stdout text, stderr text, exit code.
struct FrameText {
    std::string out, err;
    int rc = EXIT_OK_;
    bool done = false;
};

// A worker's state: its own core workspace, file buffer and image buffer.
struct Worker {
    Worker(std::shared_ptr<const DetectConfig> c, bool trace) : det(std::move(c)) { det.set_trace(trace); }
    Detector det;
    ImageReader reader;
    Image img;
};

FrameText detect_one(Worker &w, const std::string &path, const DetectOpts &opts)
{
    FrameText t;
    try {
        w.reader.read(path, w.img);
        w.det.prepare(w.img, path);
        const FrameReport r = w.det.measure(w.img, path);
        if (opts.json_out)
            t.out = record_dump(r.record) + "\n";
        else {
            t.out = detection_table(path, r, w.img.width, w.img.height, w.det.config());
            if (!r.untrusted.empty()) t.err += "ballcal: " + r.untrusted + "\n";
        }
        for (const auto &n : r.notes) t.err += "ballcal: " + n + "\n";
        if (!opts.overlay.empty()) write_overlay(opts.overlay, path, w.img, r);
    } catch (const std::exception &e) {
        t.err += "ballcal: " + printable(e.what(), false) + "\n"; // the name in it is escaped
        t.rc = EXIT_INPUT;
    }
    return t;
}

} // namespace

int cmd_detect(const DetectOpts &opts)
{
    if (!opts.device.empty()) return cmd_detect_live(opts);
    if (opts.images.empty())
        throw UsageError("sphere detect: give IMAGE files or directories, or --device aravis:ID");
    const auto cfg = make_detect_config(opts.s);
    const std::vector<std::string> files = expand_images(opts.images);
    if (!opts.overlay.empty()) {
        check_overlay_dir(opts.overlay, opts.images, files);
        // two inputs of one name would write one overlay
        std::map<std::string, std::string> seen;
        for (const auto &f : files) {
            const auto [it, fresh] = seen.emplace(overlay_path(opts.overlay, f), f);
            if (!fresh)
                throw UsageError("--overlay: " + printable(it->second) + " and " + printable(f) +
                                 " would both write " + printable(it->first) +
                                 ": give images of distinct names, or one directory at a time");
        }
        std::error_code ec;
        std::filesystem::create_directories(opts.overlay, ec);
        if (ec || !std::filesystem::is_directory(opts.overlay))
            input_error(opts.overlay, "cannot create the overlay directory" +
                                          (ec ? " (" + ec.message() + ")" : std::string()));
    }
    const size_t n = files.size();
    size_t jobs = opts.jobs > 0 ? size_t(opts.jobs) : std::max(1u, std::thread::hardware_concurrency());
    jobs = std::min(jobs, n);
    Progress prog("sphere detect", n, !opts.quiet && n > 1);
    int rc = EXIT_OK_;
    auto emit = [&](FrameText &t) {
        if (!t.out.empty()) std::fwrite(t.out.data(), 1, t.out.size(), stdout);
        if (!t.err.empty()) {
            std::fflush(stdout);
            std::fwrite(t.err.data(), 1, t.err.size(), stderr);
        }
        rc = std::max(rc, t.rc);
        t = FrameText{};
    };
    if (jobs <= 1) {
        Worker w(cfg, !opts.overlay.empty());
        for (size_t i = 0; i < n; i++) {
            FrameText t = detect_one(w, files[i], opts);
            emit(t);
            prog.update(i + 1);
        }
        return rc;
    }
    // Workers take the next file as they finish; the results are written in input order as soon as
    // every earlier one is in.
    std::vector<FrameText> slots(n);
    std::atomic<size_t> next{0};
    std::mutex m;
    std::condition_variable cv;
    std::vector<std::thread> pool;
    for (size_t k = 0; k < jobs; k++)
        pool.emplace_back([&] {
            Worker w(cfg, !opts.overlay.empty());
            for (size_t i; (i = next.fetch_add(1)) < n;) {
                FrameText t = detect_one(w, files[i], opts);
                t.done = true;
                std::lock_guard<std::mutex> lk(m);
                slots[i] = std::move(t);
                cv.notify_one();
            }
        });
    for (size_t i = 0; i < n; i++) {
        FrameText t;
        {
            std::unique_lock<std::mutex> lk(m);
            cv.wait(lk, [&] { return slots[i].done; });
            t = std::move(slots[i]);
            slots[i] = FrameText{};
        }
        emit(t);
        prog.update(i + 1);
    }
    for (auto &th : pool) th.join();
    return rc;
}

int cmd_render(const RenderOpts &opts)
{
    bcr_scene s;
    if (!opts.scene.empty()) {
        const json j = parse_json_input(read_input_file(opts.scene), opts.scene);
        s = scene_from_json(j, opts.scene);
    } else {
        bcr_camera cam{};
        cam.width = opts.width;
        cam.height = opts.height;
        cam.fx = cam.fy = opts.fx;
        cam.cx = (opts.width - 1) / 2.0;
        cam.cy = (opts.height - 1) / 2.0;
        cam.dist[0] = opts.k1;
        s = random_scene(cam, opts.random > 0 ? opts.random : 12, opts.radius_mm, opts.z0, opts.z1,
                         opts.seed);
    }
    if (opts.noise >= 0) s.noise = opts.noise;
    if (opts.blur >= 0) s.blur = opts.blur;
    if (opts.bits) {
        const double k = std::ldexp(1.0, opts.bits - s.bits);
        s.bg *= k;
        s.fg *= k;
        s.noise *= k;
        s.bits = opts.bits;
    }
    const Image img = render_image(s);
    save_pgm(opts.out, img);
    json t = scene_truth(s);
    if (!opts.truth.empty()) {
        std::ofstream tf(opts.truth);
        if (!tf) throw std::runtime_error(opts.truth + ": cannot create truth file");
        tf << t.dump(1) << "\n";
        const Camera c = camera_of(s.cam);
        std::string cam_path = opts.truth;
        const auto dot = cam_path.rfind(".json");
        cam_path = (dot != std::string::npos ? cam_path.substr(0, dot) : cam_path) + ".camera.yaml";
        save_camera_yaml(cam_path, c);
    }
    if (opts.json_out)
        std::cout << json({{"image", opts.out}, {"spheres", s.nspheres}, {"truth", opts.truth}}).dump()
                  << "\n";
    else
        std::printf("%s: %dx%d, %d spheres, %d-bit%s%s\n", printable(opts.out).c_str(), s.cam.width,
                    s.cam.height, s.nspheres, s.bits, opts.truth.empty() ? "" : ", truth in ",
                    printable(opts.truth).c_str());
    return 0;
}

// Scores `sphere detect --json` output against a ground-truth file
// (`sphere render --truth`, or the POV-Ray truth): each trusted sphere (no flag but "occluded") is
// matched to the nearest true centre image within match_px.
int cmd_score(const ScoreOpts &opts)
{
    const json truth = parse_json_input(read_input_file(opts.truth), opts.truth);
    if (!truth.contains("spheres") || !truth["spheres"].is_array())
        throw std::runtime_error(opts.truth + ": no \"spheres\" array");
    // JSON Lines, one frame per line (at most 64 MiB: 1e5 frames of detect output)
    std::istringstream df(read_input_file(opts.detections, size_t(64) << 20));
    std::string line;
    int line_no = 0;
    ErrorStats trusted_err, ellipse_err,
        flagged_err; // trusted centres, their ellipse centres, flagged centres
    int flagged = 0, unmatched = 0, frames = 0;
    json errors = json::array(), flagged_errors = json::array();
    while (std::getline(df, line)) {
        line_no++;
        if (line.empty()) continue;
        const json d = parse_json_input(line, opts.detections + ": line " + std::to_string(line_no));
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
                if (centre && best <= opts.match_px) {
                    flagged_err.add(best);
                    flagged_errors.push_back(best);
                }
                continue;
            }
            if (best > opts.match_px) {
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
    if (opts.json_out) {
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
