#include "scene.h"

#include <cmath>
#include <cstring>
#include <random>
#include <stdexcept>

namespace ballcal
{

namespace
{
[[noreturn]] void bad(const std::string &name, const std::string &what)
{
    throw std::runtime_error(name + ": " + what);
}
double num(const nlohmann::json &o, const char *k, double def, const std::string &name)
{
    if (!o.contains(k)) return def;
    if (!o[k].is_number()) bad(name, std::string(k) + " must be a number");
    double v = o[k].get<double>();
    if (!std::isfinite(v)) bad(name, std::string(k) + " is not finite");
    return v;
}
int inum(const nlohmann::json &o, const char *k, int def, const std::string &name)
{
    const double v = num(o, k, def, name);
    if (v < 0 || v > 1e6 || v != std::floor(v))
        bad(name, std::string(k) + " must be a whole number in 0..1000000");
    return int(v);
}
} // namespace

bcr_scene scene_from_json(const nlohmann::json &j, const std::string &name)
{
    bcr_scene s;
    bcr_scene_default(&s);
    if (!j.is_object()) bad(name, "scene must be a JSON object");
    if (j.contains("camera")) {
        const auto &c = j["camera"];
        s.cam.width = inum(c, "width", s.cam.width, name);
        s.cam.height = inum(c, "height", s.cam.height, name);
        s.cam.fx = num(c, "fx", s.cam.fx, name);
        s.cam.fy = num(c, "fy", s.cam.fx, name);
        s.cam.cx = num(c, "cx", (s.cam.width - 1) / 2.0, name);
        s.cam.cy = num(c, "cy", (s.cam.height - 1) / 2.0, name);
        if (c.contains("distortion")) {
            const auto &d = c["distortion"];
            if (!d.is_array() || d.size() > 5) bad(name, "camera.distortion must be up to 5 numbers");
            for (size_t i = 0; i < d.size(); i++) s.cam.dist[i] = d[i].get<double>();
        }
    }
    if (s.cam.width < 8 || s.cam.height < 8 || s.cam.width > 8192 || s.cam.height > 8192)
        bad(name, "camera size outside 8..8192");
    if (j.contains("spheres")) {
        if (!j["spheres"].is_array()) bad(name, "spheres must be an array");
        for (const auto &sp : j["spheres"]) {
            if (s.nspheres >= BCR_MAX_SPHERES) bad(name, "more than 64 spheres");
            bcr_sphere &o = s.s[s.nspheres++];
            if (!sp.contains("center_mm") || !sp["center_mm"].is_array() || sp["center_mm"].size() != 3)
                bad(name, "each sphere needs center_mm [x, y, z]");
            for (size_t k = 0; k < 3; k++) o.c[k] = sp["center_mm"][k].get<double>();
            o.r = num(sp, "radius_mm", 10, name);
        }
    }
    if (j.contains("occluders")) {
        for (const auto &oc : j["occluders"]) {
            if (s.nocc >= BCR_MAX_OCCLUDERS) bad(name, "more than 8 occluders");
            bcr_rect &r = s.occ[s.nocc++];
            r.x0 = num(oc, "x0", 0, name);
            r.y0 = num(oc, "y0", 0, name);
            r.x1 = num(oc, "x1", 0, name);
            r.y1 = num(oc, "y1", 0, name);
            r.level = num(oc, "level", 0, name);
        }
    }
    s.bg = num(j, "bg", s.bg, name);
    s.fg = num(j, "fg", s.fg, name);
    s.shade = num(j, "shade", s.shade, name);
    s.noise = num(j, "noise", s.noise, name);
    s.blur = num(j, "blur", s.blur, name);
    s.bits = inum(j, "bits", s.bits, name);
    {
        const double sd = num(j, "seed", double(s.seed), name);
        if (sd < 0 || sd > 9e15 || sd != std::floor(sd)) bad(name, "seed must be a whole number in 0..9e15");
        s.seed = uint64_t(sd);
    }
    if (s.bits < 8 || s.bits > 16) bad(name, "bits must be 8..16");
    return s;
}

nlohmann::json scene_to_json(const bcr_scene &s)
{
    nlohmann::json j;
    j["camera"] = {{"width", s.cam.width},    {"height", s.cam.height}, {"fx", s.cam.fx},
                   {"fy", s.cam.fy},          {"cx", s.cam.cx},         {"cy", s.cam.cy},
                   {"distortion", s.cam.dist}};
    j["spheres"] = nlohmann::json::array();
    for (int i = 0; i < s.nspheres; i++)
        j["spheres"].push_back({{"center_mm", s.s[i].c}, {"radius_mm", s.s[i].r}});
    j["occluders"] = nlohmann::json::array();
    for (int i = 0; i < s.nocc; i++)
        j["occluders"].push_back({{"x0", s.occ[i].x0},
                                  {"y0", s.occ[i].y0},
                                  {"x1", s.occ[i].x1},
                                  {"y1", s.occ[i].y1},
                                  {"level", s.occ[i].level}});
    j["bg"] = s.bg;
    j["fg"] = s.fg;
    j["shade"] = s.shade;
    j["noise"] = s.noise;
    j["blur"] = s.blur;
    j["bits"] = s.bits;
    j["seed"] = s.seed;
    return j;
}

bcr_scene random_scene(const bcr_camera &cam, int n, double r_mm, double z0, double z1, uint64_t seed)
{
    bcr_scene s;
    bcr_scene_default(&s);
    s.cam = cam;
    s.seed = seed;
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(0, 1);
    std::vector<std::array<double, 3>> placed; // u, v, image radius
    for (int tries = 0; tries < 20000 && s.nspheres < n && s.nspheres < BCR_MAX_SPHERES; tries++) {
        const double z = z0 + (z1 - z0) * U(rng);
        const double rpx = cam.fx * r_mm / z;
        const double m = rpx * 1.5 + 6;
        if (2 * m >= cam.width || 2 * m >= cam.height) continue;
        const double u = m + (cam.width - 1 - 2 * m) * U(rng), v = m + (cam.height - 1 - 2 * m) * U(rng);
        bool ok = true;
        for (const auto &p : placed)
            if (std::hypot(p[0] - u, p[1] - v) < 1.5 * (p[2] + rpx) + 8) {
                ok = false;
                break;
            }
        if (!ok) continue;
        // Invert the lens for the ray through (u, v).
        double x, y, xd, yd;
        bcr_undistort(&cam, (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, &x, &y);
        bcr_distort(&cam, x, y, &xd, &yd);
        // Beyond the fold of a strong barrel lens no ray images there: skip.
        if (!std::isfinite(x) || !std::isfinite(y) ||
            std::hypot(cam.fx * xd + cam.cx - u, cam.fy * yd + cam.cy - v) > 1e-6)
            continue;
        bcr_sphere &o = s.s[s.nspheres++];
        o.c[0] = x * z;
        o.c[1] = y * z;
        o.c[2] = z;
        o.r = r_mm;
        placed.push_back({u, v, rpx});
    }
    return s;
}

Params params_for(const bcr_camera &c, const std::string &correction)
{
    Params p;
    Camera k;
    k.width = c.width;
    k.height = c.height;
    k.fx = c.fx;
    k.fy = c.fy;
    k.cx = c.cx;
    k.cy = c.cy;
    for (size_t i = 0; i < 5; i++) k.dist[i] = c.dist[i];
    p.camera = k;
    p.correction = correction;
    return p;
}

Image render_image(const bcr_scene &s)
{
    Image img;
    img.width = uint32_t(s.cam.width);
    img.height = uint32_t(s.cam.height);
    img.bits = uint8_t(s.bits);
    std::vector<uint16_t> px(size_t(img.width) * img.height);
    std::vector<double> work(2 * px.size());
    if (bcr_render(&s, px.data(), work.data()) != 0) throw std::runtime_error("render: invalid scene");
    const size_t bpp = img.bits > 8 ? 2 : 1;
    img.data.resize(px.size() * bpp);
    for (size_t i = 0; i < px.size(); i++) {
        if (bpp == 1)
            img.data[i] = uint8_t(px[i]);
        else
            std::memcpy(&img.data[2 * i], &px[i], 2);
    }
    return img;
}

nlohmann::json scene_truth(const bcr_scene &s)
{
    nlohmann::json t = nlohmann::json::array();
    for (int i = 0; i < s.nspheres; i++) {
        double u, v, uu, vu;
        bcr_truth(&s, i, &u, &v, &uu, &vu);
        t.push_back({{"proj", {u, v}},
                     {"proj_undistorted", {uu, vu}},
                     {"center_3d", s.s[i].c},
                     {"radius", s.s[i].r}});
    }
    return {{"spheres", t}, {"scene", scene_to_json(s)}};
}

} // namespace ballcal
