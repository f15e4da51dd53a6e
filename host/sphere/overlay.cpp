#include "sphere/overlay.h"

#include "common/cv_codecs.h"
#include "common/input.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace ballcal
{

std::string overlay_path(const std::string &dir, const std::string &image)
{
    return (std::filesystem::path(dir) / (std::filesystem::path(image).stem().string() + ".overlay.png"))
        .string();
}

namespace
{
// Subpixel drawing: OpenCV's fixed-point coordinates with 4 fractional bits.
constexpr int kShift = 4;
cv::Point fx(double x, double y)
{
    return {int(std::lround(x * (1 << kShift))), int(std::lround(y * (1 << kShift)))};
}
// Text with a dark outline, readable on any background.
void text(cv::Mat &out, const std::string &t, cv::Point at, const cv::Scalar &colour)
{
    cv::putText(out, t, at, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(out, t, at, cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv::LINE_AA);
}
} // namespace

void write_overlay(const std::string &dir, const std::string &image, const Image &img, const FrameReport &r)
{
    cv::Mat grey(int(img.height), int(img.width), CV_8U);
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 0; x < img.width; x++)
            grey.at<uint8_t>(int(y), int(x)) = uint8_t(
                img.bits > 8 ? std::min<uint32_t>(img.at(x, y) >> (img.bits - 8), 255u) : img.at(x, y));
    cv::Mat out;
    cv::cvtColor(grey, out, cv::COLOR_GRAY2BGR);
    const cv::Scalar green(0, 200, 0), red(0, 0, 255), cyan(255, 255, 0), yellow(0, 255, 255),
        magenta(255, 0, 255), white(255, 255, 255), orange(0, 140, 255);
    for (size_t i = 0; i < r.fo.spheres.size(); i++) {
        const SphereOut &s = r.fo.spheres[i];
        if (i < r.outlines.size()) {
            for (const auto &p : r.outlines[i].rejected)
                cv::circle(out, fx(p[0], p[1]), 1 << kShift, red, 1, cv::LINE_AA, kShift);
            for (const auto &p : r.outlines[i].used)
                cv::circle(out, fx(p[0], p[1]), 1 << kShift, green, 1, cv::LINE_AA, kShift);
        }
        const bool centre = !(s.flags & BC_FLAG_NO_CENTER);
        if (centre && s.ea > 0 && s.eb > 0)
            cv::ellipse(
                out, fx(s.ecx, s.ecy),
                cv::Size(int(std::lround(s.ea * (1 << kShift))), int(std::lround(s.eb * (1 << kShift)))),
                s.eangle, 0, 360, cyan, 1, cv::LINE_AA, kShift);
        const double k = 4;
        cv::line(out, fx(s.ecx - k, s.ecy), fx(s.ecx + k, s.ecy), yellow, 1, cv::LINE_AA, kShift);
        cv::line(out, fx(s.ecx, s.ecy - k), fx(s.ecx, s.ecy + k), yellow, 1, cv::LINE_AA, kShift);
        if (centre) {
            cv::line(out, fx(s.u - k, s.v - k), fx(s.u + k, s.v + k), magenta, 1, cv::LINE_AA, kShift);
            cv::line(out, fx(s.u - k, s.v + k), fx(s.u + k, s.v - k), magenta, 1, cv::LINE_AA, kShift);
        }
        std::string label = std::to_string(i) + " ";
        const bool trusted = !(s.flags & ~BC_FLAGS_INFO);
        std::string fl;
        for (const auto &n : flag_names(s.flags)) fl += (fl.empty() ? "" : ",") + n;
        label += fl.empty() ? "ok" : fl;
        int base = 0;
        const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, &base);
        int tx = int(s.ecx + s.ea * 0.75 + 6), ty = int(s.ecy - s.ea * 0.75 - 4);
        if (tx + ts.width > out.cols - 2)
            tx = int(s.ecx - s.ea * 0.75 - 6) - ts.width; // keep it in the frame
        if (ty - ts.height < 2) ty = int(s.ecy + s.ea * 0.75 + 4) + ts.height;
        tx = std::max(2, tx);
        text(out, label, cv::Point(tx, ty), trusted ? white : orange);
    }
    // the key, bottom left on a dark band
    const std::string key = "outline: used green, rejected red; ellipse cyan, its centre +; sphere centre x";
    int base = 0;
    const cv::Size ks = cv::getTextSize(key, cv::FONT_HERSHEY_SIMPLEX, 0.4, 1, &base);
    cv::rectangle(out,
                  cv::Rect(0, out.rows - ks.height - 10, std::min(out.cols, ks.width + 12), ks.height + 10),
                  cv::Scalar(0, 0, 0), cv::FILLED);
    cv::putText(out, key, cv::Point(6, out.rows - 6), cv::FONT_HERSHEY_SIMPLEX, 0.4, white, 1, cv::LINE_AA);
    const std::string path = overlay_path(dir, image);
    bool ok = false;
    try {
        ok = cvcodecs::imwrite(path, out);
    } catch (const cv::Exception &) { // OpenCV's text is not for the user
        ok = false;
    } catch (const std::runtime_error &e) { // the codecs could not be loaded
        input_error(path, std::string("cannot write the overlay: ") + e.what());
    }
    if (!ok)
        input_error(path, "cannot write the overlay (is the overlay directory writable, the disk full?)");
}

} // namespace ballcal
