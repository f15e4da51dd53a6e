// Line-scan frame acquisition through Aravis 0.8 (GigE Vision and USB3
// Vision cameras; Aravis's in-process fake camera for tests and `make run`).
#pragma once
#include <string>

#include "common/image_io.h"

namespace ballcal
{

struct AcquireOptions {
    std::string device; // an Aravis device id ("Fake_1", a GigE address, a USB3 Vision id)
    int lines = 16;     // lines per frame: the region is width x lines
    int width = 0;      // 0: the sensor's width
    int x_offset = 0;
    std::string pixel_format = "Mono8"; // Mono8 | Mono16
    double exposure_us = 0;             // 0: leave the camera's setting
    double line_rate_hz = 0;            // 0: leave; AcquisitionLineRate, else frame rate = line rate / lines
    std::string trigger = "none";       // none (free run) | software | a trigger source (Line0, Line1, ...)
    int timeout_ms = 3000;
    // Aravis fake cameras only (device "Fake_*" in process): the frame the fake
    // sensor shows, line y of the output being line (y mod L) of this image
    std::string inject;
};

struct Acquired {
    Image image;
    std::string device, protocol, pixel_format;
    double exposure_us = 0, frame_rate_hz = 0, line_rate_hz = 0;
    std::string line_rate_feature; // AcquisitionLineRate, or AcquisitionFrameRate (area-mode camera)
    int incomplete = 0;            // buffers that arrived incomplete and were skipped
};

// Grabs one W x N frame. Throws LinkError (exit 5) when the camera is missing,
// refuses a setting, or sends no frame within the timeout; std::runtime_error
// for bad options.
Acquired acquire_linescan(const AcquireOptions &opts);

// Fills an Aravis buffer of a fake camera from an image (the fill-pattern
// callback's work; exposed for the GigE Vision fake in the tests).
struct FakeSource {
    Image image;
    int x_offset = 0;
    size_t capacity = 0; // bytes of the buffers being filled, when Aravis does not report them
};
void fake_fill(void *arv_buffer, const FakeSource &src);

} // namespace ballcal
