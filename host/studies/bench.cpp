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

} // namespace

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

namespace
{

std::vector<std::array<double, 2>> opencv_pipeline(const cv::Mat &img, bool fast, CvBuffers &w)
{
    std::vector<std::array<double, 2>> out;
    for (const auto &r : opencv_ellipses(img, fast, w)) out.push_back({r.center.x, r.center.y});
    return out;
}
// The median of t, and in *spread (90th percentile - 10th) / median.
double median_ms(std::vector<double> &t, double *spread)
{
    std::sort(t.begin(), t.end());
    const double med = t[t.size() / 2];
    *spread = med > 0 ? (t[t.size() * 9 / 10] - t[t.size() / 10]) / med : 0;
    return med;
}

} // namespace

BenchRow bench_frame(const BenchOpts &opts, size_t i, bc_workspace &ws)
{
    BenchRow row;
    Image img = load_image(opts.frames[i]);
    Params dp;
    dp.correction = "none";
    if (i < opts.cameras.size()) {
        dp.camera = load_camera_yaml(opts.cameras[i]);
        dp.correction = "exact";
    }
    const bc_params bp = to_fixed(dp);
    bc_frame f = img.frame();
    bc_result r;
    std::vector<double> tc, tv, tf;
    for (int k = 0; k < opts.reps + 1; k++) {
        auto a = clk::now();
        int err = bc_detect_spheres(&f, &bp, &ws, &r);
        auto b = clk::now();
        if (err) throw std::runtime_error(opts.frames[i] + ": core: " + bc_strerror(err));
        if (k) tc.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    }
    cv::Mat m(int(img.height), int(img.width), img.bits > 8 ? CV_16U : CV_8U, img.data.data());
    std::vector<std::array<double, 2>> cv_est;
    CvBuffers cvb;
    for (int k = 0; k < opts.reps + 1; k++) {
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
    row.cv_fast_ms = median_ms(tf, &row.cv_fast_spread);
    row.core_ms = median_ms(tc, &row.core_spread);
    row.cv_ms = median_ms(tv, &row.cv_spread);
    row.spheres = int(r.count);
    if (i < opts.truths.size()) {
        Truth t = load_truth(opts.truths[i]);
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

} // namespace ballcal
