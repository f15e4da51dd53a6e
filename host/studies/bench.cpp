// `ballcal sphere bench`: the whole per-frame job of the fixed-point core
// beside the OpenCV pipeline a user would write (GaussianBlur 5x5, Canny,
// findContours, fitEllipse; one thread), on the same frames, with the
// accuracy of both against ground truth when truth files are given.
#include "studies/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/camera.h"
#include "common/stats.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "common/input.h"
#include "common/printable.h"

namespace ballcal
{

namespace
{
using clk = std::chrono::steady_clock;

struct Truth {
    std::vector<std::array<double, 2>> proj;
};

Truth load_truth(const std::string &path)
{
    const nlohmann::json j = parse_json_input(read_input_file(path), path);
    Truth t;
    for (const auto &s : j.at("spheres"))
        t.proj.push_back({s["proj"][0].get<double>(), s["proj"][1].get<double>()});
    return t;
}

// Squared error of each estimate to its nearest true centre within 3 px.
// Each estimate against the nearest true centre image within 3 px.
ErrorStats score(const Truth &t, const std::vector<std::array<double, 2>> &est)
{
    ErrorStats s;
    for (const auto &e : est) {
        double best = 1e30;
        for (const auto &p : t.proj) best = std::min(best, std::hypot(p[0] - e[0], p[1] - e[1]));
        if (best <= 3) s.add(best);
    }
    return s;
}

// fast = true computes the same 3x3 Sobel gradients explicitly and calls
// Canny(dx, dy): identical edges, and on Debian's OpenCV 4.6 several times
// faster than Canny(image), so the ratio is also reported against it.
// The buffers persist across frames, as ballcal's workspace does: on this
// virtual machine a first touch of fresh pages costs more than the filters.
struct CvBuffers {
    cv::Mat g, blur, edges, dx, dy;
    std::vector<std::vector<cv::Point>> contours;
};

std::vector<cv::RotatedRect> opencv_ellipses(const cv::Mat &img, bool fast, CvBuffers &w)
{
    if (img.depth() == CV_16U)
        img.convertTo(w.g, CV_8U, 1.0 / 256);
    else
        w.g = img;
    cv::GaussianBlur(w.g, w.blur, cv::Size(5, 5), 0);
    if (fast) {
        cv::Sobel(w.blur, w.dx, CV_16S, 1, 0, 3);
        cv::Sobel(w.blur, w.dy, CV_16S, 0, 1, 3);
        cv::Canny(w.dx, w.dy, w.edges, 50, 150);
    } else {
        cv::Canny(w.blur, w.edges, 50, 150);
    }
    std::vector<std::vector<cv::Point>> &contours = w.contours;
    cv::findContours(w.edges, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    std::vector<cv::RotatedRect> out;
    for (const auto &c : contours)
        if (c.size() >= 20) out.push_back(cv::fitEllipse(c));
    return out;
}

std::vector<std::array<double, 2>> opencv_pipeline(const cv::Mat &img, bool fast, CvBuffers &w)
{
    std::vector<std::array<double, 2>> out;
    for (const auto &r : opencv_ellipses(img, fast, w)) out.push_back({r.center.x, r.center.y});
    return out;
}
// One frame's figures: the median times of reps runs (after a warm-up) of the core's whole per-frame job and
// of the two OpenCV pipelines, the spheres found, and both estimators' errors against the truth when given.
struct BenchRow {
    double core_ms = 0, cv_ms = 0, cv_fast_ms = 0;
    int spheres = 0;
    bool scored = false;
    ErrorStats core_err, cv_err;
};

double median_ms(std::vector<double> &t)
{
    std::nth_element(t.begin(), t.begin() + long(t.size() / 2), t.end());
    return t[t.size() / 2];
}

BenchRow bench_frame(const BenchOpts &o, size_t i, bc_workspace &ws)
{
    BenchRow row;
    Image img = load_image(o.frames[i]);
    Params dp;
    dp.correction = "none";
    if (i < o.cameras.size()) {
        dp.camera = load_camera_yaml(o.cameras[i]);
        dp.correction = "exact";
    }
    const bc_params bp = to_fixed(dp);
    bc_frame f = img.frame();
    bc_result r;
    std::vector<double> tc, tv, tf;
    for (int k = 0; k < o.reps + 1; k++) {
        auto a = clk::now();
        int err = bc_detect_spheres(&f, &bp, &ws, &r);
        auto b = clk::now();
        if (err) throw std::runtime_error(o.frames[i] + ": core: " + bc_strerror(err));
        if (k) tc.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    }
    cv::Mat m(int(img.height), int(img.width), img.bits > 8 ? CV_16U : CV_8U, img.data.data());
    std::vector<std::array<double, 2>> cv_est;
    CvBuffers cvb;
    for (int k = 0; k < o.reps + 1; k++) {
        auto a = clk::now();
        cv_est = opencv_pipeline(m, false, cvb);
        auto b = clk::now();
        auto fe = opencv_pipeline(m, true, cvb);
        auto c = clk::now();
        if (k) {
            tv.push_back(std::chrono::duration<double, std::milli>(b - a).count());
            tf.push_back(std::chrono::duration<double, std::milli>(c - b).count());
        }
    }
    row.cv_fast_ms = median_ms(tf);
    row.core_ms = median_ms(tc);
    row.cv_ms = median_ms(tv);
    row.spheres = int(r.count);
    if (i < o.truths.size()) {
        Truth t = load_truth(o.truths[i]);
        std::vector<std::array<double, 2>> est;
        for (uint32_t k = 0; k < r.count; k++)
            if (!(r.s[k].flags & ~BC_FLAGS_MEASURED))
                est.push_back({std::ldexp(double(r.s[k].u), -16), std::ldexp(double(r.s[k].v), -16)});
        row.core_err = score(t, est);
        row.cv_err = score(t, cv_est);
        row.scored = true;
    }
    return row;
}
} // namespace

int cmd_opencv_baseline(const BaselineOpts &o)
{
    cv::setNumThreads(1);
    CvBuffers w;
    int rc = 0;
    for (const auto &path : o.images) {
        const cv::Mat m = cv::imread(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
        if (m.empty()) {
            std::cerr << "ballcal: " << printable(path) << ": OpenCV cannot read the image\n";
            rc = 3;
            continue;
        }
        const auto el = opencv_ellipses(m, o.fast, w);
        if (o.json_out) {
            nlohmann::json j = {{"image", path},
                                {"width", m.cols},
                                {"height", m.rows},
                                {"ellipses", nlohmann::json::array()}};
            for (const auto &r : el)
                j["ellipses"].push_back({{"cx", r.center.x},
                                         {"cy", r.center.y},
                                         {"a", r.size.width / 2},
                                         {"b", r.size.height / 2},
                                         {"angle_deg", r.angle}});
            std::cout << j.dump() << "\n";
        } else {
            std::printf("%s: %dx%d, %zu ellipses\n", printable(path).c_str(), m.cols, m.rows, el.size());
            for (const auto &r : el)
                std::printf("  %11.4f %11.4f %8.3f %8.3f %8.2f\n", r.center.x, r.center.y, r.size.width / 2,
                            r.size.height / 2, r.angle);
        }
    }
    return rc;
}

int cmd_bench(const BenchOpts &o)
{
    cv::setNumThreads(1);
    auto ws = std::make_unique<bc_workspace>();
    double t_core = 0, t_cv = 0, t_cvf = 0;
    ErrorStats all_core, all_cv;
    int frames = 0, spheres = 0;
    FILE *tab = o.json_out ? stderr : stdout; // with --json, stdout is the JSON line alone
    std::fprintf(tab, "%-30s %9s %9s %7s %9s %7s %11s %11s\n", "frame", "ballcal", "OpenCV", "ratio",
                 "OpenCV*", "ratio*", "ballcal rms", "OpenCV rms");
    for (size_t i = 0; i < o.frames.size(); i++) {
        const BenchRow row = bench_frame(o, i, *ws);
        const double mc = row.core_ms, mv = row.cv_ms, mf = row.cv_fast_ms;
        t_core += mc;
        t_cv += mv;
        t_cvf += mf;
        frames++;
        spheres += row.spheres;
        std::string rc = "-", rv = "-";
        if (row.scored) {
            all_core.add(row.core_err);
            all_cv.add(row.cv_err);
            char buf[64];
            std::snprintf(buf, sizeof buf, "%.4f", row.core_err.rms(0));
            rc = row.core_err.n ? buf : "0 unflagged"; // every sphere flagged: no error to show, not 0.0000
            std::snprintf(buf, sizeof buf, "%.4f", row.cv_err.rms(0));
            rv = buf;
        }
        std::string name = o.frames[i];
        if (name.size() > 30) name = "..." + name.substr(name.size() - 27);
        std::fprintf(tab, "%-30s %7.3fms %7.3fms %6.1fx %7.3fms %6.1fx %11s %11s\n", name.c_str(), mc, mv,
                     mv / mc, mf, mf / mc, rc.c_str(), rv.c_str());
    }
    if (!frames) return 0;
    std::fprintf(
        tab,
        "\nmean over %d frames (%d spheres): ballcal %.3f ms/frame; OpenCV %.3f ms/frame (%.1fx); OpenCV* "
        "(Sobel + Canny(dx, dy)) %.3f ms/frame (%.1fx)\n",
        frames, spheres, t_core / frames, t_cv / frames, t_cv / t_core, t_cvf / frames, t_cvf / t_core);
    if (all_core.n)
        std::fprintf(tab,
                     "accuracy against truth: ballcal exact rms %.4f px (worst %.4f, n=%d); OpenCV ellipse "
                     "centres rms "
                     "%.4f px (worst %.4f, n=%d)\n",
                     all_core.rms(), all_core.worst, all_core.n, all_cv.rms(0), all_cv.worst, all_cv.n);
    if (o.json_out)
        std::cout << nlohmann::json({{"frames", frames},
                                     {"ballcal_ms", t_core / frames},
                                     {"opencv_ms", t_cv / frames},
                                     {"opencv_fast_ms", t_cvf / frames},
                                     {"ratio", t_cv / t_core},
                                     {"ballcal_rms_px", all_core.rms(0)},
                                     {"opencv_rms_px", all_cv.rms(0)}})
                         .dump()
                  << "\n";
    return 0;
}

} // namespace ballcal
