// The bodies of `sphere simulate`, `sensitivity` and `accuracy`: the options the parse gave, turned into
// the studies' own (host/studies/).
#include <filesystem>
#include <stdexcept>

#include "cli/commands.h"

namespace ballcal::cli
{

int run_accuracy(const AccuracyOpts &o)
{
    std::filesystem::create_directories(o.out);
    return cmd_accuracy(o);
}

int run_simulate(const SimulateCmd &c)
{
    SimulateOpts so = c.so;
    if (!c.camera.empty())
        so.camera = load_camera_yaml(c.camera);
    else {
        so.camera.width = c.width;
        so.camera.height = c.height;
        so.camera.fx = c.fx;
        so.camera.fy = c.fy > 0 ? c.fy : c.fx;
        so.camera.cx = c.cx >= 0 ? c.cx : (c.width - 1) / 2.0;
        so.camera.cy = c.cy >= 0 ? c.cy : (c.height - 1) / 2.0;
    }
    if (so.camera.width < 16 || so.camera.height < 16)
        throw std::runtime_error("simulate: the camera needs image_width and image_height");
    if (!(so.sigma_min > 0 && so.sigma_max > so.sigma_min && so.sigma_max < 0.2))
        throw std::runtime_error("simulate: need 0 < sigma-min < sigma-max < 0.2");
    std::filesystem::create_directories(so.out);
    return cmd_simulate(so);
}

int run_sensitivity(const SensitivityCmd &c)
{
    SensitivityOpts so = c.so;
    so.camera.width = c.width;
    so.camera.height = c.height;
    so.camera.fx = so.camera.fy = c.fx;
    so.camera.cx = (c.width - 1) / 2.0;
    so.camera.cy = (c.height - 1) / 2.0;
    std::filesystem::create_directories(so.out);
    return cmd_sensitivity(so);
}

} // namespace ballcal::cli
