// pov_spheres: an independent sphere scene, ray-traced by POV-Ray, with its ground truth.
//
// Writes DIR/scene.pov, renders it with `povray` (which must be on PATH), and turns the render
// into DIR/frame.png (8 or 10-16 bit; 10-14 bit data also as DIR/frame_full.png, shifted to full
// 16-bit range), DIR/camera.yaml (OpenCV FileStorage) and DIR/truth.json in
// the format of ../shared/data/povray/spheres_a.truth.json (spheres[].proj, proj_undistorted,
// ellipse_center_undistorted, center_3d, radius; scene{} with the settings).
//
// None of ballcal's code is used: the frame comes from POV-Ray, the truth from the pinhole
// projection of the sphere centres, and lens distortion, blur and noise from OpenCV.
//
// --spheres X Y Z R ... renders given spheres instead (tools/povray/pov_wand.py: a wand session).
//
// Image formation:
//   1. POV-Ray renders the undistorted pinhole image at S times the resolution (S = --supersample),
//      with 3x3 antialiasing on every pixel, linear output (File_Gamma 1), and spheres that
//      emit a flat grey (`fg`) on a flat background (`bg`), as a back-lit or matte target looks.
//      --shade mixes in a Lambertian term from a light above the camera, so that the sphere's
//      grey falls off towards one side.
//      Bench lighting instead of emission: --lamp X Y Z puts a point lamp at that camera-frame
//      position (mm; given again, more lamps sharing the light: a ring light), the spheres matte (diffuse
//      share --diffuse, the rest ambient) with an optional Phong highlight (--phong, --phong-size). --stems F
//      holds every sphere on a cylinder of F times its diameter running down and out of the frame (grey
//      --stem-fg).
//   1b. --vignette V multiplies the whole frame by 1 - V (r / r_corner)^2 (a backlight or lens
//      falloff), --gradient G by 1 + G (x / (W-1) - 0.5).
//   2. If distortion is set, every pixel of the distorted high-resolution frame is mapped back to
//      the undistorted render (cv::undistortPoints, iterated to 1e-12) and sampled bilinearly.
//   3. The high-resolution frame is averaged down S x S (pixel area), blurred by a Gaussian of
//      --blur px, given Gaussian noise of --noise DN, rounded and clamped.
// Pixel centres are integers; POV-Ray's image centre is ((W-1)/2, (H-1)/2), so that is cx, cy.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pov_render.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <utility>
#include <vector>

using nlohmann::json;

