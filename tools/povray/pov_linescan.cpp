// pov_linescan: a line-scan calibration set ray-traced by POV-Ray, with its ground truth.
//
// The rig is that of ../shared/data/povray/linescan_a: a planar |\|\ stripe pattern (dark stripes
// on a light plate) moved by a stage into 27 poses, seen by a line camera u = u0 + f Xc/Zc whose
// view plane is Yc = 0, Xc = R Xw + T, a pattern point (x, y) at stage t being (x + tx, y + ty, tz).
// With --like DIR the rig (f, u0, R, T, stage poses, pattern) is copied from DIR's truth.json,
// frames.json and pattern.json, so that only the renderer differs; otherwise --rot-deg, --T-mm,
// --f and --u0 set it and the pattern and poses are those of the sample.
//
// Writes DIR/fNNN.pgm, frames.json, pattern.json and truth.json (f_px, u0, R, T_mm, k1, k2, and per
// frame each stripe's centre-line crossing of the view plane: world_mm, u, pattern_y). None of
// ballcal's code is used: POV-Ray renders each pose; the blur, distortion and noise are done here.
//
// Image formation per pose:
//   1. POV-Ray renders the view plane's pixel row at S times the resolution, S rows by S columns
//      per output pixel, 3x3 antialiasing on every one, linear output; stripes and plate emit a
//      flat grey (--dark, --light).
//   2. Lens distortion u = u0 + f x (1 + k1 x^2 + k2 x^4), x = Xc / Zc: every sub-pixel of the
//      distorted row is mapped back (Newton) to the undistorted render and sampled linearly.
//   3. The row is blurred by a Gaussian of --blur px at the render's resolution (the lens, before
//      the pixels integrate; --blur-domain pixel blurs the finished pixels instead), the S x S
//      sub-pixels are averaged, and the row is written --lines times, each line with fresh
//      Gaussian noise of --noise DN.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "pov_render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <vector>

using nlohmann::json;
using Mat3 = std::array<std::array<double, 3>, 3>;
using Vec3 = std::array<double, 3>;

