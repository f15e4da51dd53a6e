// pov_stress: one randomized sphere scene for `make stress` (issue 35 item 6), drawn from a seed,
// ray-traced by POV-Ray, with its ground truth.
//
//   pov_stress --seed N -o DIR        writes DIR/frame.png (8 bit, or 10-16 bit LSB-aligned in a 16-bit
//                                     PNG; 10-14 bit also as DIR/frame_full.png shifted to full scale),
//                                     DIR/camera.yaml (OpenCV FileStorage), DIR/truth.json, DIR/scene.pov
//   pov_stress --seed N --dry-run     prints the drawn scene (no rendering)
//   --preset test                     a small scene for the generator's own test: 640x480, flat emissive
//                                     spheres, no distortion, clutter, stems, vignetting or noise
//
// None of ballcal's code is used: the scene comes from the seed alone (a 64-bit Mersenne Twister, whose
// output the C++ standard fixes, turned into uniform and normal numbers here, so the same seed gives the
// same scene with any standard library), the spheres and objects are ray-traced by POV-Ray, and the truth
// is OpenCV's projectPoints of each sphere centre through the scene's camera.
//
// What a seed draws (ranges are issue 35's):
//   frame 0.3-12 Mpx (log-uniform), aspect 4:3, 5:4, 3:2, 16:10, 1:1; horizontal field 30-75 deg, principal
//   point within 3 % of the centre; lens distortion in 60 % of scenes (k1 -0.3..0.12, k2, p1, p2);
//   8, 10, 12, 14 or 16 bits; Gaussian noise 0.5-8 DN and blur 0.4-3 px (DN at 8-bit scale throughout);
//   lighting: flat (emissive spheres), backlit (dark silhouettes on a bright field), coaxial (a lamp at the
//   lens), ring (4-8 lamps 20-120 mm around the lens), lamp (1-3 lamps 0-60 deg off the optical axis, seen
//   from the scene) with 20-100 % ambient; matte or glossy (Phong) finishes; stems 0-0.45 of the diameter
//   in 40 % of scenes (rods of 4-25 sphere radii, half of them dimmer than the sphere or of the other
//   polarity); sphere radii 4-60 px; a coverage target 0.01-40 % of the
//   frame; edge contrast 15-250 DN per sphere (spheres of different brightness in one frame); clutter (boxes,
//   cylinders; some touching a sphere); a background level, gradient and vignetting; and in a quarter of the
//   scenes a bright panel across part of a dark field, with dark spheres (steel, backlit) on the panel and
//   bright ones (ceramic, lit) on the field.
//
// Image formation:
//   1. The generator marks the tiles (64 x 64 px, in undistorted pixel coordinates) that any object's image
//      reaches; POV-Ray renders only those, at 3x resolution with 6x6 antialiasing, linear
//      (File_Gamma 1, 16-bit RGBA): one animation whose frame k has a camera looking at tile k (the same
//      pinhole image plane, the direction vector moved to the tile), split over --jobs POV-Ray processes
//      (POV-Ray waits more than it computes per frame). The antialiasing is 6x6 (18x18 samples an output
//      pixel: 3x3 left the light centroid of an 11 px sphere 0.005 px off its image, 6x6 0.001 px) and
//      adaptive (+A0.02: every pixel that differs from a neighbour, so every edge; against antialiasing
//      every pixel this changed no pixel by more than 1/8 DN on the first scenes tried).
//      POV-Ray's background is transparent: the alpha channel is each sample's object coverage.
//   2. Each output pixel near a tile is the mean of its 3 x 3 sub-pixels, each taken (bilinearly, through
//      the inverse of OpenCV's distortion model, solved by Newton's method to 1e-9 px) from the tiles:
//      colour times alpha, plus (1 - alpha) times the background the generator draws (level, panel,
//      gradient) at that pixel.
//   3. The whole frame is multiplied by the vignetting, blurred by a Gaussian of the scene's blur, given
//      Gaussian noise, rounded and clamped to the bit depth.
// Truth per sphere: proj (distorted projection of the centre, cv::projectPoints), proj_undistorted,
// ellipse_center_undistorted, radius_px (geometric mean of the image ellipse's semi-axes), whole (the
// outline inside the frame by 1 px), contrast_dn (the noiseless frame before blur: mean of the ring
// 0.6-0.85 r inside against the background drawn at 1.2-1.5 r), cnr (contrast_dn / noise), touching (the
// outline within 2 px + 2 blur sigma of another object's), gap_px, class (lighting, +glossy, +stem),
// saturated, eligible (whole, cnr >= 8, radius_px >= 6, not touching: issue 35's found-share population).
// Pixel centres are integers.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pov_render.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

using nlohmann::json;

