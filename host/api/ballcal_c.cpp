// libballcal's C API over the host engine (sphere/detector.h): every path measures through Detector.
#include "api/ballcal.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <cmath>
#include <initializer_list>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/ceres_log.h"
#include "common/exit_codes.h"
#include "common/image_io.h"
#include "common/input.h"
#include "camcal/calibrate.h"
#include "linescan/linescan.h"
#include "sphere/detector.h"

struct ballcal_detector {
    std::unique_ptr<ballcal::Detector> det;
    ballcal::ImageReader reader;
    ballcal::Image img;
    std::string json, error;
};

namespace
{

using ballcal::DetectSettings;

DetectSettings settings_from_json(const char *text)
{
    DetectSettings s;
    s.words = ballcal::OptionWords::keys; // messages say radius_mm, not --radius-mm
    if (!text || !*text) return s;
    const nlohmann::json j = ballcal::parse_json_input(text, "options");
    if (!j.is_object()) throw ballcal::UsageError("options: not a JSON object");
    for (const auto &kv : j.items()) {
        const std::string &k = kv.key();
        const auto &v = kv.value();
        auto str = [&](std::string &to) {
            if (!v.is_string()) throw ballcal::UsageError("options: " + k + " must be a string");
            to = v.get<std::string>();
        };
        // numbers through the settings' own range check, before they are stored: 12.7 bits is refused
        // rather than truncated to 12
        auto num = [&]() {
            if (!v.is_number()) throw ballcal::UsageError("options: " + k + " must be a number");
            const double x = v.get<double>();
            ballcal::check_detect_number(s, k, x);
            return x;
        };
        if (k == "camera")
            str(s.camera);
        else if (k == "params")
            str(s.params);
        else if (k == "correction")
            str(s.correction);
        else if (k == "engine")
            str(s.engine);
        else if (k == "polarity")
            str(s.polarity);
        else if (k == "refine")
            str(s.refine);
        else if (k == "wand")
            str(s.wand);
        else if (k == "radius_mm")
            s.radius_mm = num();
        else if (k == "bits")
            s.bits = int(num());
        else if (k == "min_contrast")
            s.min_contrast = int(num());
        else
            throw ballcal::UsageError("options: unknown key '" + k +
                                      "' (camera, params, correction, engine, polarity, refine, radius_mm, "
                                      "bits, min_contrast, wand)");
    }
    return s;
}

void fill(const ballcal::FrameReport &r, ballcal_sphere *out, size_t capacity)
{
    for (size_t i = 0; i < r.fo.spheres.size() && i < capacity; i++) {
        const ballcal::SphereOut &s = r.fo.spheres[i];
        ballcal_sphere &o = out[i];
        using ballcal::record_value; // the record's values, as ballcal_last_json gives them
        o.u = record_value(s.u);
        o.v = record_value(s.v);
        o.u_undistorted = record_value(s.u_und);
        o.v_undistorted = record_value(s.v_und);
        o.ellipse_cx = record_value(s.ecx);
        o.ellipse_cy = record_value(s.ecy);
        o.ellipse_a = record_value(s.ea);
        o.ellipse_b = record_value(s.eb);
        o.ellipse_angle_deg = record_value(s.eangle);
        o.fit_rms_px = record_value(s.fit_rms);
        o.edge_points = s.edge_points;
        o.rays = s.rays;
        o.arc_coverage_deg = s.arc_deg;
        o.contrast = s.contrast;
        o.has_center_mm = s.has_3d;
        for (int k = 0; k < 3; k++) o.center_mm[k] = record_value(s.center_mm[size_t(k)]);
        o.flags = s.flags;
        o.trusted = !(s.flags & ~BC_FLAGS_INFO);
        o.dark = s.polarity == BC_POL_DARK;
    }
}

// Runs f, mapping exceptions to a status and d->error.
template <class F> int guarded(ballcal_detector *d, F f)
{
    if (!d) return BALLCAL_ERR_USAGE;
    d->error.clear();
    try {
        return f();
    } catch (const ballcal::UsageError &e) {
        d->error = e.what();
        return BALLCAL_ERR_USAGE;
    } catch (const std::bad_alloc &) {
        d->error = "out of memory";
        return BALLCAL_ERR_INTERNAL;
    } catch (const std::exception &e) {
        d->error = e.what();
        return BALLCAL_ERR_INPUT;
    }
}

int finish(ballcal_detector *d, const ballcal::FrameReport &r, ballcal_sphere *out, size_t capacity,
           size_t *count)
{
    d->json = ballcal::record_dump(r.record);
    if (count) *count = r.fo.spheres.size();
    if (out) fill(r, out, capacity);
    if (r.fo.spheres.size() > capacity) {
        d->error = "the frame has " + std::to_string(r.fo.spheres.size()) + " spheres, out holds " +
                   std::to_string(capacity);
        return BALLCAL_ERR_CAPACITY;
    }
    return BALLCAL_OK;
}

// A calibration's options object: each key read once by its type, then any key left is refused by name.
class CalOptions
{
  public:
    CalOptions(const char *text, std::string allowed) : allowed_(std::move(allowed))
    {
        if (!text || !*text) return;
        j_ = ballcal::parse_json_input(text, "options");
        if (!j_.is_object()) throw ballcal::UsageError("options: not a JSON object");
    }
    void str(const char *k, std::string &to)
    {
        if (const nlohmann::json *v = take(k)) {
            if (!v->is_string()) throw ballcal::UsageError(std::string("options: ") + k + " must be a string");
            to = v->get<std::string>();
        }
    }
    void flag(const char *k, bool &to)
    {
        if (const nlohmann::json *v = take(k)) {
            if (!v->is_boolean()) throw ballcal::UsageError(std::string("options: ") + k + " must be true or false");
            to = v->get<bool>();
        }
    }
    // a number in lo..hi, as the commands' --max-rms-px (0.001..1000)
    void number(const char *k, double lo, double hi, double &to)
    {
        if (const nlohmann::json *v = take(k)) {
            if (!v->is_number() || !(v->get<double>() >= lo && v->get<double>() <= hi))
                throw ballcal::UsageError(std::string("options: ") + k + " must be a number in " +
                                          ballcal::sig3(lo) + ".." + ballcal::sig3(hi));
            to = v->get<double>();
        }
    }
    // one of `names`, as the commands' choices
    void choice(const char *k, std::initializer_list<const char *> names, std::string &to)
    {
        if (const nlohmann::json *v = take(k)) {
            std::string all;
            for (const char *n : names) {
                if (v->is_string() && v->get<std::string>() == n) {
                    to = n;
                    return;
                }
                all += std::string(all.empty() ? "" : ", ") + n;
            }
            throw ballcal::UsageError(std::string("options: ") + k + " must be one of " + all);
        }
    }
    // two whole numbers, as --axis F1,F2
    void frame_pair(const char *k, std::vector<int> &to)
    {
        if (const nlohmann::json *v = take(k)) {
            bool ok = v->is_array() && v->size() == 2;
            for (size_t i = 0; ok && i < 2; i++) ok = (*v)[i].is_number_integer();
            if (!ok) throw ballcal::UsageError(std::string("options: ") + k + " must be two frame numbers [F1, F2]");
            to = {(*v)[0].get<int>(), (*v)[1].get<int>()};
        }
    }
    void done() const
    {
        for (const auto &kv : j_.items())
            if (!used_.count(kv.key()))
                throw ballcal::UsageError("options: unknown key '" + kv.key() + "' (" + allowed_ + ")");
    }

