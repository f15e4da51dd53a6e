#include "linescan/acquire.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>

#include <arv.h>

#include "common/aravis_util.h"
#include "common/exit_codes.h"

namespace ballcal
{

namespace
{

using arv::check;
using arv::GPtr;
using arv::image_bytes;
using arv::is_fake_id;

void fill_cb(ArvBuffer *buffer, void *data, guint32, guint32, ArvPixelFormat)
{
    fake_fill(buffer, *static_cast<const FakeSource *>(data));
}

} // namespace

void fake_fill(void *arv_buffer, const FakeSource &src)
{
    ArvBuffer *b = static_cast<ArvBuffer *>(arv_buffer);
    size_t size = 0;
    auto *dst = const_cast<uint8_t *>(image_bytes(b, &size, src.capacity));
    const gint w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
    const ArvPixelFormat pf = arv_buffer_get_image_pixel_format(b);
    const size_t bpp = pf == ARV_PIXEL_FORMAT_MONO_16 ? 2 : 1;
    if (!dst || w <= 0 || h <= 0 || size < size_t(w) * size_t(h) * bpp || src.image.height == 0) return;
    const Image &im = src.image;
    if ((bpp == 2) == (im.bits > 8)) { // same storage: whole rows (a 1392 x 1040 frame in 0.1 ms, not 5)
        const size_t row = size_t(w) * bpp;
        const size_t x0 = size_t(std::max(src.x_offset, 0)),
                     n = x0 < im.width ? std::min(size_t(w), im.width - x0) : 0;
        for (gint y = 0; y < h; y++) {
            uint8_t *d = dst + size_t(y) * row;
            std::memcpy(d, &im.data[(size_t(uint32_t(y) % im.height) * im.width + x0) * bpp], n * bpp);
            std::memset(d + n * bpp, 0, row - n * bpp);
        }
        return;
    }
    for (gint y = 0; y < h; y++)
        for (gint x = 0; x < w; x++) {
            const uint32_t sx = uint32_t(x + src.x_offset), sy = uint32_t(y) % im.height;
            uint32_t v = sx < im.width ? im.at(sx, sy) : 0;
            // the frame's levels in the camera's format: 8 <-> 16 bit by the top bits
            if (bpp == 2 && im.bits == 8) v <<= 8;
            if (bpp == 1 && im.bits > 8) v >>= (im.bits - 8);
            if (bpp == 1)
                dst[size_t(y) * size_t(w) + size_t(x)] = uint8_t(v);
            else {
                const uint16_t q = uint16_t(v);
                std::memcpy(dst + 2 * (size_t(y) * size_t(w) + size_t(x)), &q, 2);
            }
        }
}

namespace
{

void validate(const AcquireOptions &opts)
{
    if (opts.device.empty()) throw std::runtime_error("acquire: --device is required");
    if (opts.lines < 1 || opts.lines > 65535) throw std::runtime_error("acquire: --lines must be 1..65535");
    if (opts.pixel_format != "Mono8" && opts.pixel_format != "Mono16")
        throw std::runtime_error("acquire: --pixel-format must be Mono8 or Mono16");
    if (opts.timeout_ms < 1) throw std::runtime_error("acquire: --timeout-ms must be positive");
    if (!opts.inject.empty() && !is_fake_id(opts.device))
        throw std::runtime_error("acquire: --inject is for Aravis fake cameras only (device Fake_1), not " +
                                 opts.device);
}

// Opens the camera (a missing one is a LinkError listing the cameras seen) and, with --inject, makes the
// in-process fake camera show src.
GPtr<ArvCamera> open_camera(const AcquireOptions &opts, FakeSource &src, Acquired &a)
{
    GPtr<ArvCamera> cam = arv::open_camera(opts.device, a.protocol);
    ArvCamera *c = cam.get();
    a.device = opts.device;
    if (!opts.inject.empty()) {
        ArvDevice *dev = arv_camera_get_device(c);
        if (!ARV_IS_FAKE_DEVICE(dev))
            throw std::runtime_error("acquire: --inject needs the in-process fake camera");
        src.x_offset = opts.x_offset;
        arv_fake_camera_set_fill_pattern(arv_fake_device_get_fake_camera(ARV_FAKE_DEVICE(dev)), fill_cb,
                                         &src);
    }

    return cam;
}

// The region (W x N lines from x_offset), pixel format, exposure, line rate and trigger, each checked or
// read back; returns the width set.
gint configure(ArvCamera *c, const AcquireOptions &opts, Acquired &a)
{
    GError *e = nullptr;
    // the region: W x N lines
    gint sw = 0, sh = 0;
    arv_camera_get_sensor_size(c, &sw, &sh, &e);
    check(e, opts.device, "reading the sensor size");
    const gint w = opts.width > 0 ? opts.width : sw - opts.x_offset;
    if (w < 16 || opts.x_offset < 0 || opts.x_offset + w > sw)
        throw std::runtime_error("acquire: the region " + std::to_string(opts.x_offset) + "+" +
                                 std::to_string(w) + " does not fit the sensor's " + std::to_string(sw) +
                                 " px");
    arv_camera_set_pixel_format_from_string(c, opts.pixel_format.c_str(), &e);
    check(e, opts.device, "setting PixelFormat " + opts.pixel_format);
    arv_camera_set_region(c, opts.x_offset, 0, w, opts.lines, &e);
    check(e, opts.device, "setting the region to " + std::to_string(w) + " x " + std::to_string(opts.lines));
    gint rx, ry, rw, rh;
    arv_camera_get_region(c, &rx, &ry, &rw, &rh, &e);
    check(e, opts.device, "reading the region back");
    if (rw != w || rh != opts.lines)
        throw LinkError(opts.device + ": the camera set the region to " + std::to_string(rw) + " x " +
                        std::to_string(rh) + " instead of " + std::to_string(w) + " x " +
                        std::to_string(opts.lines));
    if (opts.exposure_us > 0) {
        arv_camera_set_exposure_time(c, opts.exposure_us, &e);
        check(e, opts.device, "setting the exposure to " + std::to_string(opts.exposure_us) + " us");
    }
    if (opts.line_rate_hz > 0) {
        if (arv_camera_is_feature_available(c, "AcquisitionLineRate", nullptr)) {
            arv_camera_set_float(c, "AcquisitionLineRate", opts.line_rate_hz, &e);
            check(e, opts.device, "setting AcquisitionLineRate");
            a.line_rate_feature = "AcquisitionLineRate";
        } else {
            // an area-mode camera (the fake): one frame of N lines per 1/(line rate / N)
            arv_camera_set_frame_rate(c, opts.line_rate_hz / opts.lines, &e);
            check(e, opts.device,
                  "setting the frame rate for " + std::to_string(opts.line_rate_hz) + " lines/s");
            a.line_rate_feature = "AcquisitionFrameRate";
        }
    }
    if (opts.trigger == "none")
        arv_camera_clear_triggers(c, &e);
    else if (opts.trigger == "software")
        arv_camera_set_trigger(c, "Software", &e);
    else
        arv_camera_set_trigger(c, opts.trigger.c_str(), &e);
    check(e, opts.device, "setting the trigger (" + opts.trigger + ")");
    a.exposure_us =
        arv_camera_is_exposure_time_available(c, nullptr) ? arv_camera_get_exposure_time(c, nullptr) : 0;
    a.frame_rate_hz =
        arv_camera_is_frame_rate_available(c, nullptr) ? arv_camera_get_frame_rate(c, nullptr) : 0;
    a.line_rate_hz = a.line_rate_feature == "AcquisitionLineRate"
                         ? arv_camera_get_float(c, "AcquisitionLineRate", nullptr)
                         : a.frame_rate_hz * opts.lines;
    a.pixel_format = opts.pixel_format;

    return w;
}

// The first complete image buffer after the start (incomplete ones are counted and requeued), or a
// LinkError after timeout_ms.
ArvBuffer *first_frame(ArvCamera *c, ArvStream *stream, const AcquireOptions &opts, Acquired &a)
{
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(opts.timeout_ms);
    ArvBuffer *got = nullptr;
    while (!got) {
        const auto left = std::chrono::duration_cast<std::chrono::microseconds>(
            deadline - std::chrono::steady_clock::now());
        if (left.count() <= 0) break;
        ArvBuffer *b = arv_stream_timeout_pop_buffer(stream, guint64(left.count()));
        if (!b) break;
        if (arv_buffer_get_status(b) == ARV_BUFFER_STATUS_SUCCESS &&
            arv_buffer_get_payload_type(b) == ARV_BUFFER_PAYLOAD_TYPE_IMAGE)
            got = b;
        else {
            a.incomplete++;
            arv_stream_push_buffer(stream, b);
        }
    }
    if (!got) {
        arv_camera_stop_acquisition(c, nullptr);
        throw LinkError(
            opts.device + ": no frame within " + std::to_string(opts.timeout_ms) + " ms (trigger " +
            opts.trigger +
            (a.incomplete ? ", " + std::to_string(a.incomplete) + " incomplete buffers" : std::string()) +
            "; check the trigger source, the cable and the line rate)");
    }
    return got;
}

} // namespace

Acquired acquire_linescan(const AcquireOptions &opts)
{
    validate(opts);
    FakeSource src;
    if (!opts.inject.empty()) src.image = load_image(opts.inject);
    if (is_fake_id(opts.device)) arv_enable_interface("Fake");

    Acquired a;
    GPtr<ArvCamera> cam = open_camera(opts, src, a);
    ArvCamera *c = cam.get();
    const gint w = configure(c, opts, a);
    GError *e = nullptr;
    // the stream: packet sockets need CAP_NET_RAW, the plain socket path works everywhere
    if (arv_camera_is_gv_device(c))
        arv_camera_gv_set_stream_options(c, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
    const guint payload = arv_camera_get_payload(c, &e);
    check(e, opts.device, "reading the payload size");
    GPtr<ArvStream> stream(arv_camera_create_stream(c, nullptr, nullptr, &e));
    check(e, opts.device, "creating the stream");
    if (!stream) throw LinkError(opts.device + ": cannot create a stream");
    src.capacity = payload; // before the first frame: the fake fills only after the start below
    for (int i = 0; i < 4; i++) arv_stream_push_buffer(stream.get(), arv_buffer_new(payload, nullptr));
    arv_camera_set_acquisition_mode(c, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
    check(e, opts.device, "setting continuous acquisition");
    arv_camera_start_acquisition(c, &e);
    check(e, opts.device, "starting the acquisition");
    if (opts.trigger == "software") {
        arv_camera_software_trigger(c, &e);
        check(e, opts.device, "sending a software trigger");
    }
    ArvBuffer *got = first_frame(c, stream.get(), opts, a);
    const gint bw = arv_buffer_get_image_width(got), bh = arv_buffer_get_image_height(got);
    const ArvPixelFormat pf = arv_buffer_get_image_pixel_format(got);
    size_t size = 0;
    const uint8_t *data = image_bytes(got, &size, payload);
    const size_t bpp = pf == ARV_PIXEL_FORMAT_MONO_16 ? 2 : 1;
    const bool ok = bw == w && bh == opts.lines &&
                    (pf == ARV_PIXEL_FORMAT_MONO_8 || pf == ARV_PIXEL_FORMAT_MONO_16) &&
                    size >= size_t(bw) * size_t(bh) * bpp && data;
    if (!ok) {
        arv_stream_push_buffer(stream.get(), got);
        arv_camera_stop_acquisition(c, nullptr);
        throw LinkError(opts.device + ": the frame is " + std::to_string(bw) + " x " + std::to_string(bh) +
                        " in pixel format 0x" +
                        [&] {
                            char s[16];
                            std::snprintf(s, sizeof s, "%08x", unsigned(pf));
                            return std::string(s);
                        }() +
                        ", not the " + std::to_string(w) + " x " + std::to_string(opts.lines) + " " +
                        opts.pixel_format + " asked for");
    }
    a.image.width = uint32_t(bw);
    a.image.height = uint32_t(bh);
    a.image.bits = uint8_t(bpp == 2 ? 16 : 8);
    a.image.data.assign(data, data + size_t(bw) * size_t(bh) * bpp);
    arv_stream_push_buffer(stream.get(), got);
    arv_camera_stop_acquisition(c, &e);
    check(e, opts.device, "stopping the acquisition");
    return a;
}

} // namespace ballcal
