#include "sphere/detector.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <stdexcept>

#include "common/exit_codes.h"
#include "common/input.h"
#include "common/printable.h"

namespace ballcal
{

using nlohmann::json;

namespace
{
// sphere_fields into nlohmann JSON, key by key (its initializer lists copy every element).
struct JsonOut {
    std::vector<json *> at;
    json &top() { return *at.back(); }
    void num(const char *k, double v) { top()[k] = v; }
    void integer(const char *k, long long v) { top()[k] = v; }
    void begin(const char *k) { at.push_back(&(top()[k] = json(json::value_t::object))); }
    void end() { at.pop_back(); }
    void names(const char *k, const std::vector<std::string> &v) { top()[k] = v; }
    void text(const char *k, const char *v) { top()[k] = v; }
    void triple(const char *k, const std::array<double, 3> &v) { top()[k] = v; }
};

// A fixed threshold the frame's pixels cannot exceed finds nothing, or everything: refused by name rather
// than measured into an empty record.
void check_threshold(const DetectConfig &config, uint8_t bits, const std::string &name)
{
    const uint32_t t = config.bp.det.threshold, full = (1u << (bits < 8 ? 8 : bits)) - 1u;
    if (t == 0 || t < full) return;
    input_error(
        name, "detect.threshold " + std::to_string(t) + " (" + printable(config.source) +
                  ") is not below the full scale of the frame's " + std::to_string(bits) + "-bit pixels (" +
                  std::to_string(full) + "): no pixel can be above it. A threshold is 1.." +
                  std::to_string(full - 1) + " DN at the frame's depth, or 0 for automatic" +
                  (bits > 8 ? "; 16-bit data has the depth of its largest pixel unless --bits sets it" : ""));
}
} // namespace

// nlohmann's dump formats doubles with Grisu2, which round-trips but is not always the shortest form
// (597.65231 came out as 597.6523100000001): every number of 7 or more decimals is written again as the
// shortest decimal that reads back as the same double (std::to_chars), so a record's numbers keep the
// digits record_value gave them.
std::string record_dump(const json &j)
{
    std::string s = j.dump(), out;
    out.reserve(s.size());
    bool in_str = false;
    for (size_t i = 0; i < s.size(); i++) {
        const char c = s[i];
        if (in_str) {
            out += c;
            if (c == '\\' && i + 1 < s.size())
                out += s[++i];
            else if (c == '"')
                in_str = false;
            continue;
        }
        if (c == '"') {
            in_str = true;
            out += c;
            continue;
        }
        if (c == '-' || (c >= '0' && c <= '9')) {
            size_t e = i;
            while (e < s.size() && std::strchr("0123456789.eE+-", s[e])) e++;
            const size_t dot = s.find('.', i);
            if (dot < e && e - dot > 7) {
                double d = 0;
                char buf[40];
                const auto pr = std::from_chars(s.data() + i, s.data() + e, d);
                const auto wr = std::to_chars(buf, buf + sizeof buf, d);
                if (pr.ec == std::errc() && wr.ec == std::errc() && size_t(wr.ptr - buf) < e - i) {
                    out.append(buf, wr.ptr);
                    i = e - 1;
                    continue;
                }
            }
            out.append(s, i, e - i);
            i = e - 1;
            continue;
        }
        out += c;
    }
    return out;
}

double value_sig4(double v)
{
    if (!std::isfinite(v) || v == 0) return v;
    char buf[64];
    double d = v;
    const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::scientific, 3);
    if (r.ec != std::errc() || std::from_chars(buf, r.ptr, d).ec != std::errc()) return v;
    return d;
}

double record_value(double v)
{
    if (!std::isfinite(v) || std::fabs(v) > 1e12) return v;
    constexpr double half_step = 1.0 / 131072; // 2^-17: half the core's Q16 resolution
    char buf[64];
    for (int decimals = 0; decimals <= 6; decimals++) {
        const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed, decimals);
        double d = 0;
        if (r.ec != std::errc() || std::from_chars(buf, r.ptr, d).ec != std::errc()) break;
        if (std::fabs(d - v) < half_step) return d;
    }
    return v;
}

