#include "plot.h"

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
