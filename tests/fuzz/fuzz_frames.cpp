// libFuzzer harness: the line-scan FRAMES.json reader. The file is taken to
// live in tests/fuzz/corpus/frames/, beside a valid pattern.json; names it
// gives are resolved from there (the reader refuses non-regular files and
// files over 4 MiB, so a name like /dev/zero cannot hang it).
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "linescan/linescan.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    try {
        const ballcal::FrameSet fs = ballcal::parse_frames_json(
            std::string(reinterpret_cast<const char *>(data), size), "tests/fuzz/corpus/frames/FRAMES.json");
        if (fs.frames.empty() || fs.frames.size() > 10000) __builtin_trap();
        for (const auto &f : fs.frames)
            for (double v : f.stage_mm)
                if (!std::isfinite(v) || std::fabs(v) > 1e5) __builtin_trap();
    } catch (const std::runtime_error &) {
    }
    return 0;
}