bool DetectConfig::refines(uint32_t flags) const
{
    if (!refines_any()) return false;
    return settings.refine == "photometric" ||
           (flags & (BC_FLAG_SHADED | BC_FLAG_MODEL_MISMATCH | BC_FLAG_IMPRECISE));
}

bool DetectConfig::refines_any() const
{
    return settings.refine != "none" && dp.camera && dp.correction == "exact";
}

json sphere_json(const SphereOut &sphere)
{
    json j(json::value_t::object);
    JsonOut out{{&j}};
    sphere_fields(sphere, out);
    return j;
}

namespace
{

// Why a frame gave no blobs at all: nothing stands out of its noise, or its two grey classes are closer than
// the min_contrast asked for.
std::string frame_flat_reason(uint8_t bits, const bc_params &bp, double noise_dn)
{
    char nz[32];
    std::snprintf(nz, sizeof nz, "%.2f", noise_dn);
    if (!bp.det.min_contrast)
        return "nothing in the frame stands " + std::to_string(BC_NOISE_K) +
               " sigma out of its background (noise sigma " + nz + " DN at 8-bit scale; the data is " +
               std::to_string(bits) + "-bit: set --bits if that is wrong)";
    return "the frame's dark and bright classes differ by less than min_contrast " +
           std::to_string(bp.det.min_contrast) + " DN at 8-bit scale (the data is " + std::to_string(bits) +
           "-bit; set --bits or --min-contrast if that is wrong)";
}

// A number for a message as it was given: 12.7, -5, 1e+12, nan.
std::string given(double v)
{
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.15g", v);
    return buf;
}

// The one validation of the settings, whoever made them (the CLI, the C API, Python): every message names
// the option as the caller does (option_name) and what it must be.
void check_settings(const DetectSettings &o, const Params &dp)
{
    auto N = [&](const char *key) { return option_name(o, key); };
    auto one_of = [&](const char *key, const std::string &v, const std::vector<std::string> &allowed) {
        if (std::find(allowed.begin(), allowed.end(), v) != allowed.end()) return;
        std::string list;
        for (size_t i = 0; i < allowed.size(); i++)
            list += (i ? i + 1 == allowed.size() ? " or " : ", " : "") + allowed[i];
        throw UsageError(N(key) + " must be " + list + ", not '" + v + "'");
    };
    one_of("engine", o.engine, {"fixed", "float"});
    one_of("refine", o.refine, {"auto", "none", "photometric"});
    one_of("correction", dp.correction, {"exact", "poly", "none"});
    one_of("polarity", dp.polarity, {"auto", "bright", "dark"});
    check_detect_number(o, "radius_mm", o.radius_mm);
    check_detect_number(o, "bits", o.bits);
    check_detect_number(o, "min_contrast", o.min_contrast);
    // (a params file that names a correction its contents cannot apply is refused by its reader)
    const std::string corr = N("correction") + " " + dp.correction;
    const std::string camera = N("camera") + " CAM.yaml";
    if (dp.correction == "exact" && !dp.camera)
        throw UsageError(corr + " needs a camera (" + camera + " or a camera in " + N("params") + ")");
    if (o.refine == "photometric" && (dp.correction != "exact" || !dp.camera))
        throw UsageError(N("refine") + " photometric needs " + camera + " and exact correction");
    if (dp.correction == "poly" && !dp.poly)
        throw UsageError(corr + " needs " + N("params") + " with a poly block");
    // the 3D centre comes from the cone fit: a radius without it would be silently ignored
    if (!o.wand.empty() && (dp.correction != "exact" || !dp.camera))
        throw UsageError(N("wand") + " names the balls by their 3D centres: it needs " + camera +
                         " and exact correction");
    if (!o.wand.empty() && o.radius_mm > 0)
        throw UsageError(N("wand") + " gives each ball its own radius from WAND.json: leave out " +
                         N("radius_mm"));
    // the cause named: the correction in force (from an option or a params file), not a camera that is given
    if (o.radius_mm > 0 && dp.correction != "exact")
        throw UsageError(N("radius_mm") +
                         " gives the 3D centre of the exact correction, and the correction is " +
                         dp.correction +
                         (!o.correction.empty()  ? " (" + N("correction") + ")"
                          : dp.correction_stated ? " (the one " + N("params") + " names)"
                                                 : "") +
                         (dp.camera ? ": give " + N("correction") + " exact"
                                    : ": it needs " + camera + " (and " + N("correction") +
                                          " exact, the default with a camera)"));
}

} // namespace

