// `sphere bench` and `sphere opencv-baseline` (docs/benchmark.md): the core timed beside the OpenCV ellipse
// pipeline a user would write, on the same frames.
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ballcal/bc_core.h"
#include "common/stats.h"

namespace ballcal
{
struct BenchOpts {
    std::vector<std::string> frames, truths, cameras;
    int reps = 20;
    bool json_out = false;
};
// One frame's figures: the median times of reps runs (after a warm-up) of the core's whole per-frame job and
// of the two OpenCV pipelines, the spheres found, and both estimators' errors against the truth when given.
struct BenchRow {
    double core_ms = 0, cv_ms = 0, cv_fast_ms = 0; // medians of the timed runs
    // the spread of each over its runs: (90th percentile - 10th) / median
    double core_spread = 0, cv_spread = 0, cv_fast_spread = 0;
    int spheres = 0;
    bool scored = false;
    ErrorStats core_err, cv_err;
};
// Frame i of o.frames (its truth and camera when given), o.reps timed runs of each after a warm-up.
BenchRow bench_frame(const BenchOpts &opts, size_t i, bc_workspace &ws);

// `sphere opencv-baseline`: the OpenCV pipeline a user would write, on files (cv::imread, GaussianBlur
// 5x5, Canny 50/150 or with fast Sobel + Canny(dx, dy), findContours, fitEllipse; one thread): what
// `make bench` times `sphere detect` against, files to JSON Lines in one process each.
struct BaselineOpts {
    std::vector<std::string> images;
    bool fast = false, json_out = false;
};
// fast = true computes the same 3x3 Sobel gradients explicitly and calls
// Canny(dx, dy): identical edges, and on Debian's OpenCV 4.6 several times
// faster than Canny(image), so the ratio is also reported against it.
// The buffers persist across frames, as ballcal's workspace does: on this
// virtual machine a first touch of fresh pages costs more than the filters.
struct CvBuffers {
    cv::Mat g, blur, edges, dx, dy;
    std::vector<std::vector<cv::Point>> contours;
};
// The pipeline on one grey frame (16-bit scaled to 8): the ellipses of the outer contours of 20 points or
// more.
std::vector<cv::RotatedRect> opencv_ellipses(const cv::Mat &img, bool fast, CvBuffers &w);
} // namespace ballcal
