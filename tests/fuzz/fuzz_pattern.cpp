// libFuzzer harness: the line-scan pattern.json reader; whatever it accepts
// must hold its documented ranges.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "linescan/linescan.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        const ballcal::Pattern p = ballcal::parse_pattern_json(
            std::string(reinterpret_cast<const char *>(data), size), "pattern.json");
        if (!(p.height > 0) || !(p.stripe_width > 0) || p.stripes.size() < 4 || p.stripes.size() > 4096)
            __builtin_trap();
        for (const auto &s : p.stripes)
            if (!std::isfinite(s[0]) || !std::isfinite(s[1])) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    return 0;
}
