// What pov_spheres and pov_linescan share: the output directory and one POV-Ray render.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

namespace pov
{

[[noreturn]] inline void die(const char *tool, const std::string &msg)
{
    std::fprintf(stderr, "%s: %s\n", tool, msg.c_str());
    std::exit(2);
}

inline void make_dir(const char *tool, const std::string &dir)
{
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) die(tool, dir + ": cannot create (" + ec.message() + ")");
}

// Renders `pov` with POV-Ray at w x h: linear output (File_Gamma 1, 16-bit PNG), antialiasing on
// every pixel (+A0.0) by POV-Ray's method 1 on an aa x aa grid without jitter. Returns the render
// as a CV_32F grey image in DN of an 8-bit frame; the PNG is removed, the log kept only on failure.
inline cv::Mat render(const char *tool, const std::string &pov, const std::string &png, int w, int h, int aa)
{
    const std::string log = png + ".log";
    const std::string cmd = "povray +I'" + pov + "' +O'" + png + "' +W" + std::to_string(w) + " +H" +
                            std::to_string(h) + " +FN16 File_Gamma=1.0 +A0.0 +AM1 +R" + std::to_string(aa) +
                            " -J -D +Q9 -V -GA >'" + log + "' 2>&1";
    if (std::system(cmd.c_str()) != 0) die(tool, "povray failed on " + pov + " (see " + log + ")");
    const cv::Mat img = cv::imread(png, cv::IMREAD_UNCHANGED);
    if (img.empty() || img.depth() != CV_16U || img.cols != w || img.rows != h)
        die(tool, png + ": not the expected 16-bit render");
    std::remove(png.c_str());
    std::remove(log.c_str());
    cv::Mat g;
    cv::cvtColor(img, g, cv::COLOR_BGR2GRAY);
    g.convertTo(g, CV_32F, 255.0 / 65535.0);
    return g;
}

} // namespace pov