  private:
    const nlohmann::json *take(const char *k)
    {
        if (!j_.is_object() || !j_.contains(k)) return nullptr;
        used_.insert(k);
        return &j_[k];
    }
    nlohmann::json j_;
    std::string allowed_;
    std::set<std::string> used_;
};

// Runs a calibration f (returning its report), mapping exceptions to a status and err.
template <class F> int calibration(char **result_json, char *err, size_t err_size, F f)
{
    std::string msg;
    int rc = BALLCAL_ERR_INTERNAL;
    ballcal::quiet_ceres_logging();
    if (result_json) *result_json = nullptr;
    if (err && err_size) err[0] = 0;
    try {
        if (!result_json) throw ballcal::UsageError("result_json is NULL");
        const std::string text = f().dump();
        char *out = static_cast<char *>(std::malloc(text.size() + 1));
        if (!out) throw std::bad_alloc();
        std::memcpy(out, text.c_str(), text.size() + 1);
        *result_json = out;
        return BALLCAL_OK;
    } catch (const ballcal::UsageError &e) {
        msg = e.what(), rc = BALLCAL_ERR_USAGE;
    } catch (const std::bad_alloc &) {
        msg = "out of memory", rc = BALLCAL_ERR_INTERNAL;
    } catch (const std::exception &e) {
        msg = e.what(), rc = BALLCAL_ERR_INPUT;
    }
    if (err && err_size) std::snprintf(err, err_size, "%s", msg.c_str());
    return rc;
}

// The three calibrations by the C API's option keys: `name` is the input file (text "") or, with its
// content in `text`, its name in messages; `images` the frames in memory (nullptr: files).
nlohmann::json camera_report(const std::string &name, const std::string &text, const ballcal::ImageSource *images,
                             const char *options_json)
{
    CalOptions k(options_json, "out, truth, compare_opencv, max_rms_px");
    ballcal::CameraCalibrationOptions o;
    std::string out;
    o.rig = name;
    o.text = text;
    o.images = images;
    k.str("out", out);
    k.str("truth", o.truth);
    k.flag("compare_opencv", o.opencv);
    k.number("max_rms_px", 1e-3, 1e3, o.max_rms_px);
    k.done();
    ballcal::OutDir dir(out);
    return ballcal::report_camera_calibration(ballcal::calibrate_camera(o), dir);
}

nlohmann::json wand_report(const std::string &name, const std::string &text, const ballcal::ImageSource *images,
                           const char *options_json)
{
    CalOptions k(options_json, "out, truth, stage, axis, compare_centres, max_rms_px");
    ballcal::WandCalibrationOptions o;
    std::string out;
    o.wand = name;
    o.text = text;
    o.images = images;
    k.str("out", out);
    k.str("truth", o.truth);
    k.str("stage", o.stage);
    k.frame_pair("axis", o.axis);
    o.axis_name = "axis";
    k.flag("compare_centres", o.centres);
    k.number("max_rms_px", 1e-3, 1e3, o.max_rms_px);
    k.done();
    ballcal::OutDir dir(out);
    return ballcal::report_wand_calibration(ballcal::calibrate_wand(o), dir);
}

nlohmann::json linescan_report(const std::string &name, const std::string &text,
                               const ballcal::ImageSource *images, const char *options_json)
{
    CalOptions k(options_json, "out, plot, features, distortion, max_rms_px, max_rejected");
    ballcal::CalibOptions o;
    std::string out, plot;
    o.text = text;
    o.images = images;
    k.str("out", out);
    k.str("plot", plot);
    k.choice("features", {"exact", "paper"}, o.features);
    k.choice("distortion", {"none", "radial", "paper"}, o.distortion);
    k.number("max_rms_px", 1e-4, 1e3, o.max_rms_px);
    k.number("max_rejected", 0, 0.5, o.max_rejected_share);
    k.done();
    return ballcal::report_linescan_calibration(ballcal::calibrate_linescan(name, o), out, plot);
}

// A caller's buffer as the core's frame, after the checks every frame from the C API gets: pixels, `bits`
// 8 or 9..16, the size within 8x8..the core's, a stride of at least a row and within the core's 32 bits
// (usage errors; a size out of range names the frame `nm`, as a bad file is named).
bc_frame caller_frame(const void *pixels, uint32_t width, uint32_t height, size_t stride_bytes, int bits,
                      const std::string &nm)
{
    if (!pixels) throw ballcal::UsageError("pixels is NULL");
    if (bits < 8 || bits > 16)
        throw ballcal::UsageError("bits must be 8 (8-bit pixels) or 9..16 (16-bit words), not " +
                                  std::to_string(bits));
    const size_t bpp = bits > 8 ? 2 : 1, row = size_t(width) * bpp;
    if (!width || !height)
        throw std::runtime_error(nm + ": " + std::to_string(width) + "x" + std::to_string(height) +
                                 " is an empty frame");
    if (width < 8 || height < 8 || width > BC_MAX_WIDTH || height > BC_MAX_HEIGHT)
        throw std::runtime_error(nm + ": frame " + std::to_string(width) + "x" + std::to_string(height) +
                                 " is outside 8x8.." + std::to_string(BC_MAX_WIDTH) + "x" +
                                 std::to_string(BC_MAX_HEIGHT));
    if (stride_bytes < row)
        throw ballcal::UsageError("stride_bytes " + std::to_string(stride_bytes) + " is below the row's " +
                                  std::to_string(row) + " bytes (width " + std::to_string(width) + " x " +
                                  std::to_string(bpp) + ")");
    if (stride_bytes > UINT32_MAX) // the core's bc_frame.stride is 32 bits: never truncated
        throw ballcal::UsageError("stride_bytes " + std::to_string(stride_bytes) +
                                  " is above 4294967295, the most the core's 32-bit row stride holds");
    bc_frame f{};
    f.data = pixels;
    f.width = width;
    f.height = height;
    f.stride = uint32_t(stride_bytes);
    f.bits = uint8_t(bits);
    return f;
}

// A caller's frame as an Image, its rows copied, after caller_frame's checks (ballcal_detect's, each
// message naming the image) and no pixel above `bits`.
ballcal::Image image_of(const ballcal_image &in, size_t index)
{
    const std::string what = "images[" + std::to_string(index) + "]" + (in.name ? std::string(" (") + in.name + ")" : "");
    if (!in.name || !*in.name) throw ballcal::UsageError(what + ": name is NULL or empty");
    bc_frame f;
    try {
        f = caller_frame(in.pixels, in.width, in.height, in.stride_bytes, in.bits, what);
    } catch (const ballcal::UsageError &e) {
        throw ballcal::UsageError(what + ": " + e.what());
    }
    const size_t row = size_t(f.width) * (f.bits == 8 ? 1 : 2);
    ballcal::Image img;
    img.width = f.width;
    img.height = f.height;
    img.data.resize(row * f.height);
    for (size_t y = 0; y < f.height; y++)
        std::memcpy(img.data.data() + y * row, static_cast<const uint8_t *>(f.data) + y * size_t(f.stride), row);
    img.bits = f.bits == 8 ? 8 : 16; // the storage, then the bits it holds (no pixel above them)
    ballcal::set_bits(img, f.bits, what, "bits");
    return img;
}

} // namespace