namespace
{

struct Stripe {
    double xb, xt;
};

struct Rig {
    double f = 4500, u0 = 1030, k1 = 0, k2 = 0;
    Mat3 R{};
    Vec3 T{-100, -45, 1100};
    std::vector<Vec3> stages;
    std::vector<Stripe> stripes;
    double height = 100, stripe_width = 1;
};

struct Opts {
    std::string out, like;
    unsigned seed = 1;
    int width = 2048, lines = 16, supersample = 8, aa = 9;
    double f = 4500, u0 = 1030, k1 = 0, k2 = 0;
    std::vector<double> rot_deg{1.0, -0.5, 0.7};
    std::vector<double> T{-100, -45, 1100};
    double dark = 35, light = 215, noise = 1.0, blur = 0.5;
    std::string blur_domain = "optical";
};

[[noreturn]] void die(const std::string &msg)
{
    pov::die("pov_linescan", msg);
}

json read_json(const std::string &path)
{
    std::ifstream f(path);
    if (!f) die(path + ": cannot open");
    try {
        return json::parse(f);
    } catch (const std::exception &e) {
        die(path + ": " + e.what());
    }
}

Mat3 rot_xyz(double rx, double ry, double rz)
{
    const double cx = std::cos(rx), sx = std::sin(rx), cy = std::cos(ry), sy = std::sin(ry),
                 cz = std::cos(rz), sz = std::sin(rz);
    const Mat3 X{{{1, 0, 0}, {0, cx, -sx}, {0, sx, cx}}};
    const Mat3 Y{{{cy, 0, sy}, {0, 1, 0}, {-sy, 0, cy}}};
    const Mat3 Z{{{cz, -sz, 0}, {sz, cz, 0}, {0, 0, 1}}};
    auto mul = [](const Mat3 &a, const Mat3 &b) {
        Mat3 c{};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                for (int k = 0; k < 3; ++k) c[i][j] += a[i][k] * b[k][j];
        return c;
    };
    return mul(Z, mul(Y, X));
}

Rig make_rig(const Opts &o)
{
    Rig r;
    if (!o.like.empty()) {
        const json t = read_json(o.like + "/truth.json"), fr = read_json(o.like + "/frames.json");
        const json p = read_json(o.like + "/" + fr.value("pattern", std::string("pattern.json")));
        r.f = t.at("f_px");
        r.u0 = t.at("u0");
        r.k1 = t.value("k1", 0.0);
        for (int i = 0; i < 3; ++i) {
            r.T[i] = t.at("T_mm").at(i);
            for (int j = 0; j < 3; ++j) r.R[i][j] = t.at("R").at(i).at(j);
        }
        for (const json &f : fr.at("frames"))
            r.stages.push_back({f.at("stage_mm")[0], f.at("stage_mm")[1], f.at("stage_mm")[2]});
        for (const json &s : p.at("stripes")) r.stripes.push_back({s.at("x_bottom"), s.at("x_top")});
        r.height = p.at("height");
        r.stripe_width = p.at("stripe_width");
    } else {
        const double d = M_PI / 180;
        r.f = o.f;
        r.u0 = o.u0;
        r.R = rot_xyz(o.rot_deg[0] * d, o.rot_deg[1] * d, o.rot_deg[2] * d);
        r.T = {o.T[0], o.T[1], o.T[2]};
        for (double tz : {0.0, -100.0, -200.0})
            for (double ty : {-30.0, -10.0, 10.0})
                for (double tx : {-60.0, 0.0, 60.0}) r.stages.push_back({tx, ty, tz});
        for (int i = 0; i <= 20; ++i) {
            const double x0 = 20.0 * (i / 2);
            r.stripes.push_back({x0, (i % 2) ? x0 + 20 : x0});
        }
    }
    if (o.k1 != 0 || o.k2 != 0) {
        r.k1 = o.k1;
        r.k2 = o.k2;
    }
    if (2 * r.u0 != std::floor(2 * r.u0)) die("u0 must be a multiple of 0.5 px (POV-Ray's image centre)");
    return r;
}

double dot(const std::array<double, 3> &a, const Vec3 &b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

double distort_x(const Rig &r, double x)
{
    return x * (1 + x * x * (r.k1 + r.k2 * x * x));
}

double undistort_x(const Rig &r, double xd)
{
    double x = xd;
    for (int i = 0; i < 50; ++i) {
        const double g = distort_x(r, x) - xd, dg = 1 + 3 * r.k1 * x * x + 5 * r.k2 * x * x * x * x;
        x -= g / dg;
        if (std::fabs(g) < 1e-15) break;
    }
    return x;
}

void write_pov(const Rig &r, const Vec3 &t, int w2, int S, double dark, double light, const std::string &path)
{
    std::ofstream f(path);
    f.precision(17);
    f << "#version 3.7;\nglobal_settings { assumed_gamma 1.0 }\nbackground { rgb 0 }\n";
    f << "camera { perspective location <0,0,0> direction <0,0," << r.f * S << "> right <" << w2 * S
      << ",0,0> up <0," << S << ",0> }\n";
    const char *emit = " finish { emission 1 diffuse 0 ambient 0 } no_shadow";
    f << "union {\n";
    double xmin = 1e9, xmax = -1e9;
    const double hw = r.stripe_width / 2;
    for (const Stripe &s : r.stripes) {
        xmin = std::min({xmin, s.xb, s.xt});
        xmax = std::max({xmax, s.xb, s.xt});
        f << " polygon { 5, <" << s.xb - hw << ",0,0>, <" << s.xb + hw << ",0,0>, <" << s.xt + hw << ","
          << r.height << ",0>, <" << s.xt - hw << "," << r.height << ",0>, <" << s.xb - hw
          << ",0,0> pigment { rgb " << dark / 255 << " }" << emit << " }\n";
    }
    // The plate sits 0.01 mm behind the stripes' plane (no coplanar surfaces for the ray tracer).
    f << " box { <" << xmin - 3000 << ",-3000,0.01>, <" << xmax + 3000 << "," << r.height + 3000
      << ",1> pigment { rgb " << light / 255 << " }" << emit << " }\n";
    // pattern -> world (stage) -> camera (R, T) -> POV-Ray (y up).
    f << " translate <" << t[0] << "," << t[1] << "," << t[2] << ">\n matrix <";
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) f << r.R[i][j] << ",";
    f << r.T[0] << "," << r.T[1] << "," << r.T[2] << ">\n scale <1,-1,1>\n}\n";
}

// Gaussian blur of a row, sigma in samples: kernel to 4 sigma, edges replicated.
std::vector<double> blur1d(const std::vector<double> &in, double sigma)
{
    if (sigma <= 0) return in;
    const int kr = static_cast<int>(std::ceil(4 * sigma));
    std::vector<double> out(in.size());
    cv::GaussianBlur(cv::Mat(1, static_cast<int>(in.size()), CV_64F, const_cast<double *>(in.data())),
                     cv::Mat(1, static_cast<int>(out.size()), CV_64F, out.data()), cv::Size(2 * kr + 1, 1),
                     sigma, 0, cv::BORDER_REPLICATE);
    return out;
}
} // namespace

