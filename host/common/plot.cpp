#include "common/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace ballcal
{

namespace
{
const cv::Scalar kColours[] = {{200, 80, 20},  {30, 30, 200}, {40, 150, 40},
                               {160, 40, 160}, {0, 140, 220}, {90, 90, 90}};

std::string fmt(double v)
{
    char b[32];
    if (v != 0 && (std::fabs(v) < 1e-2 || std::fabs(v) >= 1e4))
        std::snprintf(b, sizeof b, "%.0e", v);
    else
        std::snprintf(b, sizeof b, "%g", v);
    return b;
}
} // namespace

void plot_png(const std::string &path, const PlotSpec &sp, const std::vector<Series> &series)
{
    cv::Mat img(sp.height, sp.width, CV_8UC3, cv::Scalar(255, 255, 255));
    const int L = 90, R = 20, T = 40, B = 60;
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (const auto &s : series)
        for (size_t i = 0; i < s.x.size(); i++) {
            double y = s.y[i];
            if (sp.logy) {
                if (!(y > 0)) continue;
                y = std::log10(y);
            }
            x0 = std::min(x0, s.x[i]);
            x1 = std::max(x1, s.x[i]);
            y0 = std::min(y0, y);
            y1 = std::max(y1, y);
        }
    if (!(x1 > x0)) {
        x0 -= 1;
        x1 += 1;
    }
    if (!(y1 > y0)) {
        y0 -= 1;
        y1 += 1;
    }
    if (sp.logy) {
        y0 = std::floor(y0);
        y1 = std::ceil(y1);
    } else {
        const double m = 0.05 * (y1 - y0);
        y0 = std::min(0.0, y0 - m);
        y1 += m;
    }
    auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * (sp.width - L - R); };
    auto Y = [&](double y) { return sp.height - B - (y - y0) / (y1 - y0) * (sp.height - T - B); };
    const cv::Scalar axis(0, 0, 0), grid(225, 225, 225);
    // grid and ticks
    for (int k = 0; k <= 5; k++) {
        const double xv = x0 + (x1 - x0) * k / 5;
        cv::line(img, {int(X(xv)), T}, {int(X(xv)), sp.height - B}, grid, 1);
        cv::putText(img, fmt(xv), {int(X(xv)) - 15, sp.height - B + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis,
                    1, cv::LINE_AA);
    }
    const int ny = sp.logy ? int(y1 - y0) : 5;
    for (int k = 0; k <= ny; k++) {
        const double yv = y0 + (y1 - y0) * k / ny;
        cv::line(img, {L, int(Y(yv))}, {sp.width - R, int(Y(yv))}, grid, 1);
        cv::putText(img, fmt(sp.logy ? std::pow(10, yv) : yv), {8, int(Y(yv)) + 5}, cv::FONT_HERSHEY_SIMPLEX,
                    0.45, axis, 1, cv::LINE_AA);
    }
    cv::rectangle(img, {L, T}, {sp.width - R, sp.height - B}, axis, 1);
    cv::putText(img, sp.title, {L + 130, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.6, axis, 1, cv::LINE_AA);
    cv::putText(img, sp.xlabel, {sp.width / 2 - 60, sp.height - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1,
                cv::LINE_AA);
    cv::putText(img, sp.ylabel, {8, T - 8 + 0}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1, cv::LINE_AA);
    for (size_t si = 0; si < series.size(); si++) {
        const auto &s = series[si];
        const cv::Scalar c = kColours[si % 6];
        std::vector<cv::Point> pts;
        for (size_t i = 0; i < s.x.size(); i++) {
            double y = s.y[i];
            if (sp.logy) {
                if (!(y > 0)) continue;
                y = std::log10(y);
            }
            pts.emplace_back(int(X(s.x[i])), int(Y(y)));
        }
        if (s.points)
            for (const auto &p : pts) cv::circle(img, p, 3, c, -1, cv::LINE_AA);
        else if (pts.size() > 1)
            cv::polylines(img, pts, false, c, 2, cv::LINE_AA);
        for (const auto &p : pts) cv::circle(img, p, 2, c, -1, cv::LINE_AA);
        const int ly = T + 20 + 20 * int(si);
        cv::line(img, {sp.width - R - 230, ly - 4}, {sp.width - R - 205, ly - 4}, c, 2, cv::LINE_AA);
        cv::putText(img, s.label, {sp.width - R - 198, ly}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1,
                    cv::LINE_AA);
    }
    if (!cv::imwrite(path, img)) throw std::runtime_error(path + ": cannot write PNG");
}

} // namespace ballcal

namespace ballcal
{

void heatmap_png(const std::string &path, const std::string &title, const std::vector<double> &values, int nx,
                 int ny, double x0, double x1, double y0, double y1,
                 const std::vector<std::array<double, 2>> &marks)
{
    const int W = 720, H = int(720.0 * (y1 - y0) / (x1 - x0)) + 1, L = 60, T = 40, R = 130, B = 40;
    cv::Mat img(H + T + B, W + L + R, CV_8UC3, cv::Scalar(255, 255, 255));
    double lo = 1e300, hi = -1e300;
    for (double v : values)
        if (std::isfinite(v)) {
            lo = std::min(lo, v);
            hi = std::max(hi, v);
        }
    if (!(hi > lo)) hi = lo + 1e-12;
    cv::Mat f(ny, nx, CV_8U);
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            f.at<uint8_t>(j, i) = uint8_t(255 * (values[size_t(j * nx + i)] - lo) / (hi - lo));
    cv::Mat big, col;
    cv::resize(f, big, cv::Size(W, H), 0, 0, cv::INTER_LINEAR);
    cv::applyColorMap(big, col, cv::COLORMAP_JET);
    col.copyTo(img(cv::Rect(L, T, W, H)));
    const cv::Scalar k(0, 0, 0);
    for (const auto &m : marks) {
        cv::Point p(L + int((m[0] - x0) / (x1 - x0) * W), T + int((m[1] - y0) / (y1 - y0) * H));
        cv::drawMarker(img, p, cv::Scalar(255, 255, 255), cv::MARKER_CROSS, 14, 2);
    }
    cv::rectangle(img, {L, T}, {L + W, T + H}, k, 1);
    cv::putText(img, title, {L, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.55, k, 1, cv::LINE_AA);
    for (int t = 0; t <= 4; t++) {
        const double xv = x0 + (x1 - x0) * t / 4, yv = y0 + (y1 - y0) * t / 4;
        cv::putText(img, fmt(std::round(xv)), {L + int(W * t / 4.0) - 12, T + H + 18},
                    cv::FONT_HERSHEY_SIMPLEX, 0.4, k, 1, cv::LINE_AA);
        cv::putText(img, fmt(std::round(yv)), {5, T + int(H * t / 4.0) + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, k,
                    1, cv::LINE_AA);
    }
    // colour bar
    for (int y = 0; y < H; y++) {
        cv::Mat c(1, 1, CV_8U, cv::Scalar(255 - 255 * y / std::max(1, H - 1))), cc;
        cv::applyColorMap(c, cc, cv::COLORMAP_JET);
        cv::line(img, {L + W + 20, T + y}, {L + W + 40, T + y}, cv::Scalar(cc.at<cv::Vec3b>(0, 0)), 1);
    }
    cv::putText(img, fmt(hi), {L + W + 45, T + 10}, cv::FONT_HERSHEY_SIMPLEX, 0.4, k, 1, cv::LINE_AA);
    cv::putText(img, fmt(lo), {L + W + 45, T + H}, cv::FONT_HERSHEY_SIMPLEX, 0.4, k, 1, cv::LINE_AA);
    cv::putText(img, "px", {L + W + 45, T + H / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.4, k, 1, cv::LINE_AA);
    if (!cv::imwrite(path, img)) throw std::runtime_error(path + ": cannot write PNG");
}

void quiver_png(const std::string &path, const std::string &title, int w, int h,
                const std::vector<std::array<double, 4>> &arrows, double scale)
{
    const double s = 800.0 / w;
    const int W = 800, H = int(h * s), L = 20, T = 40;
    cv::Mat img(H + T + 20, W + 2 * L, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::rectangle(img, {L, T}, {L + W, T + H}, cv::Scalar(0, 0, 0), 1);
    for (const auto &a : arrows) {
        cv::Point p0(L + int(a[0] * s), T + int(a[1] * s));
        cv::Point p1(L + int((a[0] + a[2] * scale) * s), T + int((a[1] + a[3] * scale) * s));
        cv::arrowedLine(img, p0, p1, cv::Scalar(180, 60, 20), 1, cv::LINE_AA, 0, 0.25);
    }
    char b[160];
    std::snprintf(b, sizeof b, "%s (arrows x%g)", title.c_str(), scale);
    cv::putText(img, b, {L, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    if (!cv::imwrite(path, img)) throw std::runtime_error(path + ": cannot write PNG");
}

} // namespace ballcal
