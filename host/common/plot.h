// Plots as PNG, drawn by gnuplot (pngcairo): line and scatter plots, colour maps, arrow fields. The
// data goes to gnuplot inline in its script; a missing gnuplot is a clear error naming the PNG.
#pragma once
#include <array>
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
    std::string title, xlabel, ylabel;
    bool logy = false;
    int width = 900, height = 560;
};

void plot_png(const std::string &path, const PlotSpec &spec, const std::vector<Series> &series);

} // namespace ballcal

namespace ballcal
{
// A scalar field as a colour map (jet) with a labelled colour bar; values
// row-major, nx * ny, over [x0, x1] x [y0, y1] (y down, image convention).
void heatmap_png(const std::string &path, const std::string &title, const std::vector<double> &values, int nx,
                 int ny, double x0, double x1, double y0, double y1,
                 const std::vector<std::array<double, 2>> &marks = {});
// Arrows (dx, dy) at (x, y) over a w x h frame, scaled by `scale`.
void quiver_png(const std::string &path, const std::string &title, int w, int h,
                const std::vector<std::array<double, 4>> &arrows, double scale);
} // namespace ballcal
