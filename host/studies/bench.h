#pragma once
#include <string>
#include <vector>

namespace ballcal
{
struct BenchOpts {
    std::vector<std::string> frames, truths, cameras;
    int reps = 20;
    bool json_out = false;
};
int cmd_bench(const BenchOpts &o);

// `sphere opencv-baseline`: the OpenCV pipeline a user would write, on files (cv::imread, GaussianBlur
// 5x5, Canny 50/150 or with fast Sobel + Canny(dx, dy), findContours, fitEllipse; one thread): what
// `make bench` times `sphere detect` against, files to JSON Lines in one process each.
struct BaselineOpts {
    std::vector<std::string> images;
    bool fast = false, json_out = false;
};
int cmd_opencv_baseline(const BaselineOpts &o);
} // namespace ballcal
