// libFuzzer harness: the PGM reader on arbitrary bytes.
#include <cstdint>
#include <stdexcept>

#include "common/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        ballcal::Image img = ballcal::parse_pgm(data, size, "fuzz.pgm");
        if (img.data.size() != size_t(img.width) * img.height * (img.bits > 8 ? 2 : 1)) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    return 0;
}