namespace
{

struct Sphere {
    cv::Vec3d c; // camera frame (x right, y down, z forward), mm
    double r;    // mm
};

struct Opts {
    std::string out;
    unsigned seed = 1;
    int width = 1392, height = 1040;
    double f = 1500.0;
    std::vector<double> dist{0, 0, 0, 0, 0};
    int count_min = 9, count_max = 14;
    double r_min_px = 12, r_max_px = 45;
    double z_min = 600, z_max = 1000;
    int corners = 2;
    double bg = 30, fg = 210, noise = 1.5, blur = 0.7, shade = 0.0;
    int supersample = 3, bits = 8;
    std::vector<double> lamp; // camera-frame position, mm; empty: emission (flat or --shade)
    double diffuse = 0.5, phong = 0.0, phong_size = 40.0;
    double stems = 0.0, stem_fg = -1.0; // stem diameter / sphere diameter; grey (default fg)
    double vignette = 0.0, gradient = 0.0;
    std::vector<double> spheres; // --spheres: X Y Z R per sphere (camera frame, mm) instead of a random scene
};

cv::Matx33d camera_matrix(const Opts &o)
{
    return {o.f, 0, (o.width - 1) / 2.0, 0, o.f, (o.height - 1) / 2.0, 0, 0, 1};
}

// OpenCV's distortion model, forward: normalised undistorted -> normalised distorted.
cv::Point2d distort(const std::vector<double> &d, cv::Point2d p)
{
    const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d[4];
    const double r2 = p.x * p.x + p.y * p.y;
    const double rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    return {p.x * rad + 2 * p1 * p.x * p.y + p2 * (r2 + 2 * p.x * p.x),
            p.y * rad + p1 * (r2 + 2 * p.y * p.y) + 2 * p2 * p.x * p.y};
}

// Centre of the sphere's image conic, undistorted pixels: the tangent cone Q = c c^T - (|c|^2 - r^2) I
// seen through K, conic M = K^-T Q K^-1, centre = -A^-1 b for M = [A b; b^T g].
cv::Point2d ellipse_centre(const Sphere &s, const cv::Matx33d &K)
{
    const cv::Matx33d Q = s.c * s.c.t() - (s.c.dot(s.c) - s.r * s.r) * cv::Matx33d::eye();
    const cv::Matx33d Ki = K.inv();
    const cv::Matx33d M = Ki.t() * Q * Ki;
    const double a = M(0, 0), b = M(0, 1), c = M(1, 1), d = M(0, 2), e = M(1, 2);
    const double det = a * c - b * b;
    return {-(c * d - b * e) / det, -(a * e - b * d) / det};
}

// Distorted pixel position of an undistorted one.
cv::Point2d to_distorted_px(const Opts &o, const cv::Matx33d &K, cv::Point2d und_px)
{
    const cv::Point2d n{(und_px.x - K(0, 2)) / K(0, 0), (und_px.y - K(1, 2)) / K(1, 1)};
    const cv::Point2d d = distort(o.dist, n);
    return {K(0, 0) * d.x + K(0, 2), K(1, 1) * d.y + K(1, 2)};
}

// The sphere's apparent radius along the worst direction, px (the tangent cone's half-angle
// seen at the image point farthest off axis), with a margin for distortion.
double extent_px(const Sphere &s, const Opts &o)
{
    const double d = cv::norm(s.c);
    const double half = std::asin(s.r / d);
    const double off = std::atan(std::hypot(s.c[0], s.c[1]) / s.c[2]);
    return o.f * (std::tan(off + half) - std::tan(off)) * 1.1 + 2.0;
}

// Stem direction of sphere i: down (+y in the camera frame), tilted by up to 30 degrees
// sideways and 0-10 degrees in depth, fixed by the seed.
cv::Vec3d stem_dir(const Opts &o, size_t i)
{
    std::mt19937_64 r(o.seed * 7919u + i);
    std::uniform_real_distribution<double> U(-1, 1);
    // away from the camera (+z) by up to 10 degrees, so that a stem's image narrows downwards as a
    // real stem's does towards its base
    const double a = U(r) * 30.0 * CV_PI / 180.0, b = (U(r) + 1.0) * 5.0 * CV_PI / 180.0;
    return cv::normalize(cv::Vec3d(std::sin(a), std::cos(a) * std::cos(b), std::cos(a) * std::sin(b)));
}

// Distance from p to the segment a-b, px.
double seg_dist(cv::Point2d p, cv::Point2d a, cv::Point2d b)
{
    const cv::Point2d ab = b - a;
    const double L2 = ab.dot(ab);
    const double t = L2 > 0 ? std::clamp((p - a).dot(ab) / L2, 0.0, 1.0) : 0.0;
    return cv::norm(p - (a + t * ab));
}

// Distance between the segments a-b and c-d, px (0 when they cross).
double seg_seg_dist(cv::Point2d a, cv::Point2d b, cv::Point2d c, cv::Point2d d)
{
    auto orient = [](cv::Point2d p, cv::Point2d q, cv::Point2d r) { return (q - p).cross(r - p); };
    const double o1 = orient(a, b, c), o2 = orient(a, b, d), o3 = orient(c, d, a), o4 = orient(c, d, b);
    if (((o1 > 0) != (o2 > 0)) && ((o3 > 0) != (o4 > 0))) return 0.0;
    return std::min(std::min(seg_dist(a, c, d), seg_dist(b, c, d)),
                    std::min(seg_dist(c, a, b), seg_dist(d, a, b)));
}

// The stem's image: from the sphere centre's image to its far end (1000 mm along the stem).
std::pair<cv::Point2d, cv::Point2d> stem_px(const Opts &o, const Sphere &s, const cv::Vec3d &d)
{
    const cv::Matx33d K = camera_matrix(o);
    const cv::Vec3d e = s.c + 1000.0 * d;
    auto pr = [&](const cv::Vec3d &c) {
        return to_distorted_px(o, K, {K(0, 0) * c[0] / c[2] + K(0, 2), K(1, 1) * c[1] / c[2] + K(1, 2)});
    };
    return {pr(s.c), pr(e)};
}

std::vector<Sphere> make_scene(const Opts &o, std::mt19937_64 &rng)
{
    std::uniform_real_distribution<double> U(0, 1);
    const cv::Matx33d K = camera_matrix(o);
    const int n = o.count_min + static_cast<int>(U(rng) * (o.count_max - o.count_min + 1) - 1e-9);
    std::vector<Sphere> out;
    std::vector<cv::Point2d> dpos;
    std::vector<double> dext;
    for (int attempt = 0; attempt < 20000 && static_cast<int>(out.size()) < n; ++attempt) {
        const int i = static_cast<int>(out.size());
        const double z = o.z_min + U(rng) * (o.z_max - o.z_min);
        // Corner spheres first, and large: the extreme the core must hold.
        const bool corner = i < o.corners;
        const double rpx =
            corner ? o.r_max_px * (0.85 + 0.15 * U(rng)) : o.r_min_px + U(rng) * (o.r_max_px - o.r_min_px);
        Sphere s;
        s.r = rpx * z / o.f;
        cv::Point2d px;
        if (corner) {
            const double m = rpx * 1.6 + 6 + 6 * U(rng);
            const int k = (i + static_cast<int>(o.seed)) % 4;
            px = {(k & 1) ? o.width - 1 - m : m, (k & 2) ? o.height - 1 - m : m};
        } else {
            px = {U(rng) * (o.width - 1), U(rng) * (o.height - 1)};
        }
        s.c = {(px.x - K(0, 2)) * z / o.f, (px.y - K(1, 2)) * z / o.f, z};
        const double ext = extent_px(s, o);
        const cv::Point2d dp = to_distorted_px(o, K, px);
        if (dp.x < ext + 4 || dp.y < ext + 4 || dp.x > o.width - 1 - ext - 4 || dp.y > o.height - 1 - ext - 4)
            continue;
        bool clear = true;
        for (size_t j = 0; j < out.size(); ++j)
            if (cv::norm(dp - dpos[j]) < ext + dext[j] + 12) clear = false;
        if (o.stems > 0) {
            // no stem may pass near another sphere: this one's stem, and the earlier ones' stems
            const auto mine = stem_px(o, s, stem_dir(o, out.size()));
            const double w = o.stems * ext;
            for (size_t j = 0; j < out.size() && clear; ++j) {
                const auto theirs = stem_px(o, out[j], stem_dir(o, j));
                if (seg_dist(dpos[j], mine.first, mine.second) < dext[j] + w + 12) clear = false;
                if (seg_dist(dp, theirs.first, theirs.second) < ext + o.stems * dext[j] + 12) clear = false;
                if (seg_seg_dist(mine.first, mine.second, theirs.first, theirs.second) <
                    w + o.stems * dext[j] + 12)
                    clear = false;
            }
        }
        if (!clear) continue;
        out.push_back(s);
        dpos.push_back(dp);
        dext.push_back(ext);
    }
    if (static_cast<int>(out.size()) < n) {
        std::fprintf(stderr, "pov_spheres: could only place %zu of %d spheres\n", out.size(), n);
        std::exit(2);
    }
    return out;
}

void write_pov(const Opts &o, const std::vector<Sphere> &sph, const std::string &path)
{
    std::ofstream f(path);
    const int S = o.supersample;
    f << "#version 3.7;\nglobal_settings { assumed_gamma 1.0 }\n";
    f << "background { rgb " << o.bg / 255.0 << " }\n";
    // POV-Ray is left-handed with y up: camera (x, y, z) is POV (x, -y, z).
    f << "camera { perspective location <0,0,0> direction <0,0," << o.f * S << "> right <" << o.width * S
      << ",0,0> up <0," << o.height * S << ",0> }\n";
    f.precision(17);
    std::string finish;
    if (o.lamp.empty()) {
        f << "light_source { <0,2000,-500> rgb 1 parallel point_at <0,0,800> }\n";
        // Emission gives fg exactly where shade = 0; with shade, a Lambertian part from the
        // light above takes its share, so the grey runs from fg (lit) to fg*(1-shade).
        finish = "finish { emission " + std::to_string(1.0 - o.shade) + " diffuse " +
                 std::to_string(o.shade) + " ambient 0 brilliance 1 }";
    } else {
        // A point lamp: fg where the surface faces it, fg * (1 - diffuse) in its shadow side.
        f << "global_settings { ambient_light rgb 1 }\n";
        // several lamps (--lamp given again: a ring light) share the light, so that the lit grey
        // where all of them face the surface is fg, as one lamp's is
        const size_t nl = o.lamp.size() / 3;
        for (size_t k = 0; k < nl; k++)
            f << "light_source { <" << o.lamp[3 * k] << "," << -o.lamp[3 * k + 1] << "," << o.lamp[3 * k + 2]
              << "> rgb " << 1.0 / double(nl) << " }\n";
        finish = "finish { emission 0 ambient " + std::to_string(1.0 - o.diffuse) + " diffuse " +
                 std::to_string(o.diffuse) + " brilliance 1";
        if (o.phong > 0)
            finish += " phong " + std::to_string(o.phong) + " phong_size " + std::to_string(o.phong_size);
        finish += " }";
    }
    const double stem_fg = o.stem_fg >= 0 ? o.stem_fg : o.fg;
    for (size_t i = 0; i < sph.size(); ++i) {
        const Sphere &s = sph[i];
        f << "sphere { <" << s.c[0] << "," << -s.c[1] << "," << s.c[2] << ">, " << s.r << " pigment { rgb "
          << o.fg / 255.0 << " } " << finish << " no_shadow }\n";
        if (o.stems > 0) {
            const cv::Vec3d d = stem_dir(o, i), e = s.c + 1000.0 * d;
            f << "cylinder { <" << s.c[0] << "," << -s.c[1] << "," << s.c[2] << ">, <" << e[0] << "," << -e[1]
              << "," << e[2] << ">, " << o.stems * s.r << " pigment { rgb " << stem_fg / 255.0 << " } "
              << finish << " no_shadow }\n";
        }
    }
}

cv::Mat form_image(const Opts &o, const cv::Mat &hi, std::mt19937_64 &rng)
{
    const int S = o.supersample;
    const cv::Matx33d K = camera_matrix(o);
    cv::Mat warped = hi;
    bool any = false;
    for (double d : o.dist) any = any || d != 0.0;
    if (any) {
        // For each high-resolution pixel of the distorted frame: its position in output pixels,
        // undistorted, then back to high-resolution render pixels.
        std::vector<cv::Point2d> pts;
        pts.reserve(static_cast<size_t>(hi.rows) * static_cast<size_t>(hi.cols));
        for (int y = 0; y < hi.rows; ++y)
            for (int x = 0; x < hi.cols; ++x) pts.emplace_back((x + 0.5) / S - 0.5, (y + 0.5) / S - 0.5);
        std::vector<cv::Point2d> und;
        cv::undistortPoints(pts, und, K, o.dist, cv::noArray(), K,
                            cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
        cv::Mat mx(hi.size(), CV_32F), my(hi.size(), CV_32F);
        for (int y = 0; y < hi.rows; ++y)
            for (int x = 0; x < hi.cols; ++x) {
                const cv::Point2d &u =
                    und[static_cast<size_t>(y) * static_cast<size_t>(hi.cols) + static_cast<size_t>(x)];
                mx.at<float>(y, x) = static_cast<float>(S * (u.x + 0.5) - 0.5);
                my.at<float>(y, x) = static_cast<float>(S * (u.y + 0.5) - 0.5);
            }
        cv::remap(hi, warped, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(o.bg));
    }
    if (o.vignette > 0 || o.gradient != 0) {
        // illumination falloff over the whole frame, in output-pixel coordinates
        const double cx = (o.width - 1) / 2.0, cy = (o.height - 1) / 2.0, rc2 = cx * cx + cy * cy;
        for (int y = 0; y < warped.rows; ++y)
            for (int x = 0; x < warped.cols; ++x) {
                const double X = (x + 0.5) / S - 0.5, Y = (y + 0.5) / S - 0.5;
                const double r2 = (X - cx) * (X - cx) + (Y - cy) * (Y - cy);
                warped.at<float>(y, x) *= static_cast<float>((1.0 - o.vignette * r2 / rc2) *
                                                             (1.0 + o.gradient * (X / (o.width - 1) - 0.5)));
            }
    }
    cv::Mat lo;
    cv::resize(warped, lo, cv::Size(o.width, o.height), 0, 0, cv::INTER_AREA);
    if (o.blur > 0) cv::GaussianBlur(lo, lo, cv::Size(0, 0), o.blur, o.blur, cv::BORDER_REPLICATE);
    // 9..16 bits: LSB-aligned in a 16-bit PNG, as a Mono10/12/14 camera writes it
    const double scale = std::ldexp(1.0, o.bits - 8);
    const double maxv = std::ldexp(1.0, o.bits) - 1.0;
    std::normal_distribution<double> N(0, o.noise * scale);
    cv::Mat out(lo.size(), o.bits > 8 ? CV_16U : CV_8U);
    for (int y = 0; y < lo.rows; ++y)
        for (int x = 0; x < lo.cols; ++x) {
            const double v = std::clamp(std::round(lo.at<float>(y, x) * scale + N(rng)), 0.0, maxv);
            if (o.bits > 8)
                out.at<uint16_t>(y, x) = static_cast<uint16_t>(v);
            else
                out.at<uint8_t>(y, x) = static_cast<uint8_t>(v);
        }
    return out;
}

} // namespace

int main(int argc, char **argv)
{
    Opts o;
    CLI::App app{"pov_spheres: a random sphere scene ray-traced by POV-Ray, with its ground truth"};
    app.add_option("-o,--out", o.out, "output directory (created)")->required();
    app.add_option("--seed", o.seed, "scene and noise seed");
    app.add_option("--width", o.width, "frame width, px");
    app.add_option("--height", o.height, "frame height, px");
    app.add_option("--f", o.f, "focal length, px (principal point at the frame centre)");
    app.add_option("--dist", o.dist, "k1 k2 p1 p2 k3 (OpenCV)")->expected(5);
    app.add_option("--count-min", o.count_min, "fewest spheres");
    app.add_option("--count-max", o.count_max, "most spheres");
    app.add_option("--r-min-px", o.r_min_px, "smallest apparent radius, px");
    app.add_option("--r-max-px", o.r_max_px, "largest apparent radius, px");
    app.add_option("--corners", o.corners, "spheres of the largest radius put in corners first");
    app.add_option("--bg", o.bg, "background grey, DN (8-bit scale)");
    app.add_option("--fg", o.fg, "sphere grey, DN (8-bit scale)");
    app.add_option("--shade", o.shade, "share of Lambertian shading, 0..1");
    app.add_option("--noise", o.noise, "Gaussian noise, DN (8-bit scale)");
    app.add_option("--blur", o.blur, "Gaussian blur sigma, px");
    app.add_option("--supersample", o.supersample, "render at this many times the resolution");
    app.add_option("--bits", o.bits, "8, or 10/12/14/16 (LSB-aligned in a 16-bit PNG)")
        ->check(CLI::IsMember({8, 10, 12, 14, 16}));
    app.add_option("--lamp", o.lamp,
                   "point lamp at camera-frame X Y Z, mm (matte spheres, no emission); again for more "
                   "lamps (a ring light), which share the light")
        ->expected(3)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    app.add_option("--diffuse", o.diffuse, "with --lamp: Lambertian share of the grey, the rest ambient");
    app.add_option("--phong", o.phong, "with --lamp: Phong highlight strength (0 = matte)");
    app.add_option("--phong-size", o.phong_size, "with --lamp: Phong exponent");
    app.add_option("--stems", o.stems, "hold each sphere on a stem of this share of its diameter (0 = none)");
    app.add_option("--stem-fg", o.stem_fg, "stem grey, DN (8-bit scale; default: the sphere's)");
    app.add_option("--vignette", o.vignette, "illumination falloff at the corners, 0..1");
    app.add_option("--gradient", o.gradient, "illumination gradient across the frame, -1..1");
    app.add_option(
        "--spheres", o.spheres,
        "these spheres instead of a random scene: X Y Z R for each, camera frame (x right, y down, "
        "z forward), mm");
    CLI11_PARSE(app, argc, argv);
    if (o.lamp.size() % 3) pov::die("pov_spheres", "--lamp takes X Y Z for each lamp");
    if (o.spheres.size() % 4) pov::die("pov_spheres", "--spheres takes X Y Z R for each sphere");

    pov::make_dir("pov_spheres", o.out);
    std::mt19937_64 rng(o.seed);
    std::vector<Sphere> sph;
    if (o.spheres.empty())
        sph = make_scene(o, rng);
    else
        for (size_t k = 0; k + 3 < o.spheres.size(); k += 4)
            sph.push_back({cv::Vec3d(o.spheres[k], o.spheres[k + 1], o.spheres[k + 2]), o.spheres[k + 3]});
    write_pov(o, sph, o.out + "/scene.pov");
    const cv::Mat hi = pov::render("pov_spheres", o.out + "/scene.pov", o.out + "/render.png",
                                   o.width * o.supersample, o.height * o.supersample, 3);
    const cv::Mat frame = form_image(o, hi, rng);
    cv::imwrite(o.out + "/frame.png", frame);
    if (o.bits > 8 && o.bits < 16) {
        // the same data scaled to full range (exact: a left shift), for the bit-depth check
        cv::Mat full;
        frame.convertTo(full, CV_16U, std::ldexp(1.0, 16 - o.bits));
        cv::imwrite(o.out + "/frame_full.png", full);
    }

    const cv::Matx33d K = camera_matrix(o);
    {
        cv::FileStorage fs(o.out + "/camera.yaml", cv::FileStorage::WRITE);
        fs << "image_width" << o.width << "image_height" << o.height;
        fs << "camera_matrix" << cv::Mat(K);
        fs << "distortion_coefficients" << cv::Mat(o.dist).reshape(1, 1);
    }
    json spheres = json::array();
    for (const Sphere &s : sph) {
        const cv::Point2d und{K(0, 0) * s.c[0] / s.c[2] + K(0, 2), K(1, 1) * s.c[1] / s.c[2] + K(1, 2)};
        const cv::Point2d d = to_distorted_px(o, K, und);
        const cv::Point2d e = ellipse_centre(s, K);
        spheres.push_back({{"center_3d", {s.c[0], s.c[1], s.c[2]}},
                           {"radius", s.r},
                           {"proj_undistorted", {und.x, und.y}},
                           {"proj", {d.x, d.y}},
                           {"ellipse_center_undistorted", {e.x, e.y}},
                           {"radius_px", o.f * s.r / s.c[2]}});
    }
    json truth = {{"scene",
                   {{"width", o.width},
                    {"height", o.height},
                    {"K", {K(0, 0), K(1, 1), K(0, 2), K(1, 2)}},
                    {"dist", o.dist},
                    {"bg", o.bg},
                    {"fg", o.fg},
                    {"shade", o.shade},
                    {"noise", o.noise},
                    {"blur", o.blur},
                    {"seed", o.seed},
                    {"supersample", o.supersample},
                    {"aa", 3},
                    {"bits", o.bits},
                    {"lamp", o.lamp},
                    {"diffuse", o.diffuse},
                    {"phong", o.phong},
                    {"phong_size", o.phong_size},
                    {"stems", o.stems},
                    {"vignette", o.vignette},
                    {"gradient", o.gradient},
                    {"renderer", "POV-Ray 3.7"}}},
                  {"spheres", spheres}};
    std::ofstream(o.out + "/truth.json") << truth.dump(1) << "\n";
    std::printf("%s: %zu spheres, frame.png camera.yaml truth.json\n", o.out.c_str(), sph.size());
    return 0;
}