namespace
{

const char *TOOL = "pov_stress";
constexpr int GENERATOR_VERSION = 4; // bump when a seed's scene or image formation changes (the cache key)
constexpr int T = 64;                // tile, output px
constexpr int S = 3;                 // supersampling
constexpr int AA = 6;                // POV-Ray antialiasing grid per high-resolution pixel

// Uniform and normal numbers from mt19937_64's raw output (fixed by the standard).
struct Rng {
    std::mt19937_64 g;
    explicit Rng(uint64_t seed) : g(seed) {}
    double u() { return double(g() >> 11) * 0x1.0p-53; }
    double u(double a, double b) { return a + (b - a) * u(); }
    double logu(double a, double b) { return std::exp(u(std::log(a), std::log(b))); }
    int i(int a, int b) { return a + int(u() * (b - a + 1) * (1 - 1e-12)); } // a..b
    bool p(double prob) { return u() < prob; }
    double n()
    {
        const double a = std::max(u(), 1e-300), b = u();
        return std::sqrt(-2 * std::log(a)) * std::cos(2 * CV_PI * b);
    }
};

struct Camera {
    int w = 0, h = 0;
    double f = 0, cx = 0, cy = 0;
    std::array<double, 5> d{0, 0, 0, 0, 0};
    bool distorted() const { return d[0] || d[1] || d[2] || d[3] || d[4]; }
    cv::Matx33d K() const { return {f, 0, cx, 0, f, cy, 0, 0, 1}; }
};

// OpenCV's model, normalised undistorted -> distorted, with its Jacobian.
cv::Point2d distort_n(const Camera &c, cv::Point2d p, cv::Matx22d *J = nullptr)
{
    const double k1 = c.d[0], k2 = c.d[1], p1 = c.d[2], p2 = c.d[3], k3 = c.d[4];
    const double x = p.x, y = p.y, r2 = x * x + y * y;
    const double rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    if (J) {
        const double g = 2 * (k1 + r2 * (2 * k2 + 3 * k3 * r2)); // d rad / d r2, times 2
        *J = {rad + x * x * g + 2 * p1 * y + 6 * p2 * x, x * y * g + 2 * p1 * x + 2 * p2 * y,
              x * y * g + 2 * p1 * x + 2 * p2 * y, rad + y * y * g + 6 * p1 * y + 2 * p2 * x};
    }
    return {x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

cv::Point2d to_px(const Camera &c, cv::Point2d n)
{
    return {c.f * n.x + c.cx, c.f * n.y + c.cy};
}
cv::Point2d to_n(const Camera &c, cv::Point2d px)
{
    return {(px.x - c.cx) / c.f, (px.y - c.cy) / c.f};
}
cv::Point2d distort_px(const Camera &c, cv::Point2d und)
{
    return to_px(c, distort_n(c, to_n(c, und)));
}

// Distorted px -> undistorted px by Newton's method from `start` (undistorted px); false if it does not
// converge. Jinv: d(undistorted)/d(distorted) there.
bool undistort_px(const Camera &c, cv::Point2d dist, cv::Point2d start, cv::Point2d &und, cv::Matx22d *Jinv)
{
    const cv::Point2d t = to_n(c, dist);
    cv::Point2d p = to_n(c, start);
    cv::Matx22d J;
    for (int it = 0; it < 40; ++it) {
        const cv::Point2d e = distort_n(c, p, &J) - t;
        const cv::Matx22d Ji = J.inv();
        const cv::Point2d step{Ji(0, 0) * e.x + Ji(0, 1) * e.y, Ji(1, 0) * e.x + Ji(1, 1) * e.y};
        p -= step;
        if (std::hypot(step.x, step.y) < 1e-15) break;
    }
    const cv::Point2d e = distort_n(c, p, &J) - t;
    und = to_px(c, p);
    if (Jinv) *Jinv = J.inv();
    return std::hypot(e.x, e.y) * c.f < 1e-9;
}

struct Material {
    double level = 128; // 8-bit DN: the emission (flat), or the pigment's grey times (ambient + diffuse)
    bool lit = false;   // lamps, else emission
    double ambient = 1; // lit: ambient share; diffuse = 1 - ambient
    double phong = 0, phong_size = 40;
};

struct SphereT {
    cv::Vec3d c; // camera frame (x right, y down, z forward), mm
    double r = 0;
    Material m, stem_m;
    std::string lighting; // flat | backlit | coaxial | ring | lamp
    bool bright = true;   // brighter than its background
    double stem = 0;      // stem radius / sphere radius
    cv::Vec3d stem_end;
    // image, undistorted px: ellipse centre, semi-axes, angle
    cv::Point2d ec;
    double a = 0, b = 0, ang = 0;
    std::vector<cv::Point2d> outline; // distorted px
};

struct Clutter {
    bool box = true;
    cv::Vec3d c;    // box: centre; cylinder: one end
    cv::Matx33d R;  // box: rotation (camera frame)
    cv::Vec3d half; // box: half sizes
    cv::Vec3d e;    // cylinder: other end
    double rad = 0; // cylinder radius
    Material m;
    int touches = -1; // the sphere it was placed against, or -1
    std::vector<cv::Point2d> und_hull, outline;
};

struct Scene {
    uint64_t seed = 0;
    std::string preset;
    Camera cam;
    int bits = 8;
    double noise = 1, blur = 0.6;
    std::string lighting;
    double ambient = 1;
    std::vector<cv::Vec3d> lamps; // camera frame, mm
    std::vector<double> lamp_i;
    std::vector<double> lamp_off_deg;
    bool glossy = false;
    double phong = 0, phong_size = 40;
    double stems = 0;
    double bg = 30, panel_bg = -1; // panel_bg < 0: no panel
    cv::Rect2d panel;
    double grad_x = 0, grad_y = 0, vignette = 0;
    double coverage_target = 0;
    double r_lo = 10, r_hi = 20;
    std::vector<SphereT> sph;
    std::vector<Clutter> clutter;
};

double bg_at(const Scene &s, double x, double y)
{
    double v = s.bg;
    if (s.panel_bg >= 0 && x >= s.panel.x && x < s.panel.x + s.panel.width && y >= s.panel.y &&
        y < s.panel.y + s.panel.height)
        v = s.panel_bg;
    return v * (1 + s.grad_x * (x / (s.cam.w - 1) - 0.5) + s.grad_y * (y / (s.cam.h - 1) - 0.5));
}

double illum_at(const Scene &s, double x, double y)
{
    const double dx = x - (s.cam.w - 1) / 2.0, dy = y - (s.cam.h - 1) / 2.0;
    const double rc2 = std::pow((s.cam.w - 1) / 2.0, 2) + std::pow((s.cam.h - 1) / 2.0, 2);
    return 1 - s.vignette * (dx * dx + dy * dy) / rc2;
}

// The sphere's image conic in undistorted px (the tangent cone through K): centre, semi-axes, angle.
void sphere_ellipse(const Camera &cam, SphereT &s)
{
    const cv::Matx33d Q = s.c * s.c.t() - (s.c.dot(s.c) - s.r * s.r) * cv::Matx33d::eye();
    const cv::Matx33d Ki = cam.K().inv();
    const cv::Matx33d M = Ki.t() * Q * Ki;
    const cv::Matx22d A{M(0, 0), M(0, 1), M(1, 0), M(1, 1)};
    const cv::Vec2d bv{M(0, 2), M(1, 2)};
    const cv::Vec2d x0 = -(A.inv() * bv);
    const double k = (x0.t() * A * x0)(0) - M(2, 2);
    cv::Mat ev, evec;
    cv::eigen(cv::Mat(A), ev, evec);
    s.ec = {x0[0], x0[1]};
    s.a = std::sqrt(k / ev.at<double>(0));
    s.b = std::sqrt(k / ev.at<double>(1));
    s.ang = std::atan2(evec.at<double>(0, 1), evec.at<double>(0, 0));
    s.outline.clear();
    for (int i = 0; i < 96; ++i) {
        const double t = 2 * CV_PI * i / 96;
        const double ex = s.a * std::cos(t), ey = s.b * std::sin(t);
        const cv::Point2d u{s.ec.x + ex * std::cos(s.ang) - ey * std::sin(s.ang),
                            s.ec.y + ex * std::sin(s.ang) + ey * std::cos(s.ang)};
        s.outline.push_back(distort_px(cam, u));
    }
}

cv::Point2d project_und(const Camera &cam, const cv::Vec3d &p)
{
    return {cam.f * p[0] / p[2] + cam.cx, cam.f * p[1] / p[2] + cam.cy};
}

// The convex hull of points, densified (edges cut into pieces of at most 4 px) so that the distorted
// polygon follows curved edges.
std::vector<cv::Point2d> dense_hull(const std::vector<cv::Point2d> &pts)
{
    std::vector<cv::Point2f> p32(pts.begin(), pts.end()), h;
    cv::convexHull(p32, h);
    std::vector<cv::Point2d> out;
    for (size_t i = 0; i < h.size(); ++i) {
        const cv::Point2d a = h[i], b = h[(i + 1) % h.size()];
        const int n = std::max(1, int(std::ceil(cv::norm(b - a) / 4)));
        for (int k = 0; k < n; ++k) out.push_back(a + (b - a) * (double(k) / n));
    }
    return out;
}

std::vector<cv::Point2d> cylinder_pts(const Camera &cam, cv::Vec3d a, cv::Vec3d b, double rad)
{
    const cv::Vec3d ax = cv::normalize(b - a);
    cv::Vec3d u = ax.cross(cv::Vec3d(0, 0, 1));
    if (cv::norm(u) < 1e-6) u = ax.cross(cv::Vec3d(1, 0, 0));
    u = cv::normalize(u);
    const cv::Vec3d v = ax.cross(u);
    std::vector<cv::Point2d> pts;
    for (int i = 0; i < 24; ++i) {
        const double t = 2 * CV_PI * i / 24;
        const cv::Vec3d o = rad * (std::cos(t) * u + std::sin(t) * v);
        pts.push_back(project_und(cam, a + o));
        pts.push_back(project_und(cam, b + o));
    }
    return pts;
}

std::vector<cv::Point2d> box_pts(const Camera &cam, const Clutter &c)
{
    std::vector<cv::Point2d> pts;
    for (int i = 0; i < 8; ++i) {
        const cv::Vec3d q{(i & 1 ? 1 : -1) * c.half[0], (i & 2 ? 1 : -1) * c.half[1],
                          (i & 4 ? 1 : -1) * c.half[2]};
        pts.push_back(project_und(cam, c.c + c.R * q));
    }
    return pts;
}

std::vector<cv::Point2d> distort_all(const Camera &cam, const std::vector<cv::Point2d> &u)
{
    std::vector<cv::Point2d> d;
    for (const auto &p : u) d.push_back(distort_px(cam, p));
    return d;
}

double seg_dist(cv::Point2d p, cv::Point2d a, cv::Point2d b)
{
    const cv::Point2d ab = b - a;
    const double L2 = ab.dot(ab);
    const double t = L2 > 0 ? std::clamp((p - a).dot(ab) / L2, 0.0, 1.0) : 0.0;
    return cv::norm(p - (a + t * ab));
}

// Distance between two closed polygons (0 when they overlap or one holds the other).
double poly_dist(const std::vector<cv::Point2d> &A, const std::vector<cv::Point2d> &B)
{
    std::vector<cv::Point2f> a32(A.begin(), A.end()), b32(B.begin(), B.end());
    double best = 1e30;
    for (size_t i = 0; i < A.size(); ++i)
        for (size_t j = 0; j < B.size(); ++j) {
            best = std::min(best, seg_dist(A[i], B[j], B[(j + 1) % B.size()]));
            best = std::min(best, seg_dist(B[j], A[i], A[(i + 1) % A.size()]));
        }
    for (const auto &p : b32)
        if (cv::pointPolygonTest(a32, p, false) >= 0) return 0;
    for (const auto &p : a32)
        if (cv::pointPolygonTest(b32, p, false) >= 0) return 0;
    return best;
}

cv::Rect2d bbox(const std::vector<cv::Point2d> &p)
{
    double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
    for (const auto &q : p) {
        x0 = std::min(x0, q.x);
        y0 = std::min(y0, q.y);
        x1 = std::max(x1, q.x);
        y1 = std::max(y1, q.y);
    }
    return {x0, y0, x1 - x0, y1 - y0};
}

double rect_gap(const cv::Rect2d &a, const cv::Rect2d &b)
{
    const double dx = std::max({0.0, a.x - (b.x + b.width), b.x - (a.x + a.width)});
    const double dy = std::max({0.0, a.y - (b.y + b.height), b.y - (a.y + a.height)});
    return std::hypot(dx, dy);
}

// A random rotation (uniform enough for clutter): three angles.
cv::Matx33d rand_rot(Rng &r)
{
    const double a = r.u(0, 2 * CV_PI), b = r.u(-1, 1) * CV_PI / 2, c = r.u(0, 2 * CV_PI);
    const cv::Matx33d Rz{std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1};
    const cv::Matx33d Ry{std::cos(b), 0, std::sin(b), 0, 1, 0, -std::sin(b), 0, std::cos(b)};
    const cv::Matx33d Rx{1, 0, 0, 0, std::cos(c), -std::sin(c), 0, std::sin(c), std::cos(c)};
    return Rz * Ry * Rx;
}

bool distortion_ok(const Camera &c)
{
    // the model must be one-to-one over the frame: Newton converges from every border point, and the
    // radial map keeps a positive slope out to beyond the corners
    const double rmax =
        std::hypot(std::max(c.cx, c.w - 1 - c.cx), std::max(c.cy, c.h - 1 - c.cy)) / c.f * 1.6;
    for (int i = 0; i <= 200; ++i) {
        const double r = rmax * i / 200, r2 = r * r;
        const double slope = 1 + 3 * c.d[0] * r2 + 5 * c.d[1] * r2 * r2;
        if (slope < 0.3) return false;
    }
    for (int i = 0; i <= 64; ++i) {
        const double t = i / 64.0;
        const cv::Point2d pts[4] = {
            {t * (c.w - 1), 0}, {t * (c.w - 1), c.h - 1.0}, {0, t * (c.h - 1)}, {c.w - 1.0, t * (c.h - 1)}};
        for (const auto &p : pts) {
            cv::Point2d u;
            if (!undistort_px(c, p, p, u, nullptr)) return false;
        }
    }
    return true;
}

Material lit_material(const Scene &s, double level)
{
    Material m;
    m.level = level;
    m.lit = true;
    m.ambient = s.ambient;
    m.phong = s.phong;
    m.phong_size = s.phong_size;
    return m;
}

Material flat_material(double level)
{
    Material m;
    m.level = level;
    return m;
}

Scene draw_scene(uint64_t seed, const std::string &preset)
{
    Rng r(seed * 0x9E3779B97F4A7C15ull + 35);
    Scene s;
    s.seed = seed;
    s.preset = preset;
    const bool test = preset == "test";
    Camera &c = s.cam;
    // frame
    const double mpx = test ? 0.3072 : r.logu(0.3, 12.0);
    const double aspects[5] = {4.0 / 3, 5.0 / 4, 3.0 / 2, 16.0 / 10, 1.0};
    const double asp = test ? 4.0 / 3 : aspects[r.i(0, 4)];
    c.w = std::max(64, int(std::round(std::sqrt(mpx * 1e6 * asp) / 16)) * 16);
    c.h = std::max(64, int(std::round(c.w / asp / 8)) * 8);
    const double fov = r.u(30, 75) * CV_PI / 180;
    c.f = c.w / 2.0 / std::tan(fov / 2);
    c.cx = (c.w - 1) / 2.0 + r.u(-0.03, 0.03) * c.w;
    c.cy = (c.h - 1) / 2.0 + r.u(-0.03, 0.03) * c.h;
    if (test) {
        c.cx = (c.w - 1) / 2.0;
        c.cy = (c.h - 1) / 2.0;
    }
    if (r.p(0.6) && !test) {
        for (int att = 0; att < 30; ++att) {
            c.d = {r.u(-0.3, 0.12), r.u(-0.05, 0.1), r.u(-1, 1) * 1e-3, r.u(-1, 1) * 1e-3, 0};
            if (distortion_ok(c)) break;
            c.d = {0, 0, 0, 0, 0};
        }
    }
    const int bitsv[5] = {8, 10, 12, 14, 16};
    s.bits = test ? 16 : bitsv[r.i(0, 4)];
    s.noise = test ? 0.0 : r.logu(0.5, 8);
    s.blur = test ? 0.6 : r.logu(0.4, 3);
    // lighting
    const char *lights[5] = {"flat", "backlit", "coaxial", "ring", "lamp"};
    s.lighting = test ? "flat" : lights[r.i(0, 4)];
    const double zmid = r.u(300, 2000); // mm, scene depth
    if (s.lighting == "coaxial" || s.lighting == "ring" || s.lighting == "lamp") {
        s.ambient = s.lighting == "lamp" ? r.u(0.2, 1.0) : r.u(0.1, 0.6);
        if (s.lighting == "coaxial") {
            s.lamps.push_back({0, 0, 0});
        } else if (s.lighting == "ring") {
            const int n = 4 + 2 * r.i(0, 2);
            const double rho = r.u(20, 120), ph = r.u(0, 2 * CV_PI);
            for (int k = 0; k < n; ++k)
                s.lamps.push_back(
                    {rho * std::cos(ph + 2 * CV_PI * k / n), rho * std::sin(ph + 2 * CV_PI * k / n), 0});
        } else {
            const int n = r.i(1, 3);
            for (int k = 0; k < n; ++k) {
                const double th = r.u(0, 60) * CV_PI / 180, az = r.u(0, 2 * CV_PI),
                             dist = zmid * r.u(0.7, 1.5);
                // from the scene centre (0, 0, zmid) towards the camera side, th off the optical axis
                const cv::Vec3d dir{std::sin(th) * std::cos(az), std::sin(th) * std::sin(az), -std::cos(th)};
                s.lamps.push_back(cv::Vec3d(0, 0, zmid) + dist * dir);
                s.lamp_off_deg.push_back(th * 180 / CV_PI);
            }
        }
        const double share = 1.0 / double(s.lamps.size());
        s.lamp_i.assign(s.lamps.size(), share);
        s.glossy = r.p(0.4);
        if (s.glossy) {
            s.phong = r.u(0.1, 0.6);
            s.phong_size = r.logu(10, 200);
        }
    }
    s.stems = (!test && r.p(0.4)) ? r.u(0.02, 0.45) : 0.0;
    // background: a dark field for front light and flat bright spheres, a bright one for backlight;
    // flat scenes pick their polarity; a quarter of the scenes add a panel of the other kind
    const bool bright_field =
        s.lighting == "backlit" || (s.lighting == "flat" && r.p(0.4)) || (s.lighting != "flat" && r.p(0.15));
    s.bg = bright_field ? r.u(120, 235) : r.u(4, 90);
    if (test) s.bg = 30;
    if (!test && r.p(0.25)) {
        s.panel_bg = bright_field ? r.u(4, 60) : r.u(150, 235);
        const double pw = r.u(0.3, 0.6) * c.w, ph = r.u(0.4, 1.0) * c.h;
        s.panel = {r.u(0, c.w - pw), r.u(0, c.h - ph), pw, ph};
    }
    if (!test && r.p(0.5)) {
        s.grad_x = r.u(-0.4, 0.4);
        s.grad_y = r.u(-0.4, 0.4);
    }
    s.vignette = (!test && r.p(0.5)) ? r.u(0.05, 0.5) : 0.0;
    // spheres
    s.r_lo = test ? 10 : r.logu(4, 50);
    s.r_hi = test ? 24 : std::min(60.0, s.r_lo * r.logu(1, 3));
    s.coverage_target = test ? 0.005 : r.logu(1e-4, 0.4);
    const double rm = 0.5 * (s.r_lo + s.r_hi), area = double(c.w) * c.h;
    int n = int(std::lround(s.coverage_target * area / (CV_PI * rm * rm)));
    // at most 16 spheres (the host's refinement takes 0.3-0.6 s each), 40 on frames up to 1 Mpx, where a
    // large share of the frame covered needs them
    n = std::clamp(n, 1, test ? 3 : (area <= 1e6 ? 40 : 16));
    if (test) n = 3;
    double c_lo = r.logu(15, 250), c_hi = std::min(250.0, c_lo * r.logu(1, 4));
    if (test) c_lo = 60, c_hi = 210;
    const double touch_p = test ? 0 : r.u(0, 0.25);
    const double trunc_p = test ? 0 : r.u(0, 0.15);
    std::vector<cv::Rect2d> boxes;
    std::vector<std::vector<cv::Point2d>> polys; // distorted outlines of placed objects (spheres + stems)
    std::vector<int> owner;                      // sphere index of each polygon (-1: clutter)
    for (int att = 0; att < 4000 && int(s.sph.size()) < n; ++att) {
        SphereT sp;
        const double z = zmid * r.u(0.8, 1.25);
        const double rpx = r.logu(s.r_lo, std::max(s.r_lo * 1.0001, s.r_hi));
        const bool trunc = r.p(trunc_p);
        const bool touch = !s.sph.empty() && r.p(touch_p);
        // centre in undistorted px: anywhere (truncated ones across a border)
        cv::Point2d up{r.u(0, c.w - 1), r.u(0, c.h - 1)};
        if (trunc) {
            const int side = r.i(0, 3);
            const double o = r.u(-0.7, 0.7) * rpx;
            if (side == 0) up.x = o;
            if (side == 1) up.x = c.w - 1 + o;
            if (side == 2) up.y = o;
            if (side == 3) up.y = c.h - 1 + o;
        }
        if (touch) {
            // beside an earlier sphere, gap 0-2 px
            const SphereT &o = s.sph[size_t(r.i(0, int(s.sph.size()) - 1))];
            const double ang = r.u(0, 2 * CV_PI), rr = 0.5 * (o.a + o.b) + rpx + r.u(0, 2);
            up = o.ec + cv::Point2d(rr * std::cos(ang), rr * std::sin(ang));
        }
        cv::Point2d un;
        {
            // the drawn point is where the sphere is seen (distorted px): undistort it
            if (!undistort_px(c, up, up, un, nullptr)) continue;
        }
        sp.c = cv::Vec3d((un.x - c.cx) / c.f * z, (un.y - c.cy) / c.f * z, z);
        sp.r = rpx * cv::norm(sp.c) / c.f;
        sphere_ellipse(c, sp);
        if (!std::isfinite(sp.a) || !std::isfinite(sp.b) || sp.a > 90) continue;
        const cv::Rect2d bb = bbox(sp.outline);
        if (bb.x > c.w || bb.y > c.h || bb.x + bb.width < 0 || bb.y + bb.height < 0) continue;
        if (test && (bb.x < 10 || bb.y < 10 || bb.x + bb.width > c.w - 11 || bb.y + bb.height > c.h - 11))
            continue;
        // its background: the panel or the field; it must lie wholly in one of them
        const cv::Point2d edc = distort_px(c, sp.ec);
        const double bl = bg_at(s, edc.x, edc.y);
        bool straddle = false;
        if (s.panel_bg >= 0) {
            const cv::Rect2d pr = s.panel;
            const bool in0 = pr.contains(sp.outline[0]);
            for (const auto &q : sp.outline) straddle |= pr.contains(q) != in0;
            const double m = 3 * s.blur + 4;
            const cv::Rect2d grow(pr.x - m, pr.y - m, pr.width + 2 * m, pr.height + 2 * m),
                shrink(pr.x + m, pr.y + m, pr.width - 2 * m, pr.height - 2 * m);
            for (const auto &q : sp.outline) straddle |= (grow.contains(q) && !shrink.contains(q));
        }
        if (straddle) continue;
        const bool on_bright = bl > 110;
        // stem
        if (s.stems > 0) {
            sp.stem = s.stems;
            const double a = r.u(-1, 1) * 30 * CV_PI / 180, b = r.u(0, 10) * CV_PI / 180;
            const cv::Vec3d d =
                cv::normalize(cv::Vec3d(std::sin(a), std::cos(a) * std::cos(b), std::cos(a) * std::sin(b)));
            const double len = sp.r * r.u(4, 25); // a rod of 4-25 sphere radii (a scene's whole frame of
            // rods running out of it costs hundreds of tiles)
            sp.stem_end = sp.c + len * d;
        }
        std::vector<cv::Point2d> stem_poly;
        if (sp.stem > 0)
            stem_poly = distort_all(c, dense_hull(cylinder_pts(c, sp.c, sp.stem_end, sp.stem * sp.r)));
        // clearance: another object's outline at least 6 px + 3 blur away unless touching was drawn
        const double clear = touch ? 0.0 : 6 + 3 * s.blur;
        bool ok = true;
        const cv::Rect2d sbb = bbox(sp.outline);
        for (size_t k = 0; k < polys.size() && ok; ++k) {
            if (rect_gap(boxes[k], sbb) > clear + 1) {
                // the stem may still pass near
            } else {
                const double d = poly_dist(polys[k], sp.outline);
                if (d < clear || (touch && d <= 0)) ok = false;
            }
            if (ok && !stem_poly.empty() && rect_gap(boxes[k], bbox(stem_poly)) <= 6 + 3 * s.blur) {
                if (poly_dist(polys[k], stem_poly) < 6 + 3 * s.blur) ok = false;
            }
        }
        if (!ok) continue;
        // levels: contrast against the local background, bright on a dark field, dark on a bright one
        double con = r.logu(c_lo, std::max(c_lo * 1.0001, c_hi));
        sp.bright = !on_bright;
        if (sp.bright)
            con = std::min(con, 252 - bl);
        else
            con = std::min(con, bl - 3);
        if (con < 5) continue;
        const double level = sp.bright ? bl + con : bl - con;
        if (s.lighting == "flat" || s.lighting == "backlit" ||
            (on_bright && s.panel_bg >= 0 && s.lamps.size())) {
            sp.m = flat_material(level);
            sp.lighting = s.lighting == "flat" ? "flat" : "backlit";
            if (s.lighting == "backlit" && sp.bright) sp.lighting = "flat";
        } else {
            sp.m = lit_material(s, level);
            sp.lighting = s.lighting;
        }
        sp.stem_m = sp.m;
        if (sp.stem > 0) {
            // half the rods are the sphere's material; the rest dimmer (30 %) or of the other polarity (20 %)
            const double k = r.u(), f = r.u(0.2, 0.8);
            if (k >= 0.5)
                sp.stem_m.level =
                    std::clamp(k < 0.8 ? bl + f * (level - bl) : bl - f * (level - bl), 3.0, 250.0);
        }
        s.sph.push_back(sp);
        polys.push_back(sp.outline);
        boxes.push_back(bbox(sp.outline));
        owner.push_back(int(s.sph.size()) - 1);
        if (!stem_poly.empty()) {
            polys.push_back(stem_poly);
            boxes.push_back(bbox(stem_poly));
            owner.push_back(int(s.sph.size()) - 1);
        }
    }
    if (s.sph.empty()) pov::die(TOOL, "seed " + std::to_string(seed) + ": no sphere could be placed");
    // clutter: boxes and cylinders, some placed against a sphere (behind it)
    const int nclut = (!test && r.p(0.5)) ? r.i(1, 8) : 0;
    for (int att = 0; att < 400 && int(s.clutter.size()) < nclut; ++att) {
        Clutter cl;
        cl.box = r.p(0.5);
        const bool touch = r.p(0.3);
        const double z = zmid * r.u(0.8, 1.6);
        cv::Point2d up{r.u(0, c.w - 1), r.u(0, c.h - 1)};
        const double size_px = r.logu(8, std::max(12.0, std::min(400.0, 0.15 * std::min(c.w, c.h))));
        int tgt = -1;
        if (touch) {
            tgt = r.i(0, int(s.sph.size()) - 1);
            const SphereT &o = s.sph[size_t(tgt)];
            const double ang = r.u(0, 2 * CV_PI), rr = 0.5 * (o.a + o.b) + 0.5 * size_px;
            up = o.ec + cv::Point2d(rr * std::cos(ang), rr * std::sin(ang));
        }
        const double mm = size_px * z / c.f;
        const cv::Vec3d cc((up.x - c.cx) / c.f * z, (up.y - c.cy) / c.f * z,
                           touch ? std::max(z, s.sph[size_t(tgt)].c[2] + 2 * s.sph[size_t(tgt)].r + mm) : z);
        if (cl.box) {
            cl.c = cc;
            cl.R = rand_rot(r);
            cl.half = {0.5 * mm * r.u(0.3, 1), 0.5 * mm * r.u(0.3, 1), 0.5 * mm * r.u(0.3, 1)};
            cl.und_hull = dense_hull(box_pts(c, cl));
        } else {
            const cv::Matx33d R = rand_rot(r);
            const cv::Vec3d ax = R * cv::Vec3d(0, 0, 1);
            const double len = mm * r.u(0.5, 3);
            cl.c = cc - 0.5 * len * ax;
            cl.e = cc + 0.5 * len * ax;
            cl.rad = 0.5 * mm * r.u(0.1, 0.5);
            cl.und_hull = dense_hull(cylinder_pts(c, cl.c, cl.e, cl.rad));
        }
        bool front = true;
        if (cl.box) {
            for (int i = 0; i < 8; ++i) {
                const cv::Vec3d q{(i & 1 ? 1 : -1) * cl.half[0], (i & 2 ? 1 : -1) * cl.half[1],
                                  (i & 4 ? 1 : -1) * cl.half[2]};
                front &= (cl.c + cl.R * q)[2] > 20;
            }
        } else {
            front = cl.c[2] - cl.rad > 20 && cl.e[2] - cl.rad > 20;
        }
        if (!front) continue;
        cl.outline = distort_all(c, cl.und_hull);
        const cv::Rect2d cb = bbox(cl.outline);
        if (cb.width > 0.5 * c.w || cb.height > 0.5 * c.h) continue;
        bool ok = true;
        for (size_t k = 0; k < polys.size() && ok; ++k) {
            if (rect_gap(boxes[k], cb) > 12 + 3 * s.blur) continue;
            const double d = poly_dist(polys[k], cl.outline);
            const bool mine = touch && owner[k] == tgt;
            if (mine) {
                if (d > 2) ok = false; // touching: within 2 px (overlapping behind the sphere is fine)
            } else if (d < 6 + 3 * s.blur) {
                ok = false;
            }
        }
        if (touch && ok) {
            // the clutter must not cover the sphere: it lies behind, so only the outline near it matters
            const double d = poly_dist(s.sph[size_t(tgt)].outline, cl.outline);
            ok = d <= 2;
        }
        if (!ok) continue;
        const double bl = bg_at(s, cb.x + cb.width / 2, cb.y + cb.height / 2);
        const double con = r.logu(15, 200);
        const double level = std::clamp(r.p(0.5) ? bl + con : bl - con, 3.0, 250.0);
        cl.m = s.lamps.empty() ? flat_material(level) : lit_material(s, level);
        cl.touches = touch ? tgt : -1;
        s.clutter.push_back(cl);
        polys.push_back(cl.outline);
        boxes.push_back(cb);
        owner.push_back(-1);
    }
    return s;
}

std::string finish_str(const Material &m)
{
    std::ostringstream f;
    f.precision(9);
    // pigment grey times (ambient + diffuse) = level: ambient + diffuse = 1
    f << "pigment { rgb " << m.level / 255.0 << " } finish { ";
    if (m.lit) {
        f << "emission 0 ambient " << m.ambient << " diffuse " << 1 - m.ambient << " brilliance 1";
        if (m.phong > 0) f << " phong " << m.phong << " phong_size " << m.phong_size;
    } else {
        f << "emission 1 ambient 0 diffuse 0";
    }
    f << " } no_shadow";
    return f.str();
}

std::string pv(const cv::Vec3d &p)
{
    std::ostringstream o;
    o.precision(17);
    o << "<" << p[0] << "," << -p[1] << "," << p[2] << ">"; // POV-Ray: left-handed, y up
    return o.str();
}

struct Tiling {
    int gx0 = 0, gy0 = 0, nx = 0, ny = 0; // tile grid origin (output px, undistorted) and size
    std::vector<int> tiles;               // index ty * nx + tx of each rendered tile
};

// The undistorted range the frame sees, and the tiles any object's image reaches (3 px margin).
Tiling mark_tiles(const Scene &s)
{
    const Camera &c = s.cam;
    double x0 = 0, y0 = 0, x1 = c.w - 1, y1 = c.h - 1;
    if (c.distorted()) {
        for (int i = 0; i <= 256; ++i) {
            const double t = i / 256.0;
            const cv::Point2d pts[4] = {{t * (c.w - 1), 0},
                                        {t * (c.w - 1), c.h - 1.0},
                                        {0, t * (c.h - 1)},
                                        {c.w - 1.0, t * (c.h - 1)}};
            for (const auto &p : pts) {
                cv::Point2d u;
                undistort_px(c, p, p, u, nullptr);
                x0 = std::min(x0, u.x);
                y0 = std::min(y0, u.y);
                x1 = std::max(x1, u.x);
                y1 = std::max(y1, u.y);
            }
        }
    }
    Tiling t;
    t.gx0 = int(std::floor(x0)) - 4;
    t.gy0 = int(std::floor(y0)) - 4;
    t.nx = int(std::ceil((x1 + 4 - t.gx0) / T)) + 1;
    t.ny = int(std::ceil((y1 + 4 - t.gy0) / T)) + 1;
    cv::Mat mask = cv::Mat::zeros(t.ny * T, t.nx * T, CV_8U);
    auto draw = [&](const std::vector<cv::Point2d> &und) {
        std::vector<cv::Point> p;
        for (const auto &q : dense_hull(und)) {
            const double X = std::clamp(q.x - t.gx0, -1e5, 1e5), Y = std::clamp(q.y - t.gy0, -1e5, 1e5);
            p.emplace_back(int(std::lround(X)), int(std::lround(Y)));
        }
        cv::fillConvexPoly(mask, p, 255);
        cv::polylines(mask, p, true, 255, 7);
    };
    for (const auto &sp : s.sph) {
        std::vector<cv::Point2d> u;
        for (int i = 0; i < 64; ++i) {
            const double a = 2 * CV_PI * i / 64, ex = sp.a * std::cos(a), ey = sp.b * std::sin(a);
            u.push_back({sp.ec.x + ex * std::cos(sp.ang) - ey * std::sin(sp.ang),
                         sp.ec.y + ex * std::sin(sp.ang) + ey * std::cos(sp.ang)});
        }
        draw(u);
        if (sp.stem > 0) draw(cylinder_pts(c, sp.c, sp.stem_end, sp.stem * sp.r));
    }
    for (const auto &cl : s.clutter) draw(cl.und_hull);
    for (int ty = 0; ty < t.ny; ++ty)
        for (int tx = 0; tx < t.nx; ++tx)
            if (cv::countNonZero(mask(cv::Rect(tx * T, ty * T, T, T)))) t.tiles.push_back(ty * t.nx + tx);
    return t;
}

void write_pov(const Scene &s, const Tiling &t, const std::string &path)
{
    const Camera &c = s.cam;
    std::ofstream f(path);
    f.precision(17);
    f << "// pov_stress seed " << s.seed << ": frame k of the animation renders tile k (" << T * S << "x"
      << T * S << " px, " << S << "x the output resolution)\n";
    f << "#version 3.7;\nglobal_settings { assumed_gamma 1.0 ambient_light rgb 1 max_trace_level 5 }\n";
    f << "background { rgbt <0,0,0,1> }\n";
    const int TS = T * S;
    // an animation of one frame is no animation to POV-Ray (frame_number 0, no number in the file name):
    // a single tile is rendered twice
    const size_t nf = std::max<size_t>(2, t.tiles.size());
    auto tile = [&](size_t k) { return t.tiles[std::min(k, t.tiles.size() - 1)]; };
    f << "#declare DX = array[" << nf << "] {";
    for (size_t k = 0; k < nf; ++k) {
        const int tx = tile(k) % t.nx;
        const double i0 = double(S) * (t.gx0 + tx * T);
        f << (k ? "," : "") << i0 + TS / 2.0 - S * (0.5 + c.cx);
    }
    f << "}\n#declare DY = array[" << nf << "] {";
    for (size_t k = 0; k < nf; ++k) {
        const int ty = tile(k) / t.nx;
        const double j0 = double(S) * (t.gy0 + ty * T);
        f << (k ? "," : "") << -(j0 + TS / 2.0 - S * (0.5 + c.cy));
    }
    f << "}\n#declare K = frame_number - 1;\n";
    f << "camera { perspective location <0,0,0> direction <DX[K], DY[K], " << c.f * S << "> right <" << TS
      << ",0,0> up <0," << TS << ",0> }\n";
    for (size_t k = 0; k < s.lamps.size(); ++k)
        f << "light_source { " << pv(s.lamps[k]) << " rgb " << s.lamp_i[k] << " }\n";
    for (const auto &sp : s.sph) {
        f << "sphere { " << pv(sp.c) << ", " << sp.r << " " << finish_str(sp.m) << " }\n";
        if (sp.stem > 0)
            f << "cylinder { " << pv(sp.c) << ", " << pv(sp.stem_end) << ", " << sp.stem * sp.r << " "
              << finish_str(sp.stem_m) << " }\n";
    }
    for (const auto &cl : s.clutter) {
        if (cl.box) {
            // camera -> POV: F = diag(1, -1, 1); POV's matrix maps row vectors: p' = p M + t, M = (F R)^T
            const cv::Matx33d F{1, 0, 0, 0, -1, 0, 0, 0, 1};
            const cv::Matx33d FR = F * cl.R;
            const cv::Vec3d tt = F * cl.c;
            f << "box { <" << -cl.half[0] << "," << -cl.half[1] << "," << -cl.half[2] << ">, <" << cl.half[0]
              << "," << cl.half[1] << "," << cl.half[2] << "> matrix <";
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) f << FR(j, i) << ",";
            f << tt[0] << "," << tt[1] << "," << tt[2] << "> " << finish_str(cl.m) << " }\n";
        } else {
            f << "cylinder { " << pv(cl.c) << ", " << pv(cl.e) << ", " << cl.rad << " " << finish_str(cl.m)
              << " }\n";
        }
    }
}

struct Tile {
    cv::Mat p, a; // colour times alpha (8-bit DN), alpha; CV_32F, TS x TS
};

// Renders every tile: one POV-Ray animation split over `jobs` processes.
std::map<int, Tile> render_tiles(const Scene &, const Tiling &t, const std::string &dir, int jobs)
{
    std::map<int, Tile> out;
    const int n = int(t.tiles.size());
    if (!n) return out;
    const std::string tdir = dir + "/tiles";
    std::filesystem::remove_all(tdir);
    pov::make_dir(TOOL, tdir);
    const int TS = T * S;
    const int nf = std::max(2, n); // frames: write_pov renders a single tile twice
    jobs = std::max(1, std::min(jobs, nf));
    std::string cmd = "cd '" + tdir + "' || exit 1; ";
    for (int j = 0; j < jobs; ++j) {
        const int a = 1 + nf * j / jobs, b = nf * (j + 1) / jobs;
        if (a > b) continue;
        cmd += "povray +I../scene.pov +Ot.png +W" + std::to_string(TS) + " +H" + std::to_string(TS) +
               " +KFI1 +KFF" + std::to_string(nf) + " +SF" + std::to_string(a) + " +EF" + std::to_string(b) +
               " +FN16 +UA File_Gamma=1.0 +A0.02 +AM1 +R" + std::to_string(AA) +
               " -J -D +Q9 -V -GA +WT1 > log" + std::to_string(j) + " 2>&1 & p" + std::to_string(j) + "=$!; ";
    }
    cmd += "ok=0; ";
    for (int j = 0; j < jobs; ++j) cmd += "wait $p" + std::to_string(j) + " || ok=1; ";
    cmd += "exit $ok";
    if (std::system(cmd.c_str()) != 0) pov::die(TOOL, "povray failed (see " + tdir + "/log*)");
    // frame k is t<k>.png, zero-padded to the digits of the frame count
    const int digits = int(std::to_string(nf).size());
    for (int k = 0; k < n; ++k) {
        char name[32];
        std::snprintf(name, sizeof name, "t%0*d.png", digits, k + 1);
        const std::string png = tdir + "/" + name;
        const cv::Mat img = cv::imread(png, cv::IMREAD_UNCHANGED);
        if (img.empty() || img.depth() != CV_16U || img.channels() != 4 || img.cols != TS || img.rows != TS)
            pov::die(TOOL, png + ": not the expected 16-bit RGBA tile");
        std::vector<cv::Mat> ch;
        cv::split(img, ch);
        Tile tl;
        ch[3].convertTo(tl.a, CV_32F, 1.0 / 65535);
        ch[1].convertTo(tl.p, CV_32F, 255.0 / 65535);
        tl.p = tl.p.mul(tl.a); // straight alpha -> colour times coverage
        out[t.tiles[size_t(k)]] = tl;
    }
    std::filesystem::remove_all(tdir);
    return out;
}

struct Composite {
    cv::Mat lin;   // the noiseless frame before blur, 8-bit DN (CV_64F)
    cv::Mat alpha; // object coverage (CV_32F)
};

Composite compose(const Scene &s, const Tiling &t, const std::map<int, Tile> &tiles)
{
    const Camera &c = s.cam;
    const int TS = T * S;
    Composite out;
    out.lin.create(c.h, c.w, CV_64F);
    out.alpha = cv::Mat::zeros(c.h, c.w, CV_32F);
    for (int y = 0; y < c.h; ++y)
        for (int x = 0; x < c.w; ++x) out.lin.at<double>(y, x) = bg_at(s, x, y);
    const long I0 = long(S) * t.gx0, J0 = long(S) * t.gy0;
    auto fetch = [&](long i, long j, float &p, float &a) {
        const long di = i - I0, dj = j - J0;
        p = a = 0;
        if (di < 0 || dj < 0) return;
        const long tx = di / TS, ty = dj / TS;
        if (tx >= t.nx || ty >= t.ny) return;
        const auto it = tiles.find(int(ty * t.nx + tx));
        if (it == tiles.end()) return;
        const int u = int(di - tx * TS), v = int(dj - ty * TS);
        p = it->second.p.at<float>(v, u);
        a = it->second.a.at<float>(v, u);
    };
    auto tile_at = [&](double ux, double uy) {
        const long tx = long(std::floor((ux + 0.5 - t.gx0) / T)),
                   ty = long(std::floor((uy + 0.5 - t.gy0) / T));
        if (tx < 0 || ty < 0 || tx >= t.nx || ty >= t.ny) return false;
        return tiles.count(int(ty * t.nx + tx)) > 0;
    };
    const int B = 8;
    for (int by = 0; by < c.h; by += B)
        for (int bx = 0; bx < c.w; bx += B) {
            // the block's undistorted footprint: any rendered tile within it?
            const cv::Point2d bc{bx + B / 2.0, by + B / 2.0};
            cv::Point2d ub = bc;
            cv::Matx22d Jb = cv::Matx22d::eye();
            if (c.distorted()) undistort_px(c, bc, bc, ub, &Jb);
            const double R = B * 2.0 + 4;
            bool any = false;
            for (double dy = -R; dy <= R && !any; dy += T / 2.0)
                for (double dx = -R; dx <= R && !any; dx += T / 2.0) any = tile_at(ub.x + dx, ub.y + dy);
            for (double dy : {-R, R})
                for (double dx : {-R, R}) any = any || tile_at(ub.x + dx, ub.y + dy);
            if (!any) continue;
            for (int y = by; y < std::min(by + B, c.h); ++y)
                for (int x = bx; x < std::min(bx + B, c.w); ++x) {
                    cv::Point2d u{double(x), double(y)};
                    cv::Matx22d Ji = cv::Matx22d::eye();
                    if (c.distorted()) undistort_px(c, {double(x), double(y)}, ub, u, &Ji);
                    double P = 0, A = 0;
                    for (int b = 0; b < S; ++b)
                        for (int a = 0; a < S; ++a) {
                            const double ox = (a + 0.5) / S - 0.5, oy = (b + 0.5) / S - 0.5;
                            // Ji maps distorted to undistorted offsets (normalised units scale alike)
                            const double ux = u.x + Ji(0, 0) * ox + Ji(0, 1) * oy;
                            const double uy = u.y + Ji(1, 0) * ox + Ji(1, 1) * oy;
                            const double X = S * (ux + 0.5) - 0.5, Y = S * (uy + 0.5) - 0.5;
                            const double fx = std::floor(X + 1e-9), fy = std::floor(Y + 1e-9);
                            const double wx = std::max(0.0, X - fx), wy = std::max(0.0, Y - fy);
                            const long i = long(fx), j = long(fy);
                            float p00, a00, p10, a10, p01, a01, p11, a11;
                            fetch(i, j, p00, a00);
                            fetch(i + 1, j, p10, a10);
                            fetch(i, j + 1, p01, a01);
                            fetch(i + 1, j + 1, p11, a11);
                            P += (1 - wy) * ((1 - wx) * p00 + wx * p10) + wy * ((1 - wx) * p01 + wx * p11);
                            A += (1 - wy) * ((1 - wx) * a00 + wx * a10) + wy * ((1 - wx) * a01 + wx * a11);
                        }
                    P /= S * S;
                    A /= S * S;
                    if (A <= 0) continue;
                    out.lin.at<double>(y, x) = P + (1 - A) * out.lin.at<double>(y, x);
                    out.alpha.at<float>(y, x) = float(A);
                }
        }
    for (int y = 0; y < c.h; ++y)
        for (int x = 0; x < c.w; ++x) out.lin.at<double>(y, x) *= illum_at(s, x, y);
    return out;
}

cv::Mat finish_frame(const Scene &s, const cv::Mat &lin, Rng &r)
{
    cv::Mat lo;
    lin.convertTo(lo, CV_32F);
    if (s.blur > 0) cv::GaussianBlur(lo, lo, cv::Size(0, 0), s.blur, s.blur, cv::BORDER_REPLICATE);
    const double scale = std::ldexp(1.0, s.bits - 8), maxv = std::ldexp(1.0, s.bits) - 1;
    cv::Mat out(lo.size(), s.bits > 8 ? CV_16U : CV_8U);
    for (int y = 0; y < lo.rows; ++y)
        for (int x = 0; x < lo.cols; ++x) {
            const double v =
                std::clamp(std::round(lo.at<float>(y, x) * scale + s.noise * scale * r.n()), 0.0, maxv);
            if (s.bits > 8)
                out.at<uint16_t>(y, x) = uint16_t(v);
            else
                out.at<uint8_t>(y, x) = uint8_t(v);
        }
    return out;
}

json scene_json(const Scene &s)
{
    const Camera &c = s.cam;
    json lamps = json::array();
    for (size_t k = 0; k < s.lamps.size(); ++k)
        lamps.push_back({s.lamps[k][0], s.lamps[k][1], s.lamps[k][2]});
    return {{"seed", s.seed},
            {"preset", s.preset},
            {"generator", "pov_stress"},
            {"generator_version", GENERATOR_VERSION},
            {"width", c.w},
            {"height", c.h},
            {"K", {c.f, c.f, c.cx, c.cy}},
            {"dist", c.d},
            {"bits", s.bits},
            {"noise", s.noise},
            {"blur", s.blur},
            {"lighting", s.lighting},
            {"ambient", s.ambient},
            {"lamps", lamps},
            {"lamp_off_axis_deg", s.lamp_off_deg},
            {"glossy", s.glossy},
            {"phong", s.phong},
            {"phong_size", s.phong_size},
            {"stems", s.stems},
            {"bg", s.bg},
            {"panel_bg", s.panel_bg < 0 ? json(nullptr) : json(s.panel_bg)},
            {"panel",
             s.panel_bg < 0 ? json(nullptr) : json({s.panel.x, s.panel.y, s.panel.width, s.panel.height})},
            {"gradient", {s.grad_x, s.grad_y}},
            {"vignette", s.vignette},
            {"coverage_target", s.coverage_target},
            {"radius_range_px", {s.r_lo, s.r_hi}},
            {"clutter", s.clutter.size()},
            {"supersample", S},
            {"aa", AA},
            {"tile_px", T},
            {"renderer", "POV-Ray 3.7"}};
}

} // namespace

int main(int argc, char **argv)
{
    uint64_t seed = 1;
    std::string out, preset;
    int jobs = 6;
    bool dry = false, linear = false;
    CLI::App app{
        "pov_stress: a randomized sphere scene for make stress, ray-traced by POV-Ray, with its truth"};
    app.add_option("--seed", seed, "the scene's seed")->required();
    app.add_option("-o,--out", out, "output directory (created)");
    app.add_option("--jobs", jobs, "POV-Ray processes (default 6: POV-Ray waits more than it computes)")
        ->check(CLI::Range(1, 64));
    app.add_option("--preset", preset, "test: a small flat emissive scene for the generator's own test")
        ->check(CLI::IsMember({"test"}));
    app.add_flag("--linear", linear,
                 "also write DIR/linear.tiff: the noiseless frame before blur (32-bit float, DN)");
    app.add_flag("--dry-run", dry, "print the drawn scene and its spheres as JSON; no rendering");
    CLI11_PARSE(app, argc, argv);
    if (!dry && out.empty()) pov::die(TOOL, "--out is required unless --dry-run");

    const auto t0 = std::chrono::steady_clock::now();
    const Scene s = draw_scene(seed, preset);
    const Camera &c = s.cam;
    const Tiling til = mark_tiles(s);
    json scene = scene_json(s);
    scene["tiles"] = til.tiles.size();
    if (dry) {
        json sp = json::array();
        for (const auto &q : s.sph)
            sp.push_back({{"center_3d", {q.c[0], q.c[1], q.c[2]}},
                          {"radius", q.r},
                          {"level", q.m.level},
                          {"lighting", q.lighting},
                          {"stem", q.stem}});
        std::printf("%s\n", json({{"scene", scene}, {"spheres", sp}}).dump().c_str());
        return 0;
    }
    pov::make_dir(TOOL, out);
    write_pov(s, til, out + "/scene.pov");
    const auto tiles = render_tiles(s, til, out, jobs);
    const Composite comp = compose(s, til, tiles);
    Rng noise_rng(seed * 0xD1B54A32D192ED03ull + 7);
    const cv::Mat frame = finish_frame(s, comp.lin, noise_rng);

    // truth
    const cv::Matx33d K = c.K();
    json spheres = json::array();
    const double maxlin = 255.0 * 0.999;
    for (size_t i = 0; i < s.sph.size(); ++i) {
        const SphereT &q = s.sph[i];
        std::vector<cv::Point3d> obj{cv::Point3d(q.c[0], q.c[1], q.c[2])};
        std::vector<cv::Point2d> img;
        cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Mat(K),
                          std::vector<double>(c.d.begin(), c.d.end()), img);
        const cv::Point2d und = project_und(c, q.c);
        const double rpx = std::sqrt(q.a * q.b);
        bool whole = true;
        for (const auto &p : q.outline) whole &= p.x >= 1 && p.y >= 1 && p.x <= c.w - 2 && p.y <= c.h - 2;
        // contrast: the noiseless frame before blur, ring 0.6-0.85 r against the background drawn at 1.2-1.5
        // r
        const cv::Point2d ed = distort_px(c, q.ec);
        double sin_ = 0, sout = 0;
        int nin = 0, nout = 0;
        bool sat = false;
        const int R = int(std::ceil(rpx * 1.6)) + 2;
        double sect[8] = {0}, sectb[8] = {0};
        int nsect[8] = {0}, nsectb[8] = {0};
        for (int y = int(ed.y) - R; y <= int(ed.y) + R; ++y)
            for (int x = int(ed.x) - R; x <= int(ed.x) + R; ++x) {
                if (x < 0 || y < 0 || x >= c.w || y >= c.h) continue;
                const double d = std::hypot(x - ed.x, y - ed.y) / rpx;
                const int k = int(std::floor((std::atan2(y - ed.y, x - ed.x) + CV_PI) / (2 * CV_PI) * 8)) & 7;
                if (d <= 0.85 && comp.lin.at<double>(y, x) >= maxlin * illum_at(s, x, y)) sat = true;
                if ((d >= 0.6 && d <= 0.85) || (rpx < 5 && d <= 0.6)) {
                    sin_ += comp.lin.at<double>(y, x);
                    nin++;
                    sect[k] += comp.lin.at<double>(y, x);
                    nsect[k]++;
                }
                if (d >= 1.2 && d <= 1.5) {
                    const double b = bg_at(s, x, y) * illum_at(s, x, y);
                    sout += b;
                    nout++;
                    sectb[k] += b;
                    nsectb[k]++;
                }
            }
        double con = 0, con_min = 1e30;
        if (nin && nout) {
            con = std::fabs(sin_ / nin - sout / nout);
            for (int k = 0; k < 8; ++k)
                if (nsect[k] && nsectb[k])
                    con_min = std::min(con_min, std::fabs(sect[k] / nsect[k] - sectb[k] / nsectb[k]));
        }
        if (con_min > 1e29) con_min = con;
        // touching: the outline within 2 px + 2 blur of another object's (another sphere, its stem, clutter)
        double gap = 1e30;
        for (size_t j = 0; j < s.sph.size(); ++j) {
            if (j == i) continue;
            if (rect_gap(bbox(s.sph[j].outline), bbox(q.outline)) < 50)
                gap = std::min(gap, poly_dist(s.sph[j].outline, q.outline));
            if (s.sph[j].stem > 0) {
                const auto sp = distort_all(c, dense_hull(cylinder_pts(c, s.sph[j].c, s.sph[j].stem_end,
                                                                       s.sph[j].stem * s.sph[j].r)));
                if (rect_gap(bbox(sp), bbox(q.outline)) < 50) gap = std::min(gap, poly_dist(sp, q.outline));
            }
        }
        for (const auto &cl : s.clutter)
            if (rect_gap(bbox(cl.outline), bbox(q.outline)) < 50)
                gap = std::min(gap, poly_dist(cl.outline, q.outline));
        const bool touching = gap <= 2 + 2 * s.blur;
        std::string cls = q.lighting;
        if (q.m.lit && q.m.phong > 0) cls += "+glossy";
        if (q.stem > 0) cls += "+stem";
        const double cnr = s.noise > 0 ? con / s.noise : 1e9;
        const bool eligible = whole && cnr >= 8 && rpx >= 6 && !touching;
        spheres.push_back({{"center_3d", {q.c[0], q.c[1], q.c[2]}},
                           {"radius", q.r},
                           {"proj", {img[0].x, img[0].y}},
                           {"proj_undistorted", {und.x, und.y}},
                           {"ellipse_center_undistorted", {q.ec.x, q.ec.y}},
                           {"radius_px", rpx},
                           {"semi_axes_px", {q.a, q.b}},
                           {"whole", whole},
                           {"contrast_dn", con},
                           {"contrast_min_dn", con_min},
                           {"cnr", std::min(cnr, 1e9)},
                           {"touching", touching},
                           {"gap_px", gap > 1e29 ? json(nullptr) : json(gap)},
                           {"class", cls},
                           {"lighting", q.lighting},
                           {"glossy", q.m.lit && q.m.phong > 0},
                           {"stem", q.stem},
                           {"polarity", q.bright ? "bright" : "dark"},
                           {"level_dn", q.m.level},
                           {"saturated", sat},
                           {"eligible", eligible}});
    }
    double cover = 0, cover_sph = 0;
    for (int y = 0; y < c.h; ++y)
        for (int x = 0; x < c.w; ++x) cover += comp.alpha.at<float>(y, x);
    for (const auto &q : s.sph) cover_sph += CV_PI * q.a * q.b;
    scene["coverage"] = cover / (double(c.w) * c.h);
    scene["coverage_spheres"] = cover_sph / (double(c.w) * c.h);
    json cl = json::array();
    for (const auto &q : s.clutter)
        cl.push_back({{"type", q.box ? "box" : "cylinder"}, {"touches", q.touches}, {"level_dn", q.m.level}});
    const json truth = {{"scene", scene}, {"spheres", spheres}, {"clutter", cl}};

