// libFuzzer harness: the PARAMS.json reader, and the fixed-point round trip
// of whatever it accepts.
#include <cstdint>
#include <stdexcept>
#include <string>

#include "common/camera.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        const ballcal::Params p =
            ballcal::parse_params_json(std::string(reinterpret_cast<const char *>(data), size), "fuzz.json");
        const bc_params b = ballcal::to_fixed(p);
        if (bc_params_check(&b) != BC_OK) __builtin_trap();
        (void)ballcal::to_fixed(ballcal::from_fixed(b));
    } catch (const std::runtime_error &) {
    }
    return 0;
}
