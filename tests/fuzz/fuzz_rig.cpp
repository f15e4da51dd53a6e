// libFuzzer harness: the camera-calibration inputs, RIG.json and the
// positions CSV (parse_rig reads the CSV the JSON names; here the bytes go to
// each parser directly), and RIG.json's inline positions rows. Accepted positions must be finite and in range, or all
// unknown (NaN) for a CSV of image names; only
// std::runtime_error (a named refusal) may escape.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "camcal/camcal.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const std::string text(reinterpret_cast<const char *>(data), size);
    try {
        const auto f = ballcal::parse_positions_csv(text, "cam.csv", "/nonexistent");
        if (f.empty() || f.size() > 10000) __builtin_trap();
        // either every position is known (finite, in range) or none is (an image-name-only CSV: NaN)
        const bool known = std::isfinite(f[0].pos_mm[0]);
        for (const auto &r : f)
            for (double v : r.pos_mm)
                if (known ? (!std::isfinite(v) || std::fabs(v) > 1e5) : !std::isnan(v)) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    try {
        // a CSV the JSON names is not there (refused); positions inline are parsed: the same bounds hold
        const ballcal::Rig r = ballcal::parse_rig(text, "/nonexistent/rig.json");
        if (!(r.radius_mm > 0) || r.cameras.empty()) __builtin_trap();
        for (const auto &c : r.cameras) {
            if (c.frames.empty() || c.frames.size() > 10000) __builtin_trap();
            for (const auto &f : c.frames)
                for (double v : f.pos_mm)
                    if (c.positions_known ? (!std::isfinite(v) || std::fabs(v) > 1e5) : !std::isnan(v))
                        __builtin_trap();
        }
    } catch (const std::runtime_error &) {
    }
    return 0;
}
