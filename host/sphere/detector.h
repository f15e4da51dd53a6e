// One sphere-detection job, whoever runs it: `sphere detect` on files, its --jobs workers, a live camera,
// libballcal's C API and the Python module all measure a frame through a Detector, so their records are
// the same bytes. The record is the JSON object `sphere detect --json` prints per image (its schema:
// docs/schemas/sphere_detect.schema.json).
#pragma once
#include <array>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ballcal/bc_core.h"
#include "common/camera.h"
#include "common/image_io.h"
#include "sphere/engine.h"
#include "sphere/photometric.h"
#include "sphere/wand.h"

namespace ballcal
{

// How messages name the options: the command line's flags (--radius-mm), or the names of the keys of the
// C API's options JSON and of the Python module's arguments (radius_mm), which are the same.
enum class OptionWords { cli, keys };

// What a detect run is asked for: the options of `sphere detect`, by the same names.
struct DetectSettings {
    std::string camera, params;   // CAM.yaml, PARAMS.json (empty: none)
    std::string correction;       // exact | poly | none; empty: exact with a camera, poly with params only
    std::string engine = "fixed"; // fixed (the board's core) | float (the double reference)
    std::string polarity = "auto";
    // auto: with a camera and exact correction, the spheres the core flags shaded, model_mismatch or
    // imprecise are refined photometrically (without a camera, the core's answer); none: the core's answer;
    // photometric: every sphere refined (needs a camera)
    std::string refine = "auto";
    double radius_mm = 0;  // 0..1e4 mm; > 0: the 3D centre too (exact correction)
    int bits = 0;          // significant bits of 16-bit data, 8..16; 0: from the data
    int min_contrast = -1; // DN at 8-bit scale, 0..255; -1: the params' (default 20)
    std::string wand;      // WAND.json: name the balls of each frame by their radii (needs a camera)
    OptionWords words = OptionWords::cli; // the caller's names for these, in messages
};

// The option `key` (a field of DetectSettings: "radius_mm") as the caller names it: --radius-mm on the
// command line, radius_mm to the C API and Python.
std::string option_name(const DetectSettings &settings, const std::string &key);
// The one check of a numeric setting (radius_mm, bits, min_contrast) against its range, as a double, so a
// caller whose numbers come as doubles (the C API's JSON) refuses 12.7 bits rather than truncating it:
// finite, whole where the setting is, within range. Throws UsageError "NAME: 12.7 is not ...", NAME in
// the caller's words. make_detect_config checks every numeric setting through it.
void check_detect_number(const DetectSettings &settings, const std::string &key, double v);

// The settings resolved once: the parameters in double and in the board's fixed point. Read-only, so
// one config serves every worker thread.
struct DetectConfig {
    DetectSettings settings;
    Params dp;          // as given (camera, poly, limits)
    bc_params bp{};     // what the board would hold
    Params fixed_view;  // from_fixed(bp): the float engine's input, so it sees the board's numbers
    std::string source; // the params file, or "options": named in messages
    std::optional<Wand> wand;
    // Whether a sphere with these flags is refined photometrically (--refine auto: shaded, model_mismatch
    // or imprecise, with a camera and exact correction; photometric: every sphere).
    bool refines(uint32_t flags) const;
    // Whether any sphere can be.
    bool refines_any() const;
};

// Loads the camera and params the settings name and checks that they fit together. Throws UsageError
// (exit 2) for options that contradict each other, std::runtime_error naming a file that is wrong.
std::shared_ptr<const DetectConfig> make_detect_config(const DetectSettings &settings);
// The same with the camera and params already in memory (a library caller's objects).
std::shared_ptr<const DetectConfig> make_detect_config(const DetectSettings &settings, Params dp);

// The outline one sphere was fitted on (the fixed-point core's points, input pixels): for overlays.
struct OutlineTrace {
    std::vector<std::array<float, 2>> used, rejected;
};

// One frame's outcome.
struct FrameReport {
    std::vector<OutlineTrace> outlines; // with set_trace(true): one per sphere
    FrameOut fo;
    std::vector<PhotoFit> photo;    // one per sphere when any was refined (ok = false, why empty: not tried)
    nlohmann::json record;          // the --json object
    std::vector<std::string> notes; // a capacity of the core reached: stderr says it whatever the output
    std::string untrusted;          // why no sphere is trusted (empty when one is): the table's stderr note
};

// A Detector owns a core workspace (about 1 MB): one per thread. measure() is not reentrant.
class Detector
{
  public:
    explicit Detector(std::shared_ptr<const DetectConfig> cfg);
    // Measures `img` (its bits already set: see prepare()); `name` is the record's "image".
    FrameReport measure(const Image &img, const std::string &name);
    // The same on a frame in the caller's memory (engine fixed: no copy, unless a sphere is refined).
    FrameReport measure(const bc_frame &frame, const std::string &name);
    // Applies --bits to a loaded image and checks its size against the camera's; throws
    // std::runtime_error naming `name`.
    void prepare(Image &img, const std::string &name) const;
    // The frame's size against the camera's (when the camera states one).
    void check_size(uint32_t w, uint32_t h, const std::string &name) const;
    // A frame in the caller's memory (the C API, Python) before it is measured: its size against the
    // camera's, and for 16-bit words of fewer than 16 bits, no pixel above them (a file's --bits check;
    // the core would measure such a frame as garbage). Throws std::runtime_error naming `name`.
    void check_frame(const bc_frame &frame, const std::string &name) const;
    const DetectConfig &config() const { return *cfg_; }
    // Also return each sphere's outline points (the core measures every sphere a second time).
    void set_trace(bool on) { trace_ = on; }
    // Leave the record's "spheres" an empty array, for a caller that writes them itself through
    // sphere_fields (the Python module: its dicts straight from the numbers).
    void set_record_spheres(bool on) { record_spheres_ = on; }

