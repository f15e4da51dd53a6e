// Scene files for the renderer (`ballcal sphere render`) and random scenes.
#pragma once
#include <string>

#include <nlohmann/json.hpp>

#include "bc_render.h"
#include "sim_scene.h"
#include "common/camera.h"
#include "common/image_io.h"

namespace ballcal
{

// {"camera": {"width","height","fx","fy","cx","cy","distortion":[..]},
//  "spheres": [{"center_mm":[x,y,z], "radius_mm": r}], "occluders": [{"x0","y0","x1","y1","level"}],
//  "bg","fg","shade","noise","blur","bits","seed"}
bcr_scene scene_from_json(const nlohmann::json &j, const std::string &name);
// Stage scenes (the sim board's --scene files), parsed by the same C parser.
sim_scene load_sim_scene_json(const nlohmann::json &j, const std::string &name);
sim_scene load_sim_scene(const std::string &path);
nlohmann::json scene_to_json(const bcr_scene &scene);
// n spheres of radius r_mm at depths z0..z1 mm, spread over the frame without
// touching each other or the border (a 2 px margin beyond the image radius).
bcr_scene random_scene(const bcr_camera &cam, int n, double r_mm, double z0, double z1, uint64_t seed);
// The renderer's camera as the host's Camera (the same OpenCV model; lens.h and bcr_distort agree).
Camera camera_of(const bcr_camera &cam);
// Parameters for measuring a scene rendered with camera `c`.
Params params_for(const bcr_camera &cam, const std::string &correction);
// Renders a scene into an Image (8-bit storage for 8 bits, else 16-bit).
Image render_image(const bcr_scene &scene);
// Ground truth for every sphere, as JSON (proj, proj_undistorted, center_3d, radius).
nlohmann::json scene_truth(const bcr_scene &scene);

} // namespace ballcal
