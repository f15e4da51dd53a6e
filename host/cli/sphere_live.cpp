// `ballcal sphere detect --device aravis:ID`: sphere centres from an area-scan
// camera as its frames arrive, and `ballcal sphere cameras`: the cameras Aravis
// sees.
//
// The queue between the camera and the measurement is the stream's buffer pool
// (--queue buffers): the camera's stream thread fills free buffers, this thread
// measures the oldest full one and gives it back. A frame that finds no free
// buffer is lost in the stream (Aravis counts an underrun) and shows as a gap
// in the frame ids: both are counted and reported, never hidden.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <mutex>
#include <stdexcept>

#include <arv.h>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "common/aravis_util.h"
#include "common/image_io.h"
#include "common/printable.h"
#include "common/progress.h"
#include "linescan/acquire.h"
#include "sphere/detector.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

// What the in-process fake camera shows: the images in turn, one per filled
// buffer. Each buffer's image is remembered, so a record can name the file the
// frame was made from.
struct FakeCycle {
    std::vector<FakeSource> src;
    std::vector<std::string> names;
    size_t next = 0;
    size_t capacity = 0;
    std::mutex m;
    std::map<const void *, size_t> shown; // buffer -> image index
};

void fill_cycle(ArvBuffer *buffer, void *data, guint32, guint32, ArvPixelFormat)
{
    auto &fc = *static_cast<FakeCycle *>(data);
    std::lock_guard<std::mutex> lk(fc.m);
    const size_t i = fc.next++ % fc.src.size();
    fc.src[i].capacity = fc.capacity;
    fake_fill(buffer, fc.src[i]);
    fc.shown[buffer] = i;
}

// Bits and storage of an unpacked mono format.
int format_bits(const std::string &pf)
{
    return pf == "Mono8" ? 8 : pf == "Mono10" ? 10 : pf == "Mono12" ? 12 : 16;
}

ArvPixelFormat format_code(const std::string &pf)
{
    return pf == "Mono8"    ? ARV_PIXEL_FORMAT_MONO_8
           : pf == "Mono10" ? ARV_PIXEL_FORMAT_MONO_10
           : pf == "Mono12" ? ARV_PIXEL_FORMAT_MONO_12
                            : ARV_PIXEL_FORMAT_MONO_16;
}

// The images --inject names (a file, or a folder's images in turn), all of one
// size, for the fake to show.
void load_injected(const std::string &inject, FakeCycle &fc)
{
    std::error_code ec;
    const std::vector<std::string> files =
        std::filesystem::is_directory(inject, ec) ? list_images(inject) : std::vector<std::string>{inject};
    for (const auto &f : files) {
        FakeSource s;
        s.image = load_image(f);
        if (!fc.src.empty() &&
            (s.image.width != fc.src[0].image.width || s.image.height != fc.src[0].image.height))
            throw std::runtime_error(f + ": " + std::to_string(s.image.width) + "x" +
                                     std::to_string(s.image.height) + ", not the " +
                                     std::to_string(fc.src[0].image.width) + "x" +
                                     std::to_string(fc.src[0].image.height) + " of " + files[0]);
        fc.src.push_back(std::move(s));
        fc.names.push_back(f);
    }
}

// The camera streaming as asked: the whole sensor (or the injected frames' size
// on the fake) at the pixel format, exposure and rate given, free-running,
// --queue buffers in its pool.
struct LiveStream {
    std::string id, protocol;
    arv::GPtr<ArvCamera> cam;
    arv::GPtr<ArvStream> stream;
    gint w = 0, h = 0;
    guint payload = 0;
    double rate = 0; // the camera's frame rate, Hz (0: it has none)
};