    cv::imwrite(out + "/frame.png", frame);
    if (linear) {
        cv::Mat l32;
        comp.lin.convertTo(l32, CV_32F);
        cv::imwrite(out + "/linear.tiff", l32);
    }
    if (s.bits > 8 && s.bits < 16) {
        cv::Mat full;
        frame.convertTo(full, CV_16U, std::ldexp(1.0, 16 - s.bits));
        cv::imwrite(out + "/frame_full.png", full);
    } else {
        std::filesystem::remove(out + "/frame_full.png");
    }
    {
        cv::FileStorage fs(out + "/camera.yaml", cv::FileStorage::WRITE);
        fs << "image_width" << c.w << "image_height" << c.h;
        fs << "camera_matrix" << cv::Mat(K);
        fs << "distortion_coefficients" << cv::Mat(std::vector<double>(c.d.begin(), c.d.end())).reshape(1, 1);
    }
    // truth.json last: its presence marks a complete scene (make stress's cache)
    const std::string tmp = out + "/truth.json.tmp";
    std::ofstream(tmp) << truth.dump(1) << "\n";
    std::filesystem::rename(tmp, out + "/truth.json");
    std::printf("%s: seed %llu, %dx%d %d-bit, %s, %zu spheres, %zu tiles, %.1f s\n", out.c_str(),
                (unsigned long long)seed, c.w, c.h, s.bits, s.lighting.c_str(), s.sph.size(),
                til.tiles.size(),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return 0;
}