std::string option_name(const DetectSettings &settings, const std::string &key)
{
    if (settings.words == OptionWords::keys) return key;
    std::string flag = "--" + key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    return flag;
}

void check_detect_number(const DetectSettings &settings, const std::string &key, double v)
{
    const std::string n = option_name(settings, key);
    if (!std::isfinite(v)) throw UsageError(n + ": " + given(v) + " is not a finite number");
    const bool whole = v == std::floor(v);
    if (key == "radius_mm") {
        if (v < 0 || v > 1e4)
            throw UsageError(n + ": " + given(v) + " is outside [0, 10000] mm (0: no 3D centre)");
    } else if (key == "bits") {
        if (!whole || (v != 0 && (v < 8 || v > 16)))
            throw UsageError(n + ": " + given(v) + " is not a whole number in [8, 16] (0: from the data)");
    } else if (key == "min_contrast") {
        if (!whole || (v != -1 && (v < 0 || v > 255)))
            throw UsageError(n + ": " + given(v) + " is not a whole number in [0, 255] DN at 8-bit scale" +
                             (settings.words == OptionWords::keys ? " (-1: the params')" : ""));
    } else
        throw std::logic_error("check_detect_number: no setting '" + key + "'");
}

std::shared_ptr<const DetectConfig> make_detect_config(const DetectSettings &o, Params dp)
{
    const bool has_camera = !o.camera.empty() || dp.camera.has_value();
    if (o.radius_mm > 0) dp.radius_mm = o.radius_mm;
    if (o.polarity != "auto") dp.polarity = o.polarity;
    if (o.min_contrast >= 0) dp.min_contrast = o.min_contrast;
    // The correction: the option when given; else the one the params file names (what a board flashed
    // with that file applies, whatever else is given); else poly when the params have a poly block and
    // no camera is given, exact with a camera, none without either.
    if (!o.correction.empty())
        dp.correction = o.correction;
    else if (!dp.correction_stated)
        dp.correction = !o.camera.empty() || !dp.poly ? (has_camera ? "exact" : "none") : "poly";
    check_settings(o, dp);
    auto c = std::make_shared<DetectConfig>();
    if (!o.wand.empty()) {
        c->wand = load_wand(o.wand);
        dp.radius_mm = 1; // centres for a unit radius: a ball of radius R is R times as far (match_wand)
    }
    c->settings = o;
    c->source = o.params.empty() ? "options" : o.params;
    c->bp = to_fixed(dp, c->source);
    c->fixed_view = from_fixed(c->bp);
    c->dp = std::move(dp);
    return c;
}

std::shared_ptr<const DetectConfig> make_detect_config(const DetectSettings &o)
{
    Params dp;
    if (!o.params.empty()) dp = load_params_json(o.params);
    if (!o.camera.empty()) dp.camera = load_camera_yaml(o.camera);
    return make_detect_config(o, std::move(dp));
}

Detector::Detector(std::shared_ptr<const DetectConfig> cfg)
    : cfg_(std::move(cfg)), ws_(std::make_unique<bc_workspace>())
{
}

