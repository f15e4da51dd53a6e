// libFuzzer harness: the PAIRS.csv reader and, on what it accepts, the
// eq. 13 fit (which must refuse or succeed, never crash).
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "sphere/bias.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        const auto pairs =
            ballcal::parse_pairs_csv(std::string(reinterpret_cast<const char *>(data), size), "fuzz.csv");
        for (const auto &p : pairs)
            if (!std::isfinite(p.u_ideal + p.v_ideal + p.u_meas + p.v_meas)) __builtin_trap();
        if (pairs.size() <= 64) (void)ballcal::fit_poly(pairs, 695.5, 519.5);
    } catch (const std::runtime_error &) {
    }
    return 0;
}