void start_stream(const DetectOpts &opts, FakeCycle &fc, LiveStream &ls)
{
    const std::string &id = ls.id;
    ls.cam = arv::open_camera(id, ls.protocol);
    ArvCamera *c = ls.cam.get();
    GError *e = nullptr;
    if (!fc.src.empty()) {
        ArvDevice *dev = arv_camera_get_device(c);
        if (!ARV_IS_FAKE_DEVICE(dev)) throw UsageError("--inject needs the in-process fake camera");
        arv_fake_camera_set_fill_pattern(arv_fake_device_get_fake_camera(ARV_FAKE_DEVICE(dev)), fill_cycle,
                                         &fc);
    }
    gint sw = 0, sh = 0;
    arv_camera_get_sensor_size(c, &sw, &sh, &e);
    arv::check(e, id, "reading the sensor size");
    ls.w = fc.src.empty() ? sw : gint(fc.src[0].image.width);
    ls.h = fc.src.empty() ? sh : gint(fc.src[0].image.height);
    arv_camera_set_pixel_format(c, format_code(opts.pixel_format), &e);
    arv::check(e, id, "setting PixelFormat " + opts.pixel_format);
    arv_camera_set_region(c, 0, 0, ls.w, ls.h, &e);
    arv::check(e, id, "setting the region to " + std::to_string(ls.w) + " x " + std::to_string(ls.h));
    if (opts.exposure_us > 0) {
        arv_camera_set_exposure_time(c, opts.exposure_us, &e);
        arv::check(e, id, "setting the exposure to " + std::to_string(opts.exposure_us) + " us");
    }
    if (opts.frame_rate_hz > 0) {
        arv_camera_set_frame_rate(c, opts.frame_rate_hz, &e);
        arv::check(e, id, "setting the frame rate to " + std::to_string(opts.frame_rate_hz) + " Hz");
    }
    arv_camera_clear_triggers(c, &e);
    arv::check(e, id, "clearing the triggers (free run)");
    ls.rate = arv_camera_is_frame_rate_available(c, nullptr) ? arv_camera_get_frame_rate(c, nullptr) : 0;
    if (arv_camera_is_gv_device(c))
        arv_camera_gv_set_stream_options(c, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
    ls.payload = arv_camera_get_payload(c, &e);
    arv::check(e, id, "reading the payload size");
    fc.capacity = ls.payload;
    ls.stream.reset(arv_camera_create_stream(c, nullptr, nullptr, &e));
    arv::check(e, id, "creating the stream");
    if (!ls.stream) throw LinkError(id + ": cannot create a stream");
    for (int i = 0; i < opts.queue; i++)
        arv_stream_push_buffer(ls.stream.get(), arv_buffer_new(ls.payload, nullptr));
    arv_camera_set_acquisition_mode(c, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
    arv::check(e, id, "setting continuous acquisition");
    arv_camera_start_acquisition(c, &e);
    arv::check(e, id, "starting the acquisition");
}

// What a live run saw, for its last line.
struct LiveCounts {
    int measured = 0, incomplete = 0, wrong = 0;
    uint64_t first_id = 0, last_id = 0, gaps = 0;
};

// The run's last line, on stderr so that stdout stays one record per frame. A
// frame lost for want of a free buffer shows as an underrun, and on a camera
// that numbers its frames also as a gap in the ids (the in-process fake does
// not number the frames it could not deliver): the larger of the two is what
// was lost.
void print_live_summary(const DetectOpts &opts, const LiveStream &ls, const LiveCounts &n, double secs,
                        guint64 failures, guint64 underruns)
{
    const uint64_t dropped = std::max<uint64_t>(n.gaps, underruns);
    const json sum = {{"device", opts.device},
                      {"protocol", ls.protocol},
                      {"width", ls.w},
                      {"height", ls.h},
                      {"pixel_format", opts.pixel_format},
                      {"frame_rate_hz", ls.rate},
                      {"measured", n.measured},
                      {"frame_ids", {n.first_id, n.last_id}},
                      {"dropped", dropped},
                      {"frame_id_gaps", n.gaps},
                      {"underruns", underruns},
                      {"incomplete", n.incomplete + int(failures)},
                      {"wrong_format", n.wrong},
                      {"seconds", secs},
                      {"measured_fps", secs > 0 ? n.measured / secs : 0.0}};
    if (opts.json_out)
        std::cerr << sum.dump() << "\n";
    else
        std::fprintf(stderr,
                     "live: %s (%s) %dx%d %s at %.1f Hz: %d frames measured in "
                     "%.2f s (%.1f fps), %llu dropped "
                     "(%llu frame-id gaps, %llu stream underruns), %d incomplete\n",
                     opts.device.c_str(), ls.protocol.c_str(), ls.w, ls.h, opts.pixel_format.c_str(), ls.rate,
                     n.measured, secs, secs > 0 ? n.measured / secs : 0.0, (unsigned long long)dropped,
                     (unsigned long long)n.gaps, (unsigned long long)underruns, n.incomplete + int(failures));
}

} // namespace

// One function over 80 lines on purpose: the acquisition loop pops each buffer,
// checks it, measures it and gives it back to the stream's pool in one place,
// so that no path (an incomplete buffer, a wrong format, a frame the
// measurement refuses) can keep a buffer from the camera.
int cmd_detect_live(const DetectOpts &opts)
{
    if (!opts.images.empty())
        throw UsageError("sphere detect: give IMAGE files or --device, not both (" + opts.images.front() +
                         ")");
    if (opts.device.rfind("aravis:", 0) != 0 || opts.device.size() <= 7)
        throw UsageError("--device '" + opts.device +
                         "': expected aravis:ID (an Aravis camera id; `ballcal "
                         "sphere cameras` lists them)");
    if (!opts.overlay.empty()) throw UsageError("--overlay is for image files; live frames are not kept");
    FakeCycle fc; // before the camera: its stream thread fills buffers from fc until the camera is gone
    LiveStream ls;
    ls.id = opts.device.substr(7);
    const std::string &id = ls.id;
    if (!opts.inject.empty() && !arv::is_fake_id(id))
        throw UsageError("--inject is for Aravis fake cameras only (aravis:Fake_1), not " + opts.device);
    const auto cfg = make_detect_config(opts.s);
    Detector det(cfg);
    if (!opts.inject.empty()) load_injected(opts.inject, fc);
    start_stream(opts, fc, ls);
    ArvCamera *c = ls.cam.get();
    ArvStream *stream = ls.stream.get();
    const gint w = ls.w, h = ls.h;
    const int bits = format_bits(opts.pixel_format);
    const size_t bpp = bits > 8 ? 2 : 1;
    Progress prog("sphere detect " + opts.device, size_t(opts.frames), !opts.quiet);
    LiveCounts n;
    int rc = EXIT_OK_;
    const auto t0 = std::chrono::steady_clock::now();
    while (n.measured < opts.frames) {
        ArvBuffer *b = arv_stream_timeout_pop_buffer(stream, guint64(opts.timeout_ms) * 1000);
        if (!b) {
            arv_camera_stop_acquisition(c, nullptr);
            throw LinkError(id + ": no frame within " + std::to_string(opts.timeout_ms) + " ms after " +
                            std::to_string(n.measured) +
                            " frames (check the trigger mode, the cable, the frame rate)");
        }
        if (arv_buffer_get_status(b) != ARV_BUFFER_STATUS_SUCCESS ||
            arv_buffer_get_payload_type(b) != ARV_BUFFER_PAYLOAD_TYPE_IMAGE) {
            n.incomplete++;
            arv_stream_push_buffer(stream, b);
            continue;
        }
        const uint64_t fid = arv_buffer_get_frame_id(b);
        if (n.measured > 0 && fid > n.last_id + 1) n.gaps += fid - n.last_id - 1;
        if (n.measured == 0) n.first_id = fid;
        n.last_id = fid;
        size_t size = 0;
        const uint8_t *data = arv::image_bytes(b, &size, ls.payload);
        const gint bw = arv_buffer_get_image_width(b), bh = arv_buffer_get_image_height(b);
        const ArvPixelFormat pf = arv_buffer_get_image_pixel_format(b);
        if (!data || bw != w || bh != h || pf != format_code(opts.pixel_format) ||
            size < size_t(bw) * size_t(bh) * bpp) {
            n.wrong++;
            arv_stream_push_buffer(stream, b);
            if (n.wrong > 3) {
                arv_camera_stop_acquisition(c, nullptr);
                throw LinkError(id + ": frames arrive as " + std::to_string(bw) + " x " + std::to_string(bh) +
                                ", not the " + std::to_string(w) + " x " + std::to_string(h) + " " +
                                opts.pixel_format + " asked for");
            }
            continue;
        }
        bc_frame f{};
        f.data = data;
        f.width = uint32_t(bw);
        f.height = uint32_t(bh);
        f.stride = uint32_t(size_t(bw) * bpp);
        // Mono10/12 hold their own depth; Mono16 is often 12 or 14-bit data: as for
        // 16-bit files, the bit length of the frame's largest pixel unless --bits
        // says
        f.bits =
            uint8_t(bits == 16 && !opts.s.bits ? significant_bits(reinterpret_cast<const uint16_t *>(data),
                                                                  f.width, f.height, f.stride)
                    : bits == 16               ? opts.s.bits
                                               : bits);
        std::string name = opts.device + "#" + std::to_string(fid);
        std::string shown;
        if (!fc.src.empty()) {
            std::lock_guard<std::mutex> lk(fc.m);
            const auto it = fc.shown.find(b);
            if (it != fc.shown.end()) shown = fc.names[it->second];
        }
        try {
            FrameReport r = det.measure(f, name);
            r.record["frame_id"] = fid;
            r.record["timestamp_ns"] = arv_buffer_get_timestamp(b);
            if (!shown.empty()) r.record["injected"] = shown;
            arv_stream_push_buffer(stream, b);
            if (opts.json_out)
                std::cout << record_dump(r.record) << "\n";
            else
                std::printf("%s: %zu spheres, threshold %u\n", printable(name).c_str(), r.fo.spheres.size(),
                            r.fo.threshold);
            for (const auto &note : r.notes) std::fprintf(stderr, "ballcal: %s\n", note.c_str());
        } catch (const std::exception &x) {
            arv_stream_push_buffer(stream, b);
            std::fprintf(stderr, "ballcal: %s: %s\n", printable(name).c_str(),
                         printable(x.what(), false).c_str());
            rc = EXIT_INPUT;
        }
        n.measured++;
        prog.update(size_t(n.measured));
    }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    GError *e = nullptr;
    arv_camera_stop_acquisition(c, &e);
    arv::check(e, id, "stopping the acquisition");
    guint64 completed = 0, failures = 0, underruns = 0;
    arv_stream_get_statistics(stream, &completed, &failures, &underruns);
    prog.done();
    std::fflush(stdout);
    print_live_summary(opts, ls, n, secs, failures, underruns);
    return rc;
}

int cmd_list_cameras(const CamerasOpts &opts)
{
    const bool json_out = opts.json_out;
    if (opts.fake) arv_enable_interface("Fake");
    arv_update_device_list();
    const unsigned n = arv_get_n_devices();
    auto str = [](const char *s) { return std::string(s ? s : ""); };
    for (unsigned i = 0; i < n; i++) {
        const json j = {
            {"device", "aravis:" + str(arv_get_device_id(i))},  {"protocol", str(arv_get_device_protocol(i))},
            {"vendor", str(arv_get_device_vendor(i))},          {"model", str(arv_get_device_model(i))},
            {"serial", str(arv_get_device_serial_nbr(i))},      {"address", str(arv_get_device_address(i))},
            {"physical_id", str(arv_get_device_physical_id(i))}};
        if (json_out)
            std::cout << j.dump() << "\n";
        else
            std::printf("%-40s %-10s %s %s (serial %s, %s)\n", j["device"].get<std::string>().c_str(),
                        j["protocol"].get<std::string>().c_str(), j["vendor"].get<std::string>().c_str(),
                        j["model"].get<std::string>().c_str(), j["serial"].get<std::string>().c_str(),
                        j["address"].get<std::string>().c_str());
    }
    if (!json_out && n == 0)
        std::printf("no GigE Vision or USB3 Vision camera seen (Aravis %u.%u.%u)\n", arv_get_major_version(),
                    arv_get_minor_version(), arv_get_micro_version());
    return EXIT_OK_;
}

} // namespace ballcal::cli
