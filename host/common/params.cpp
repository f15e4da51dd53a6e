// The board parameter file PARAMS.json (docs/SPEC-flash.md's content as JSON) and its fixed-point form: read,
// written, and converted to and from the parameter block with every field's range checked.
#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "common/camera.h"
#include "common/input.h"

namespace ballcal
{

namespace
{
int32_t q(double v, int frac, const std::string &name, const std::string &field)
{
    if (!std::isfinite(v)) input_error(name, field + " is not a finite number");
    double s = std::ldexp(v, frac);
    if (s >= 2147483647.0 || s <= -2147483647.0)
        input_error(name, field + " = " + std::to_string(v) + " is outside the fixed-point range +-" +
                              std::to_string(std::ldexp(1.0, 31 - frac)));
    return int32_t(std::llround(s));
}
} // namespace

namespace
{
// PARAMS.json's numbers: present, a number, finite; integers whole within [0, 1e6] before any conversion.
double json_num(const nlohmann::json &o, const char *k, const std::string &path, const std::string &name)
{
    if (!o.contains(k)) input_error(name, "missing " + path + k);
    if (!o[k].is_number()) input_error(name, path + k + " must be a number");
    double v = o[k].get<double>();
    if (!std::isfinite(v)) input_error(name, path + k + " is not finite");
    return v;
}
int json_int(const nlohmann::json &o, const char *k, const std::string &path, const std::string &name)
{
    const double v = json_num(o, k, path, name);
    if (v < 0 || v > 1e6 || v != std::floor(v))
        input_error(name, path + k + " must be a whole number in 0..1000000");
    return int(v);
}

// "poly": {principal [u0, v0], a [6], b [6]}
Poly parse_poly_json(const nlohmann::json &o, const std::string &name)
{
    if (!o.is_object()) input_error(name, "poly must be an object");
    check_keys(o, {"principal", "a", "b"}, name, "poly.");
    Poly pl;
    if (!o.contains("principal") || !o["principal"].is_array() || o["principal"].size() != 2)
        input_error(name, "poly.principal must be [u0, v0]");
    for (int k = 0; k < 2; k++) {
        if (!o["principal"][size_t(k)].is_number()) input_error(name, "poly.principal must hold numbers");
    }
    pl.u0 = o["principal"][0].get<double>();
    pl.v0 = o["principal"][1].get<double>();
    for (const char *key : {"a", "b"}) {
        if (!o.contains(key) || !o[key].is_array() || o[key].size() != 6)
            input_error(name, std::string("poly.") + key + " must be an array of 6 numbers");
        for (size_t k = 0; k < 6; k++) {
            if (!o[key][k].is_number()) input_error(name, std::string("poly.") + key + " must hold numbers");
            double v = o[key][k].get<double>();
            if (!std::isfinite(v))
                input_error(name, std::string("poly.") + key + "[" + std::to_string(k) + "] is not finite");
            (key[0] == 'a' ? pl.a : pl.b)[k] = v;
        }
    }
    return pl;
}

// "camera": {fx, fy, cx, cy, width, height, distortion [<= 5]}
Camera parse_camera_json(const nlohmann::json &o, const std::string &name)
{
    if (!o.is_object()) input_error(name, "camera must be an object");
    check_keys(o, {"fx", "fy", "cx", "cy", "width", "height", "distortion"}, name, "camera.");
    Camera c;
    c.fx = json_num(o, "fx", "camera.", name);
    c.fy = json_num(o, "fy", "camera.", name);
    c.cx = json_num(o, "cx", "camera.", name);
    c.cy = json_num(o, "cy", "camera.", name);
    if (o.contains("width")) c.width = json_int(o, "width", "camera.", name);
    if (o.contains("height")) c.height = json_int(o, "height", "camera.", name);
    if (o.contains("distortion")) {
        const auto &d = o["distortion"];
        if (!d.is_array() || d.size() > 5)
            input_error(name, "camera.distortion must be up to 5 numbers (k1 k2 p1 p2 k3)");
        for (size_t k = 0; k < d.size(); k++) {
            if (!d[k].is_number()) input_error(name, "camera.distortion must hold numbers");
            c.dist[k] = d[k].get<double>();
            if (!std::isfinite(c.dist[k])) input_error(name, "camera.distortion has a non-finite value");
        }
    }
    return c;
}

// "detect": {polarity, threshold, min_contrast, min_radius_px, max_radius_px}, into p
void parse_detect_json(const nlohmann::json &o, const std::string &name, Params &params)
{
    if (!o.is_object()) input_error(name, "detect must be an object");
    check_keys(o, {"polarity", "threshold", "min_contrast", "min_radius_px", "max_radius_px"}, name,
               "detect.");
    if (o.contains("polarity")) {
        if (!o["polarity"].is_string()) input_error(name, "detect.polarity must be a string");
        params.polarity = o["polarity"];
    }
    if (o.contains("threshold")) params.threshold = json_int(o, "threshold", "detect.", name);
    if (o.contains("min_contrast")) params.min_contrast = json_int(o, "min_contrast", "detect.", name);
    if (o.contains("min_radius_px")) params.min_radius_px = json_int(o, "min_radius_px", "detect.", name);
    if (o.contains("max_radius_px")) params.max_radius_px = json_int(o, "max_radius_px", "detect.", name);
}
} // namespace

// PARAMS.json (docs/formats.md): every key checked (unknown ones named with the nearest known), every value
// type- and range-checked; the ranges are to_fixed's, run here so that a bad file fails at load.
Params parse_params_json(const std::string &text, const std::string &name)
{
    const nlohmann::json j = parse_json_input(text, name);
    if (!j.is_object()) input_error(name, "top level must be an object");
    Params p;
    if (!j.contains("format") || j["format"] != "ballcal-params")
        input_error(name, "\"format\" must be \"ballcal-params\"");
    check_keys(j, {"format", "version", "correction", "poly", "camera", "sphere_radius_mm", "detect"}, name,
               "");
    p.version = json_int(j, "version", "", name);
    if (p.version != 1)
        input_error(name, "unknown params version " + std::to_string(p.version) + " (this build reads 1)");
    if (j.contains("correction")) {
        if (!j["correction"].is_string()) input_error(name, "correction must be a string");
        p.correction = j["correction"];
        p.correction_stated = true;
        if (p.correction != "none" && p.correction != "poly" && p.correction != "exact")
            input_error(name, "correction must be none, poly or exact");
    }
    if (j.contains("poly") && !j["poly"].is_null()) p.poly = parse_poly_json(j["poly"], name);
    if (j.contains("camera") && !j["camera"].is_null()) p.camera = parse_camera_json(j["camera"], name);
    if (j.contains("sphere_radius_mm")) p.radius_mm = json_num(j, "sphere_radius_mm", "", name);
    if (j.contains("detect")) parse_detect_json(j["detect"], name, p);
    // A file that names no correction gets one rule, whoever reads it (sphere detect, board flash, Python):
    // poly with a poly block, else exact with a camera, else none.
    if (!p.correction_stated) {
        p.correction = p.poly ? "poly" : p.camera ? "exact" : "none";
        p.correction_stated = true;
    }
    (void)to_fixed(p, name);
    return p;
}

Params load_params_json(const std::string &path)
{
    return parse_params_json(read_input_file(path), path);
}

nlohmann::json params_to_json(const Params &params)
{
    nlohmann::json j;
    j["format"] = "ballcal-params";
    j["version"] = params.version;
    j["correction"] = params.correction;
    if (params.poly) {
        j["poly"] = {
            {"principal", {params.poly->u0, params.poly->v0}}, {"a", params.poly->a}, {"b", params.poly->b}};
    }
    if (params.camera) {
        const Camera &c = *params.camera;
        j["camera"] = {{"fx", c.fx},       {"fy", c.fy},         {"cx", c.cx},          {"cy", c.cy},
                       {"width", c.width}, {"height", c.height}, {"distortion", c.dist}};
    }
    j["sphere_radius_mm"] = params.radius_mm;
    j["detect"] = {{"polarity", params.polarity},
                   {"threshold", params.threshold},
                   {"min_contrast", params.min_contrast},
                   {"min_radius_px", params.min_radius_px},
                   {"max_radius_px", params.max_radius_px}};
    return j;
}

bc_camera camera_to_fixed(const Camera &cam)
{
    bc_camera b{};
    const std::string n = "camera";
    b.fx = q(cam.fx, 16, n, "fx");
    b.fy = q(cam.fy, 16, n, "fy");
    b.cx = q(cam.cx, 16, n, "cx");
    b.cy = q(cam.cy, 16, n, "cy");
    for (size_t i = 0; i < 5; i++) b.dist[i] = q(cam.dist[i], 28, n, "distortion[" + std::to_string(i) + "]");
    return b;
}

// Poly coefficients are stored for offsets in units of 1024 px (bc_poly):
// a'[0..2] = a * 1024^2, a'[3..4] = a * 1024, a'[5] = a, all in Q16 px.
static const double kPolyScale[6] = {1048576.0, 1048576.0, 1048576.0, 1024.0, 1024.0, 1.0};

bc_params to_fixed(const Params &params, const std::string &name)
{
    bc_params b;
    bc_params_default(&b);
    if (params.polarity == "auto")
        b.det.polarity = BC_POL_AUTO;
    else if (params.polarity == "bright")
        b.det.polarity = BC_POL_BRIGHT;
    else if (params.polarity == "dark")
        b.det.polarity = BC_POL_DARK;
    else
        input_error(name, "detect.polarity must be auto, bright or dark");
    if (params.threshold < 0 || params.threshold > 65535)
        input_error(name, "detect.threshold outside 0..65535");
    if (params.min_contrast < 0 || params.min_contrast > 255)
        input_error(name, "detect.min_contrast outside 0..255");
    if (params.min_radius_px < int(BC_MIN_RADIUS_PX) || params.max_radius_px > int(BC_MAX_RADIUS_PX) ||
        params.min_radius_px > params.max_radius_px)
        input_error(name, "detect radii must satisfy " + std::to_string(BC_MIN_RADIUS_PX) +
                              " <= min_radius_px <= max_radius_px <= " + std::to_string(BC_MAX_RADIUS_PX));
    b.det.threshold = uint16_t(params.threshold);
    b.det.min_contrast = uint16_t(params.min_contrast);
    b.det.min_radius_px = uint16_t(params.min_radius_px);
    b.det.max_radius_px = uint16_t(params.max_radius_px);
    if (params.correction == "none")
        b.correction = BC_CORR_NONE;
    else if (params.correction == "poly")
        b.correction = BC_CORR_POLY;
    else if (params.correction == "exact")
        b.correction = BC_CORR_EXACT;
    else
        input_error(name, "correction must be none, poly or exact");
    if (params.camera) {
        if (params.camera->fx < 16 || params.camera->fy < 16 || params.camera->fx > 32767 ||
            params.camera->fy > 32767)
            input_error(name, "camera focal length outside 16..32767 px");
        for (size_t i = 0; i < 5; i++)
            if (!(std::fabs(params.camera->dist[i]) < 8))
                input_error(name, "camera.distortion[" + std::to_string(i) + "] outside +-8");
        b.cam = camera_to_fixed(*params.camera);
        b.has_camera = 1;
    }
    if (params.poly) {
        b.poly.u0 = q(params.poly->u0, 16, name, "poly.principal[0]");
        b.poly.v0 = q(params.poly->v0, 16, name, "poly.principal[1]");
        for (size_t i = 0; i < 6; i++) {
            b.poly.a[i] = q(params.poly->a[i] * kPolyScale[i], 16, name, "poly.a[" + std::to_string(i) + "]");
            b.poly.b[i] = q(params.poly->b[i] * kPolyScale[i], 16, name, "poly.b[" + std::to_string(i) + "]");
        }
        b.has_poly = 1;
    }
    if (!(params.radius_mm >= 0) || params.radius_mm > 30000)
        input_error(name, "sphere_radius_mm outside 0..30000");
    b.radius_mm = q(params.radius_mm, 16, name, "sphere_radius_mm");
    if (b.correction == BC_CORR_POLY && !b.has_poly)
        input_error(name, "correction is poly but there is no poly block");
    if (b.correction == BC_CORR_EXACT && !b.has_camera)
        input_error(name, "correction is exact but there is no camera");
    int err = bc_params_check(&b);
    if (err) input_error(name, std::string("parameters rejected by the core: ") + bc_strerror(err));
    return b;
}

Params from_fixed(const bc_params &b)
{
    Params p;
    p.polarity = b.det.polarity == BC_POL_BRIGHT ? "bright" : b.det.polarity == BC_POL_DARK ? "dark" : "auto";
    p.threshold = b.det.threshold;
    p.min_contrast = b.det.min_contrast;
    p.min_radius_px = b.det.min_radius_px;
    p.max_radius_px = b.det.max_radius_px;
    p.correction = b.correction == BC_CORR_POLY ? "poly" : b.correction == BC_CORR_EXACT ? "exact" : "none";
    if (b.has_camera) {
        Camera c;
        c.fx = std::ldexp(double(b.cam.fx), -16);
        c.fy = std::ldexp(double(b.cam.fy), -16);
        c.cx = std::ldexp(double(b.cam.cx), -16);
        c.cy = std::ldexp(double(b.cam.cy), -16);
        for (size_t i = 0; i < 5; i++) c.dist[i] = std::ldexp(double(b.cam.dist[i]), -28);
        p.camera = c;
    }
    if (b.has_poly) {
        Poly pl;
        pl.u0 = std::ldexp(double(b.poly.u0), -16);
        pl.v0 = std::ldexp(double(b.poly.v0), -16);
        for (size_t i = 0; i < 6; i++) {
            pl.a[i] = std::ldexp(double(b.poly.a[i]), -16) / kPolyScale[i];
            pl.b[i] = std::ldexp(double(b.poly.b[i]), -16) / kPolyScale[i];
        }
        p.poly = pl;
    }
    p.radius_mm = std::ldexp(double(b.radius_mm), -16);
    return p;
}

} // namespace ballcal
