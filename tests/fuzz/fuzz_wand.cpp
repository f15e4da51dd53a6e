// libFuzzer harness: WAND.json (parse_wand through the bounded JSON reader, and the whole session:
// parse_wand_session), then the ball matching on spheres made from the input's bytes. An accepted session
// has 1-8 cameras and every frame an image list of one entry per camera. An accepted wand has 2 balls, or 3
// of distinct, positive radii and lengths between distinct balls, each longer than its two radii; a match
// names distinct trusted spheres. Only std::runtime_error (a named refusal) may escape.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "common/input.h"
#include "sphere/wand.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const std::string text(reinterpret_cast<const char *>(data), size);
    try {
        const ballcal::WandSession ses = ballcal::parse_wand_session(text, "dir/wand.json");
        if (ses.cameras.empty() || ses.cameras.size() > 8 || ses.frames.empty()) __builtin_trap();
        for (const auto *fs : {&ses.frames, &ses.check_frames})
            for (const auto &f : *fs)
                if (f.images.size() != ses.cameras.size()) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    ballcal::Wand w;
    try {
        w = ballcal::parse_wand(ballcal::parse_json_input(text, "wand.json"), "wand.json");
    } catch (const std::runtime_error &) {
        return 0;
    }
    if (w.balls.size() < 2 || w.balls.size() > 3 || w.lengths.empty()) __builtin_trap();
    for (size_t i = 0; i < w.balls.size(); i++) {
        if (!(w.balls[i].radius_mm > 0)) __builtin_trap();
        for (size_t j = 0; j < i; j++)
            if (w.balls[i].radius_mm == w.balls[j].radius_mm && w.balls.size() == 3) __builtin_trap();
    }
    for (const auto &l : w.lengths)
        if (l.a == l.b || l.a >= w.balls.size() || l.b >= w.balls.size() ||
            !(l.mm > w.balls[l.a].radius_mm + w.balls[l.b].radius_mm))
            __builtin_trap();
    // up to 6 spheres from the input's first bytes (unit-radius centres, some flagged)
    std::vector<ballcal::SphereOut> s;
    for (size_t k = 0; k < 6 && 13 * (k + 1) <= size; k++) {
        ballcal::SphereOut o;
        int8_t c[12];
        std::memcpy(c, data + 13 * k, 12);
        o.center_mm = {double(c[0]), double(c[1]), 50.0 + std::fabs(double(c[2]))};
        o.has_3d = true;
        o.flags = (data[13 * k + 12] & 1) ? BC_FLAG_LOW_CONTRAST : 0;
        s.push_back(o);
    }
    const ballcal::WandMatch m = ballcal::match_wand(w, s);
    if (m.found) {
        if (m.sphere.size() != w.balls.size() || m.length_mm.size() != w.lengths.size()) __builtin_trap();
        for (size_t a = 0; a < m.sphere.size(); a++) {
            if (m.sphere[a] < 0 || size_t(m.sphere[a]) >= s.size() ||
                (s[size_t(m.sphere[a])].flags & ~BC_FLAGS_INFO))
                __builtin_trap();
            for (size_t b = 0; b < a; b++)
                if (m.sphere[a] == m.sphere[b]) __builtin_trap();
        }
        if (!std::isfinite(m.rms_error_mm)) __builtin_trap();
    }
    return 0;
}