void Detector::prepare(Image &img, const std::string &name) const
{
    if (cfg_->settings.bits) set_bits(img, cfg_->settings.bits, name, option_name(cfg_->settings, "bits"));
    check_size(img.width, img.height, name);
}

void Detector::check_size(uint32_t w, uint32_t h, const std::string &name) const
{
    const auto &cam = cfg_->dp.camera;
    if (cam && cam->width && cam->height && (uint32_t(cam->width) != w || uint32_t(cam->height) != h))
        input_error(name,
                    "image is " + std::to_string(w) + "x" + std::to_string(h) + " but the camera (" +
                        printable(cfg_->settings.camera.empty() ? cfg_->source : cfg_->settings.camera) +
                        ") is " + std::to_string(cam->width) + "x" + std::to_string(cam->height));
}

void Detector::check_frame(const bc_frame &frame, const std::string &name) const
{
    check_size(frame.width, frame.height, name);
    if (frame.bits <= 8 || frame.bits >= 16) return;
    const auto *base = static_cast<const uint8_t *>(frame.data);
    for (uint32_t y = 0; y < frame.height; y++) {
        const uint8_t *row = base + size_t(y) * frame.stride;
        for (uint32_t x = 0; x < frame.width; x++) {
            uint16_t v;
            std::memcpy(&v, row + 2 * size_t(x), 2); // rows an odd number of bytes apart too
            if (v >> frame.bits)
                throw std::runtime_error(name + ": pixel (" + std::to_string(x) + ", " + std::to_string(y) +
                                         ") is " + std::to_string(v) + ", above bits " +
                                         std::to_string(frame.bits) + " (max " +
                                         std::to_string((1u << frame.bits) - 1u) + ")");
        }
    }
}

// A centre the host keeps on the core's outline fit (not refined, or its refinement refused) whose 1 sigma
// is above the core's promise (imprecise): a small, dim or blurred sphere, whose shading test is as blunt
// as its outline (836821 on the randomized bench: 5 px spheres under a lamp, pulled 0.33-0.39 px, 7 of
// their outline 1 sigma). Its 1 sigma is stated with the pull of a shading the test could not see, 6.5 px
// per unit of the harmonic (docs/accuracy.md) times the harmonic's 1 sigma, and the host stands within 5
// of that, when it is within the bound of a refined centre's (max_trusted_sigma_px: 0.1 px and 1 % of the
// radius; 935946's 6.5 px sphere at a contrast of 6 noise, 0.92 px off at 0.19, stays imprecise). --refine
// none gives the core's answer, its flag and its 1 sigma.
// A refinement refused after its fit was made still measured where the pixels put the centre: moved more
// than this many of the kept centre's 1 sigma (a lit fit's move is the shading's pull, which that 1 sigma
// holds), the two disagree and the outline's centre is not trusted (a tilted rod's end, a disc, fitted
// 0.45-0.51 px away at a 1 sigma of 0.055-0.06 px). An unlit fit is a flat disc, as the outline is: it
// disagrees beyond this many of the two centres' combined 1 sigma (the kept centre's, and the fit's own with
// its model's share): a backlit 35 px sphere in a vignetted corner, its unlit fit 0.071 px away at 0.012,
// the outline 0.0015 px off at 0.022, is trusted. (Combined for lit fits too, the rod's end of stress seed
// 407813 was trusted: 0 trusted false positives on the bench became 1.)
constexpr double kDisagreeSigma = 3;