int main(int argc, char **argv)
{
    Opts o;
    CLI::App app{
        "pov_linescan: a line-scan stripe-target calibration set ray-traced by POV-Ray, with its truth"};
    app.add_option("-o,--out", o.out, "output directory (created)")->required();
    app.add_option("--like", o.like, "copy the rig from this set (truth.json, frames.json, pattern.json)");
    app.add_option("--seed", o.seed, "noise seed");
    app.add_option("--width", o.width, "pixels in the line");
    app.add_option("--lines", o.lines, "lines per frame (the same scan, fresh noise)");
    app.add_option("--f", o.f, "focal length, px");
    app.add_option("--u0", o.u0, "principal point, px (a multiple of 0.5)");
    app.add_option("--rot-deg", o.rot_deg, "camera rotation rx ry rz, degrees")->expected(3);
    app.add_option("--T-mm", o.T, "camera translation, mm")->expected(3);
    app.add_option("--k1", o.k1, "radial distortion k1 of the line");
    app.add_option("--k2", o.k2, "radial distortion k2 of the line");
    app.add_option("--dark", o.dark, "stripe grey, DN");
    app.add_option("--light", o.light, "plate grey, DN");
    app.add_option("--noise", o.noise, "Gaussian noise, DN");
    app.add_option("--blur", o.blur, "Gaussian blur sigma along the line, px");
    app.add_option("--blur-domain", o.blur_domain,
                   "optical: blur before the pixels integrate (a lens); pixel: blur the finished pixels")
        ->check(CLI::IsMember({"optical", "pixel"}));
    app.add_option("--supersample", o.supersample, "render at this many times the resolution");
    app.add_option("--aa", o.aa, "POV-Ray antialiasing grid per rendered pixel (+R, 1..9)")
        ->check(CLI::Range(1, 9));
    CLI11_PARSE(app, argc, argv);

    pov::make_dir("pov_linescan", o.out);
    const Rig r = make_rig(o);
    const int S = o.supersample, W = o.width;
    // Render columns so that POV-Ray's image centre falls on u0 and the frame's W pixels are inside.
    const double half = std::max(r.u0 + 0.5, W - 0.5 - r.u0);
    const int w2 = static_cast<int>(std::lround(2 * half));
    const double c0 = (w2 - 1) / 2.0 - r.u0; // render column of output pixel 0
    std::mt19937_64 rng(o.seed);
    std::normal_distribution<double> N(0, o.noise);

    json frames = json::array(), tframes = json::array();
    for (size_t fi = 0; fi < r.stages.size(); ++fi) {
        char name[32];
        std::snprintf(name, sizeof name, "f%03zu", fi);
        const std::string base = o.out + "/" + name;
        write_pov(r, r.stages[fi], w2, S, o.dark, o.light, base + ".pov");
        // The S rendered rows of the pixel row, averaged.
        cv::Mat hrow;
        cv::reduce(pov::render("pov_linescan", base + ".pov", base + ".png", w2 * S, S, o.aa), hrow, 0,
                   cv::REDUCE_AVG, CV_64F);
        std::vector<double> hi(hrow.begin<double>(), hrow.end<double>());
        // The lens blurs the image before the pixels integrate it (optical); --blur-domain pixel
        // blurs the finished pixels instead, as an image-space filter would.
        if (o.blur_domain == "optical") hi = blur1d(hi, o.blur * S);
        // Distorted output sub-pixel -> undistorted output coordinate -> render sub-pixel.
        std::vector<double> row(static_cast<size_t>(W));
        for (int u = 0; u < W; ++u) {
            double acc = 0;
            for (int s = 0; s < S; ++s) {
                const double ud = u + (s + 0.5) / S - 0.5;
                const double uu = r.u0 + r.f * undistort_x(r, (ud - r.u0) / r.f);
                const double hx = S * (uu + c0 + 0.5) - 0.5;
                const double fx = std::floor(hx);
                const long i0 = std::clamp(static_cast<long>(fx), 0L, static_cast<long>(hi.size()) - 2);
                const double a = std::clamp(hx - static_cast<double>(i0), 0.0, 1.0);
                acc += (1 - a) * hi[static_cast<size_t>(i0)] + a * hi[static_cast<size_t>(i0) + 1];
            }
            row[static_cast<size_t>(u)] = acc / S;
        }
        const std::vector<double> blurred = o.blur_domain == "pixel" ? blur1d(row, o.blur) : row;
        cv::Mat frame(o.lines, W, CV_8U);
        for (int l = 0; l < o.lines; ++l)
            for (int u = 0; u < W; ++u)
                frame.at<uint8_t>(l, u) = static_cast<uint8_t>(
                    std::clamp(std::round(blurred[static_cast<size_t>(u)] + N(rng)), 0.0, 255.0));
        cv::imwrite(base + ".pgm", frame);
        std::remove((base + ".pov").c_str());
        const Vec3 &t = r.stages[fi];
        frames.push_back({{"image", std::string(name) + ".pgm"}, {"stage_mm", {t[0], t[1], t[2]}}});
        // Each stripe's centre line P(s) = (xb + s (xt - xb) + tx, s h + ty, tz) meets the view plane
        // r2 . P + T2 = 0 at one s.
        json cr = json::array();
        for (const Stripe &st : r.stripes) {
            const Vec3 P0{st.xb + t[0], t[1], t[2]}, dP{st.xt - st.xb, r.height, 0};
            const double s = -(dot(r.R[1], P0) + r.T[1]) / dot(r.R[1], dP);
            const Vec3 P{P0[0] + s * dP[0], P0[1] + s * dP[1], P0[2]};
            const double x = (dot(r.R[0], P) + r.T[0]) / (dot(r.R[2], P) + r.T[2]);
            cr.push_back({{"world_mm", {P[0], P[1], P[2]}},
                          {"u", r.u0 + r.f * distort_x(r, x)},
                          {"pattern_y", s * r.height}});
        }
        tframes.push_back(cr);
        std::fprintf(stderr, "\rpov_linescan: %zu/%zu poses", fi + 1, r.stages.size());
    }
    std::fprintf(stderr, "\n");
    json stripes = json::array();
    for (const Stripe &s : r.stripes) stripes.push_back({{"x_bottom", s.xb}, {"x_top", s.xt}});
    std::ofstream(o.out + "/pattern.json")
        << json{{"height", r.height}, {"stripe_width", r.stripe_width}, {"stripes", stripes}}.dump(1) << "\n";
    std::ofstream(o.out + "/frames.json")
        << json{{"pattern", "pattern.json"}, {"frames", frames}}.dump(1) << "\n";
    json R = json::array();
    for (const auto &row : r.R) R.push_back({row[0], row[1], row[2]});
    json truth = {{"f_px", r.f},
                  {"u0", r.u0},
                  {"R", R},
                  {"T_mm", {r.T[0], r.T[1], r.T[2]}},
                  {"k1", r.k1},
                  {"k2", r.k2},
                  {"renderer", "POV-Ray 3.7"},
                  {"noise", o.noise},
                  {"blur", o.blur},
                  {"blur_domain", o.blur_domain},
                  {"supersample", S},
                  {"frames", tframes}};
    std::ofstream(o.out + "/truth.json") << truth.dump(1) << "\n";
    std::printf("%s: %zu frames x %zu stripes\n", o.out.c_str(), r.stages.size(), r.stripes.size());
    return 0;
}
