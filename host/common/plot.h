// Plots as PNG, drawn by gnuplot (pngcairo): line and scatter plots, colour maps, arrow fields. The
// data goes to gnuplot inline in its script; a missing gnuplot is a clear error naming the PNG.
#pragma once
#include <array>
#include <cmath>
#include <string>
#include <vector>

namespace ballcal
{

struct Series {
    std::string label;
    std::vector<double> x, y;
    bool points = false; // markers instead of a line
};

struct PlotSpec {
    std::string title, xlabel, ylabel; // the labels carry the units: "u (px)"
    bool logy = false;
    int width = 900, height = 560;
    double xmin = NAN, xmax = NAN; // the x range (NAN: from the data)
};

void plot_png(const std::string &path, const PlotSpec &spec, const std::vector<Series> &series);

} // namespace ballcal

namespace ballcal
{
// A scalar field as a colour map (jet) with a colour bar labelled `cblabel` (its unit); values row-major,
// nx * ny samples over [x0, x1] x [y0, y1] (y down, image convention), drawn interpolated between them.
// `marks` (magenta crosses, titled `marks_label` in the key) show where the data was seen.
void heatmap_png(const std::string &path, const std::string &title, const std::vector<double> &values, int nx,
                 int ny, double x0, double x1, double y0, double y1,
                 const std::vector<std::array<double, 2>> &marks = {}, const std::string &cblabel = "",
                 const std::string &marks_label = "");
// Arrows (dx, dy) at (x, y) over a w x h frame, scaled by `scale`.
void quiver_png(const std::string &path, const std::string &title, int w, int h,
                const std::vector<std::array<double, 4>> &arrows, double scale);
} // namespace ballcal