static void state_unrefined(const DetectConfig &config, FrameReport &r)
{
    if (config.settings.refine == "none") return;
    for (size_t k = 0; k < r.fo.spheres.size(); k++) {
        SphereOut &s = r.fo.spheres[k];
        if (!(s.flags & BC_FLAG_IMPRECISE) || s.path != SpherePath::core || !s.has_cov) continue;
        const double pull = kShadePullPx * s.shade_noise;
        s.center_cov[0] += pull * pull;
        s.center_cov[2] += pull * pull;
        const double sigma = cov_sigma_max(s.center_cov);
        const PhotoFit *fit = k < r.photo.size() && r.photo[k].ok ? &r.photo[k] : nullptr;
        const double both = fit && fit->unlit
                                ? std::hypot(sigma, std::hypot(fit->center_sigma_px, fit->model_sigma_px))
                                : sigma;
        if (fit && fit->shift_px > kDisagreeSigma * both) {
            char buf[160];
            std::snprintf(buf, sizeof buf,
                          "; its fit moved the centre %.3f px, %.1f times the kept centre's%s 1 sigma",
                          fit->shift_px, fit->shift_px / both, fit->unlit ? " and its own combined" : "");
            s.photo_why += buf;
            continue;
        }
        if (sigma <= max_trusted_sigma_px(s.eb)) s.flags &= ~uint32_t(BC_FLAG_IMPRECISE);
    }
}

FrameReport Detector::measure(const Image &img, const std::string &name)
{
    const DetectConfig &c = *cfg_;
    check_threshold(c, img.bits, name);
    FrameReport r;
    r.fo = c.settings.engine == "float" ? detect_float(img, c.bp, c.fixed_view, *ws_)
                                        : detect_fixed(img, c.bp, *ws_);
    refine(img, r);
    state_unrefined(c, r);
    if (trace_) r.outlines = outlines(img.frame(), r.fo);
    return report(name, img.width, img.height, img.bits, std::move(r));
}

void Detector::refine(const Image &img, FrameReport &r)
{
    const DetectConfig &c = *cfg_;
    bool any = false;
    for (const auto &s : r.fo.spheres) any = any || c.refines(s.flags);
    if (!any) return;
    r.photo.assign(r.fo.spheres.size(), PhotoFit{});
    for (size_t k = 0; k < r.fo.spheres.size(); k++) {
        SphereOut &s = r.fo.spheres[k];
        if (!c.refines(s.flags)) continue;
        r.photo[k] = refine_photometric(img, *c.dp.camera, s, *ws_);
        apply_photometric(r.photo[k], *c.dp.camera, c.dp.radius_mm, s);
    }
}

std::vector<OutlineTrace> Detector::outlines(const bc_frame &frame, const FrameOut &measured)
{
    // Sphere i is bc_measure_sphere of found[i], measured in order from disc_tries = 0 (bc_core.h):
    // measured again with the trace on, each leaves its outline in ws->pts.
    std::vector<OutlineTrace> out;
    bc_workspace &ws = *ws_;
    ws.trace = 1;
    ws.disc_tries = 0;
    for (uint32_t i = 0; i < ws.nfound && i < measured.spheres.size(); i++) {
        bc_sphere s;
        const int err = bc_measure_sphere(&frame, &cfg_->bp, &ws, &ws.found[i], &s);
        if (err) throw std::runtime_error(std::string("core: ") + bc_strerror(err));
        OutlineTrace t;
        for (uint32_t k = 0; k < ws.trace_n && k < BC_MAX_EDGE_POINTS; k++) {
            const std::array<float, 2> pt = {float(std::ldexp(double(ws.pts[k].x), -16)),
                                             float(std::ldexp(double(ws.pts[k].y), -16))};
            (ws.pts[k].inlier ? t.used : t.rejected).push_back(pt);
        }
        out.push_back(std::move(t));
    }
    ws.trace = 0;
    return out;
}

FrameReport Detector::measure(const bc_frame &frame, const std::string &name)
{
    const DetectConfig &c = *cfg_;
    check_threshold(c, frame.bits, name);
    if (c.settings.engine == "fixed") {
        FrameReport r;
        r.fo = detect_fixed(frame, c.bp, *ws_);
        bool any = false;
        for (const auto &s : r.fo.spheres) any = any || c.refines(s.flags);
        if (any) refine(image_of(frame), r); // the refinement reads an Image: copied only then
        state_unrefined(c, r);
        if (trace_) r.outlines = outlines(frame, r.fo);
        return report(name, frame.width, frame.height, frame.bits, std::move(r));
    }
    return measure(image_of(frame), name);
}

