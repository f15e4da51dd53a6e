#include "common/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

namespace ballcal
{

namespace
{
// A gnuplot string literal: double quotes, with backslashes and quotes escaped.
std::string quoted(const std::string &s)
{
    std::string q = "\"";
    for (char c : s) {
        if (c == '"' || c == '\\') q += '\\';
        q += c;
    }
    return q + "\"";
}

// One number as gnuplot reads it; NaN and infinities are its missing values.
std::string num(double v)
{
    if (!std::isfinite(v)) return "NaN";
    char b[32];
    std::snprintf(b, sizeof b, "%.10g", v);
    return b;
}

// The PNG terminal, its size and the output file, then the caller's settings and plot command.
std::string preamble(const std::string &path, int width, int height, const std::string &title)
{
    std::ostringstream g;
    g << "set terminal pngcairo size " << width << "," << height << " font \"sans,10\"\n"
      << "set output " << quoted(path) << "\n"
      << "set title " << quoted(title) << "\n"
      << "set grid\n";
    return g.str();
}

// Runs gnuplot on the script (data inline, as $blocks) and checks that the PNG was written.
void run_gnuplot(const std::string &script, const std::string &path)
{
    std::error_code ec;
    std::filesystem::remove(path, ec);
    FILE *p = popen("gnuplot 2>&1", "w");
    if (!p) throw std::runtime_error(path + ": cannot start gnuplot for the plot");
    const size_t n = std::fwrite(script.data(), 1, script.size(), p);
    const int rc = pclose(p);
    if (n != script.size() || rc != 0 || !std::filesystem::exists(path, ec) ||
        std::filesystem::file_size(path, ec) == 0)
        throw std::runtime_error(path + ": gnuplot failed to write the plot (is gnuplot-nox installed? `make "
                                        "deps` installs it)");
}
} // namespace

void plot_png(const std::string &path, const PlotSpec &sp, const std::vector<Series> &series)
{
    std::ostringstream g;
    g << preamble(path, sp.width, sp.height, sp.title) << "set xlabel " << quoted(sp.xlabel) << "\n"
      << "set ylabel " << quoted(sp.ylabel) << "\n"
      << "set key top left box opaque\n"
      << "set offsets 0, 0, graph 0.05, graph 0.05\n"; // no curve on the frame, none clipped
    if (std::isfinite(sp.xmin) && std::isfinite(sp.xmax))
        g << "set xrange [" << num(sp.xmin) << ":" << num(sp.xmax) << "]\n";
    if (sp.logy) g << "set logscale y\nset format y \"%.0e\"\nset mytics 10\n";
    for (size_t i = 0; i < series.size(); i++) {
        g << "$s" << i << " << EOD\n";
        const Series &s = series[i];
        for (size_t k = 0; k < s.x.size() && k < s.y.size(); k++)
            if (!sp.logy || s.y[k] > 0) g << num(s.x[k]) << " " << num(s.y[k]) << "\n";
        g << "EOD\n";
    }
    g << "plot ";
    for (size_t i = 0; i < series.size(); i++)
        g << (i ? ", " : "") << "$s" << i << " using 1:2 with "
          << (series[i].points ? "points pt 7 ps 0.7" : "lines lw 2") << " title " << quoted(series[i].label);
    if (series.empty()) g << "NaN notitle";
    g << "\n";
    run_gnuplot(g.str(), path);
}

void heatmap_png(const std::string &path, const std::string &title, const std::vector<double> &values, int nx,
                 int ny, double x0, double x1, double y0, double y1,
                 const std::vector<std::array<double, 2>> &marks, const std::string &cblabel,
                 const std::string &marks_label)
{
    if (nx < 1 || ny < 1 || values.size() != size_t(nx) * size_t(ny))
        throw std::runtime_error(path + ": heatmap needs nx * ny values");
    // a coarse grid (the camera's 9 x 7 uncertainty samples) is drawn bilinearly interpolated, 8 cells
    // per sample, rather than as blocks
    const int up = nx * ny < 2500 && nx > 1 && ny > 1 ? 8 : 1;
    const int mx = (nx - 1) * up + 1, my = (ny - 1) * up + 1;
    auto at = [&](int i, int j) { return values[size_t(j) * size_t(nx) + size_t(i)]; };
    const double dx = mx > 1 ? (x1 - x0) / (mx - 1) : 1, dy = my > 1 ? (y1 - y0) / (my - 1) : 1;
    std::ostringstream g;
    g << preamble(path, 900, 700, title) << "unset grid\n"
      << "set palette rgbformulae 22,13,-31\n" // blue to red, as a jet map
      << "set xrange [" << num(x0 - dx / 2) << ":" << num(x1 + dx / 2) << "]\n"
      << "set yrange [" << num(y1 + dy / 2) << ":" << num(y0 - dy / 2) << "]\n" // y down, image convention
      << "set size ratio -1\n"
      << "set xlabel \"u (px)\"\nset ylabel \"v (px)\"\n"
      << "set cblabel " << quoted(cblabel) << "\n"
      << "set key below\n";
    g << "$m << EOD\n";
    for (int j = 0; j < my; j++)
        for (int i = 0; i < mx; i++) {
            const int i0 = std::min(i / up, nx - 1), j0 = std::min(j / up, ny - 1);
            const int i1 = std::min(i0 + 1, nx - 1), j1 = std::min(j0 + 1, ny - 1);
            const double fx = double(i - i0 * up) / up, fy = double(j - j0 * up) / up;
            const double v = (1 - fy) * ((1 - fx) * at(i0, j0) + fx * at(i1, j0)) +
                             fy * ((1 - fx) * at(i0, j1) + fx * at(i1, j1));
            g << num(x0 + i * dx) << " " << num(y0 + j * dy) << " " << num(v) << "\n";
        }
    g << "EOD\n$k << EOD\n";
    for (const auto &m : marks) g << num(m[0]) << " " << num(m[1]) << "\n";
    g << "EOD\n";
    g << "plot $m using 1:2:3 with image notitle";
    if (!marks.empty())
        g << ", $k using 1:2 with points pt 2 ps 1.2 lw 2 lc rgb \"#ff00ff\" " // magenta: not in the palette
          << (marks_label.empty() ? "notitle" : "title " + quoted(marks_label));
    g << "\n";
    run_gnuplot(g.str(), path);
}

void quiver_png(const std::string &path, const std::string &title, int w, int h,
                const std::vector<std::array<double, 4>> &arrows, double scale)
{
    std::ostringstream g;
    char t[64];
    std::snprintf(t, sizeof t, " (arrows x%g)", scale);
    g << preamble(path, 900, std::max(300, int(900.0 * h / std::max(1, w))), title + t)
      << "set xrange [0:" << w << "]\nset yrange [" << h << ":0]\nset size ratio -1\n"
      << "set xlabel \"u (px)\"\nset ylabel \"v (px)\"\n$a << EOD\n";
    for (const auto &a : arrows)
        g << num(a[0]) << " " << num(a[1]) << " " << num(a[2] * scale) << " " << num(a[3] * scale) << "\n";
    g << "EOD\nplot $a using 1:2:3:4 with vectors head filled size screen 0.008,20 lw 1.5 lc rgb \"#1f5fbf\" "
         "notitle\n";
    run_gnuplot(g.str(), path);
}

} // namespace ballcal
