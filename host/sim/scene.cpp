#include "sim/scene.h"

#include <cmath>
#include <cstring>
#include <random>
#include <stdexcept>

namespace ballcal
{

bcr_scene scene_from_json(const nlohmann::json &j, const std::string &name)
{
    // One parser for scene files: the sim board's (boards/sim/sim_scene.c).
    // A stage scene renders at its first stage position.
    const sim_scene sc = load_sim_scene_json(j, name);
    bcr_scene s;
    sim_scene_at(&sc, 0, &s);
    return s;
}

sim_scene load_sim_scene_json(const nlohmann::json &j, const std::string &name)
{
    const std::string text = j.dump();
    sim_scene sc;
    char err[512];
    if (sim_scene_parse(text.data(), text.size(), &sc, err, sizeof err))
        throw std::runtime_error(name + ": " + err);
    return sc;
}

sim_scene load_sim_scene(const std::string &path)
{
    sim_scene sc;
    char err[768];
    if (sim_scene_load(path.c_str(), &sc, err, sizeof err)) throw std::runtime_error(err);
    return sc;
}

nlohmann::json scene_to_json(const bcr_scene &scene)
{
    nlohmann::json j;
    j["camera"] = {{"width", scene.cam.width},    {"height", scene.cam.height}, {"fx", scene.cam.fx},
                   {"fy", scene.cam.fy},          {"cx", scene.cam.cx},         {"cy", scene.cam.cy},
                   {"distortion", scene.cam.dist}};
    j["spheres"] = nlohmann::json::array();
    for (int i = 0; i < scene.nspheres; i++)
        j["spheres"].push_back({{"center_mm", scene.s[i].c}, {"radius_mm", scene.s[i].r}});
    j["occluders"] = nlohmann::json::array();
    for (int i = 0; i < scene.nocc; i++)
        j["occluders"].push_back({{"x0", scene.occ[i].x0},
                                  {"y0", scene.occ[i].y0},
                                  {"x1", scene.occ[i].x1},
                                  {"y1", scene.occ[i].y1},
                                  {"level", scene.occ[i].level}});
    j["bg"] = scene.bg;
    j["fg"] = scene.fg;
    j["shade"] = scene.shade;
    j["noise"] = scene.noise;
    j["blur"] = scene.blur;
    j["bits"] = scene.bits;
    j["seed"] = scene.seed;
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

Camera camera_of(const bcr_camera &cam)
{
    Camera k;
    k.width = cam.width;
    k.height = cam.height;
    k.fx = cam.fx;
    k.fy = cam.fy;
    k.cx = cam.cx;
    k.cy = cam.cy;
    for (size_t i = 0; i < 5; i++) k.dist[i] = cam.dist[i];
    return k;
}

Params params_for(const bcr_camera &cam, const std::string &correction)
{
    Params p;
    const Camera k = camera_of(cam);
    p.camera = k;
    p.correction = correction;
    return p;
}

Image render_image(const bcr_scene &scene)
{
    Image img;
    img.width = uint32_t(scene.cam.width);
    img.height = uint32_t(scene.cam.height);
    img.bits = uint8_t(scene.bits);
    std::vector<uint16_t> px(size_t(img.width) * img.height);
    std::vector<double> work(2 * px.size());
    if (bcr_render(&scene, px.data(), work.data()) != 0) throw std::runtime_error("render: invalid scene");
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

nlohmann::json scene_truth(const bcr_scene &scene)
{
    nlohmann::json t = nlohmann::json::array();
    for (int i = 0; i < scene.nspheres; i++) {
        double u, v, uu, vu;
        bcr_truth(&scene, i, &u, &v, &uu, &vu);
        t.push_back({{"proj", {u, v}},
                     {"proj_undistorted", {uu, vu}},
                     {"center_3d", scene.s[i].c},
                     {"radius", scene.s[i].r}});
    }
    return {{"spheres", t}, {"scene", scene_to_json(scene)}};
}

} // namespace ballcal
