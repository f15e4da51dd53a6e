// libFuzzer harness: the camera YAML reader (OpenCV FileStorage from memory);
// whatever it accepts must hold the documented ranges.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "common/camera.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        const ballcal::Camera c =
            ballcal::parse_camera_yaml(std::string(reinterpret_cast<const char *>(data), size), "fuzz.yaml");
        if (!(c.fx >= 16 && c.fy >= 16 && c.fx <= 32767 && c.fy <= 32767) || c.width < 0 || c.height < 0)
            __builtin_trap();
        for (double v : c.dist)
            if (!std::isfinite(v) || std::fabs(v) >= 8) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    return 0;
}