extern "C" {

int ballcal_calibrate_camera(const char *rig_json, const char *options_json, char **result_json, char *err,
                             size_t err_size)
{
    return calibration(result_json, err, err_size, [&] {
        if (!rig_json || !*rig_json) throw ballcal::UsageError("rig_json is NULL or empty");
        return camera_report(rig_json, "", nullptr, options_json);
    });
}

int ballcal_calibrate_wand(const char *wand_json, const char *options_json, char **result_json, char *err,
                           size_t err_size)
{
    return calibration(result_json, err, err_size, [&] {
        if (!wand_json || !*wand_json) throw ballcal::UsageError("wand_json is NULL or empty");
        return wand_report(wand_json, "", nullptr, options_json);
    });
}

int ballcal_calibrate_linescan(const char *frames_json, const char *options_json, char **result_json, char *err,
                               size_t err_size)
{
    return calibration(result_json, err, err_size, [&] {
        if (!frames_json || !*frames_json) throw ballcal::UsageError("frames_json is NULL or empty");
        return linescan_report(frames_json, "", nullptr, options_json);
    });
}

int ballcal_calibrate_in_memory(const char *kind, const char *input_json, const ballcal_image *images,
                                size_t n_images, const char *options_json, char **result_json, char *err,
                                size_t err_size)
{
    return calibration(result_json, err, err_size, [&] {
        const std::string k = kind ? kind : "";
        if (k != "camera" && k != "wand" && k != "linescan")
            throw ballcal::UsageError("kind must be camera, wand or linescan");
        if (!input_json || !*input_json) throw ballcal::UsageError("input_json is NULL or empty");
        if (!images || !n_images) throw ballcal::UsageError("images: none given (NULL or n_images 0)");
        if (n_images > 1000000) throw ballcal::UsageError("images: n_images above 1000000");
        ballcal::ImageSource src;
        for (size_t i = 0; i < n_images; i++) src.add(images[i].name ? images[i].name : "", image_of(images[i], i));
        const char *name = k == "camera" ? "rig" : k == "wand" ? "wand" : "frames";
        return k == "camera" ? camera_report(name, input_json, &src, options_json)
               : k == "wand" ? wand_report(name, input_json, &src, options_json)
                             : linescan_report(name, input_json, &src, options_json);
    });
}

void ballcal_free(void *p)
{
    std::free(p);
}

ballcal_detector *ballcal_detector_new(const char *options_json, char *err, size_t err_size)
{
    std::string msg;
    ballcal::quiet_ceres_logging();
    try {
        auto d = std::make_unique<ballcal_detector>();
        d->det = std::make_unique<ballcal::Detector>(
            ballcal::make_detect_config(settings_from_json(options_json)));
        return d.release();
    } catch (const std::exception &e) {
        msg = e.what();
    }
    if (err && err_size) std::snprintf(err, err_size, "%s", msg.c_str());
    return nullptr;
}

void ballcal_detector_free(ballcal_detector *d)
{
    delete d;
}

int ballcal_detect(ballcal_detector *d, const void *pixels, uint32_t width, uint32_t height,
                   size_t stride_bytes, int bits, const char *name, ballcal_sphere *out, size_t capacity,
                   size_t *count)
{
    return guarded(d, [&] {
        const std::string nm = name ? name : "frame";
        const bc_frame f = caller_frame(pixels, width, height, stride_bytes, bits, nm);
        d->det->check_frame(f, nm); // the camera's size; no pixel above bits
        return finish(d, d->det->measure(f, nm), out, capacity, count);
    });
}

int ballcal_detect_file(ballcal_detector *d, const char *path, ballcal_sphere *out, size_t capacity,
                        size_t *count)
{
    return guarded(d, [&] {
        if (!path) throw ballcal::UsageError("path is NULL");
        d->reader.read(path, d->img);
        d->det->prepare(d->img, path);
        return finish(d, d->det->measure(d->img, path), out, capacity, count);
    });
}

const char *ballcal_last_json(const ballcal_detector *d)
{
    return d ? d->json.c_str() : "";
}

const char *ballcal_last_error(const ballcal_detector *d)
{
    return d ? d->error.c_str() : "no detector";
}

const char *ballcal_version(void)
{
    return BALLCAL_VERSION_STRING;
}

} // extern "C"