Image Detector::image_of(const bc_frame &frame)
{
    Image img;
    img.width = frame.width;
    img.height = frame.height;
    img.bits = frame.bits;
    const size_t bpp = frame.bits > 8 ? 2 : 1, row = size_t(frame.width) * bpp;
    img.data.resize(row * frame.height);
    const auto *src = static_cast<const uint8_t *>(frame.data);
    for (uint32_t y = 0; y < frame.height; y++)
        std::memcpy(&img.data[y * row], src + size_t(y) * frame.stride, row);
    return img;
}

FrameReport Detector::report(const std::string &name, uint32_t w, uint32_t h, uint8_t bits,
                             FrameReport r) const
{
    const DetectConfig &c = *cfg_;
    const bc_params &bp = c.bp;
    json wj;
    if (c.wand) {
        // each sphere that is a ball gets that ball's radius; the others no 3D centre
        const WandMatch m = match_wand(*c.wand, r.fo.spheres);
        std::vector<double> scale(r.fo.spheres.size(), 0);
        wj = {{"found", m.found},
              {"ambiguous", m.ambiguous},
              {"candidates", m.candidates},
              {"balls", json::array()}};
        if (m.found) {
            for (size_t b = 0; b < m.sphere.size(); b++) {
                scale[size_t(m.sphere[b])] = c.wand->balls[b].radius_mm;
                wj["balls"].push_back({{"name", c.wand->balls[b].name},
                                       {"sphere", m.sphere[b]},
                                       {"radius_mm", c.wand->balls[b].radius_mm}});
            }
            json len = json::array(), err = json::array();
            for (size_t l = 0; l < m.length_mm.size(); l++) {
                len.push_back(record_value(m.length_mm[l]));
                err.push_back(record_value(m.length_mm[l] - c.wand->lengths[l].mm));
            }
            wj["lengths_mm"] = std::move(len);
            wj["length_errors_mm"] = std::move(err);
            wj["rms_error_mm"] = record_value(m.rms_error_mm);
            wj["second_rms_error_mm"] = record_value(m.second_rms_error_mm);
        }
        for (size_t k = 0; k < r.fo.spheres.size(); k++) {
            SphereOut &s = r.fo.spheres[k];
            for (auto &v : s.center_mm) v *= scale[k];
            s.has_3d = s.has_3d && scale[k] > 0;
        }
    }
    const FrameOut &fo = r.fo;
    // a JSON string is UTF-8: a name that is not (a Latin-1 file name) is given escaped, \xHH
    json j = {{"image", valid_utf8(name) ? name : printable(name)},
              {"width", w},
              {"height", h},
              {"engine", c.settings.engine},
              {"correction", c.dp.correction},
              {"threshold", fo.threshold},
              {"noise_dn", record_value(fo.noise_dn)},
              {"polarity", fo.polarity == BC_POL_DARK ? "dark" : "bright"}};
    j["spheres"] = json::array();
    j["rejected"] = json::array();
    size_t trusted = 0;
    for (size_t k = 0; k < fo.spheres.size(); k++) {
        if (record_spheres_) {
            json &sj = j["spheres"].emplace_back(sphere_json(fo.spheres[k]));
            // a refinement tried on this sphere: its fit, or why there is none
            if (k < r.photo.size() && (r.photo[k].ok || !r.photo[k].why.empty()))
                sj["photometric"] = photometric_json(r.photo[k]);
            if (!fo.spheres[k].photo_why.empty()) sj["photometric"]["why"] = fo.spheres[k].photo_why;
        }
        if (fo.spheres[k].flags & ~BC_FLAGS_INFO) {
            std::vector<std::string> why =
                flag_reasons(fo.spheres[k], fo.min_contrast, c.settings.engine == "fixed" ? &bp : nullptr);
            if (!fo.spheres[k].photo_why.empty()) why.push_back(fo.spheres[k].photo_why);
            j["rejected"].push_back({{"sphere", k},
                                     {"u", record_value(fo.spheres[k].u)},
                                     {"v", record_value(fo.spheres[k].v)},
                                     {"reasons", why}});
        } else
            trusted++;
    }
    if (fo.too_small)
        j["rejected"].push_back(
            {{"blobs", fo.too_small},
             {"reasons", {"smaller than min_radius_px " + std::to_string(bp.det.min_radius_px)}}});
    if (fo.too_large)
        j["rejected"].push_back(
            {{"blobs", fo.too_large},
             {"reasons", {"larger than max_radius_px " + std::to_string(bp.det.max_radius_px)}}});
    if (fo.dropped)
        j["rejected"].push_back(
            {{"blobs", fo.dropped},
             {"reasons", {"beyond the " + std::to_string(BC_MAX_SPHERES) + " spheres a frame reports"}}});
    if (fo.flat)
        j["rejected"].push_back({{"frame", true}, {"reasons", {frame_flat_reason(bits, bp, fo.noise_dn)}}});
    // an empty result is never left unexplained: with nothing else to say, the frame held no blob
    if (fo.spheres.empty() && j["rejected"].empty())
        j["rejected"].push_back(
            {{"frame", true},
             {"reasons",
              {bp.det.threshold
                   ? "no blob: no region of the frame crosses the manual detect.threshold " +
                         std::to_string(bp.det.threshold) + " DN (" + printable(c.source) +
                         ") with the expected polarity; 0 lets each frame choose its own"
                   : std::string("no blob of the expected polarity above the frame's threshold ") +
                         std::to_string(fo.threshold) + " DN"}}});
    j["bits"] = bits;
    if (c.wand) j["wand"] = std::move(wj);
    r.record = std::move(j);
    const std::string shown = printable(name); // the notes are printed as text

    // A capacity of the core reached is never silent, nor is a frame without a trusted sphere.
    if (fo.dropped)
        r.notes.push_back(shown + ": " + std::to_string(fo.dropped) + " more spheres were found than the " +
                          std::to_string(BC_MAX_SPHERES) +
                          " a frame reports (BC_MAX_SPHERES); they are not measured: crop the frame or split "
                          "the scene");
    if (fo.label_overflow)
        r.notes.push_back(shown +
                          ": the frame has more blobs than the core's label table holds; some were not "
                          "searched (a noisy or textured background: raise detect.threshold)");
    if (!trusted) {
        std::string why;
        if (fo.flat) why = frame_flat_reason(bits, bp, fo.noise_dn);
        std::map<std::string, int> n;
        for (const auto &s : fo.spheres)
            for (const auto &f : flag_names(s.flags & ~BC_FLAGS_INFO)) n[f]++;
        for (const auto &kv : n)
            why += (why.empty() ? "" : ", ") + std::to_string(kv.second) + " " + kv.first;
        if (fo.too_small)
            why += (why.empty() ? "" : ", ") + std::to_string(fo.too_small) + " blobs below min_radius_px";
        if (fo.too_large)
            why += (why.empty() ? "" : ", ") + std::to_string(fo.too_large) + " blobs above max_radius_px";
        if (why.empty())
            why = bp.det.threshold ? "no region crosses the manual detect.threshold " +
                                         std::to_string(bp.det.threshold) + " DN"
                                   : "no blob of the expected polarity";
        r.untrusted =
            shown + ": no trusted sphere (" + std::to_string(fo.spheres.size()) + " candidates: " + why + ")";
    }
    return r;
}

} // namespace ballcal
