// libFuzzer harness: the line-scan MODEL.json reader and the truth.json
// scorer (both read files a user passes on the command line). Whatever the
// model reader accepts must be a usable model: f in range, R a rotation,
// finite projections; only std::runtime_error (a named refusal) may escape.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "linescan/linescan.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(std::string(reinterpret_cast<const char *>(data), size));
    } catch (const nlohmann::json::exception &) {
        return 0;
    }
    ballcal::LineScanModel m;
    bool ok = false;
    try {
        m = ballcal::model_from_json(j, "MODEL.json");
        ok = true;
    } catch (const std::runtime_error &) {
    }
    if (ok) {
        if (!(m.f >= 1) || !std::isfinite(m.u0) || m.width < 1) __builtin_trap();
        double e = 0;
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                double d = 0;
                for (int q = 0; q < 3; q++) d += m.R[size_t(3 * i + q)] * m.R[size_t(3 * k + q)];
                e = std::fmax(e, std::fabs(d - (i == k)));
            }
        if (e > 1e-6) __builtin_trap();
        (void)m.project({0.0, 0.0, 1000.0});
    } else {
        m.f = 4500;
        m.u0 = 1024;
        m.width = 2048;
        m.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        m.T = {0, 0, 1000};
    }
    try {
        const ballcal::TruthScore s = ballcal::score_linescan(m, j, "truth.json");
        if (s.crossings < 1) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    return 0;
}