  private:
    FrameReport report(const std::string &name, uint32_t w, uint32_t h, uint8_t bits, FrameReport r) const;
    void refine(const Image &img, FrameReport &r);
    static Image image_of(const bc_frame &frame);
    std::shared_ptr<const DetectConfig> cfg_;
    std::vector<OutlineTrace> outlines(const bc_frame &frame, const FrameOut &measured);
    std::unique_ptr<bc_workspace> ws_;
    bool trace_ = false, record_spheres_ = true;
};

// The sphere's --json object (one entry of "spheres").
nlohmann::json sphere_json(const SphereOut &sphere);

// A measured value as the record gives it, to the digits it supports: the core's numbers are Q16 (2^-16 px,
// mm, degrees), so the double nearest the shortest decimal within half a Q16 step, which reads back as the
// same Q16 value (589.3500671386719 becomes 589.35007, printed so); the double reference's values go to the
// same resolution. Every writer of a record (the JSON, Python's dicts and arrays) gives these.
double record_value(double v);
// j.dump() with every number in its shortest round-trip form (Grisu2's longer ones rewritten).
std::string record_dump(const nlohmann::json &j);
// v to 4 significant digits (the covariance's resolution in a record: its values reach 1e-7 px^2).
double value_sig4(double v);


// The fields of that object, in one place, for any writer (the JSON above, the Python module's dicts):
// out.num(key, double), out.integer(key, long long), out.begin(key) ... out.end() around a nested object,
// out.names(key, const std::vector<std::string> &), out.text(key, const char *) and
// out.triple(key, const std::array<double, 3> &).
// Keys come in sorted order, the order `--json` prints them.
template <class Out> void sphere_fields(const SphereOut &sphere, Out &out)
{
    const auto num = [&](const char *k, double v) { out.num(k, record_value(v)); };
    out.integer("arc_coverage_deg", sphere.arc_deg);
    // the centre's covariance (px^2) and its 1 sigma along the worst direction, to 4 significant digits:
    // variances of 1e-7 px^2 are below the Q16 step of record_value
    const auto sig4 = [](double v) { return value_sig4(v); };
    if (sphere.has_cov)
        out.triple("center_cov_px2",
                   std::array<double, 3>{sig4(sphere.center_cov[0]), sig4(sphere.center_cov[1]),
                                         sig4(sphere.center_cov[2])});
    if (sphere.has_3d)
        out.triple("center_mm",
                   std::array<double, 3>{record_value(sphere.center_mm[0]), record_value(sphere.center_mm[1]),
                                         record_value(sphere.center_mm[2])});
    if (sphere.has_cov) out.num("center_sigma_px", sig4(cov_sigma_max(sphere.center_cov)));
    out.integer("contrast", sphere.contrast);
    out.integer("edge_points", sphere.edge_points);
    out.begin("ellipse");
    num("a", sphere.ea);
    num("angle_deg", sphere.eangle);
    num("b", sphere.eb);
    num("cx", sphere.ecx);
    num("cy", sphere.ecy);
    out.end();
    num("fit_rms_px", sphere.fit_rms);
    out.names("flags", flag_names(sphere.flags));
    // which measurement the centre is: the core's outline fit, or the host's photometric refinement
    out.text("path", sphere.path == SpherePath::photometric ? "photometric" : "core");
    // the sphere's own polarity: a frame can hold bright and dark spheres (its "polarity" is its background's
    // opposite; the other one is searched where something stands out of the background on that side)
    out.text("polarity", sphere.polarity == BC_POL_DARK ? "dark" : "bright");
    out.integer("rays", sphere.rays);
    // the centre's pull from shading, 6.5 px per unit of the harmonic (4-9 measured, docs/accuracy.md)
    out.begin("shade");
    num("cos", sphere.shade[0]);
    // the outline at 80 % of the edge's contrast against the one at 20 %: apart when one side is shaded
    // (absent where the outline gave too few pairs of opposite widths to measure it)
    if (sphere.level_noise > 0) {
        out.begin("levels");
        num("cos_px", sphere.level_shift[0]);
        num("sigma_px", sphere.level_noise);
        num("sin_px", sphere.level_shift[1]);
        out.end();
    }
    num("mean", sphere.shade_mean);
    num("shift_px_estimate", kShadePullPx * std::hypot(sphere.shade[0], sphere.shade[1]));
    num("sigma", sphere.shade_noise);
    num("sin", sphere.shade[1]);
    out.end();
    num("u", sphere.u);
    num("u_undistorted", sphere.u_und);
    num("v", sphere.v);
    num("v_undistorted", sphere.v_und);
}

} // namespace ballcal
