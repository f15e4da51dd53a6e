// Minimal line/scatter plots as PNG with OpenCV drawing (axes, ticks,
// legend). Enough for the accuracy and study figures in docs/.
#pragma once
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
