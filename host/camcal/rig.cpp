// RIG.json and its positions CSVs, the outline points of each camera's frames, and the score of a
// calibration against rig-simulate's truth.
#include "camcal/camcal.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "common/image_io.h"
#include "common/input.h"
#include "common/stats.h"
#include "sphere/engine.h"

namespace ballcal
{

using nlohmann::json;

// ---- inputs ------------------------------------------------------------------------------

void Coverage::add(double u, double v, double dist, int w, int h)
{
    if (n_.empty()) {
        s2_.assign(size_t(nx * ny), 0);
        n_.assign(size_t(nx * ny), 0);
    }
    const int gx = std::clamp(int(u * nx / w), 0, nx - 1), gy = std::clamp(int(v * ny / h), 0, ny - 1);
    s2_[size_t(gy * nx + gx)] += dist * dist;
    n_[size_t(gy * nx + gx)]++;
}

std::string Coverage::finish(const std::string &what, const std::string &advice)
{
    if (n_.empty()) n_.assign(size_t(nx * ny), 0), s2_.assign(size_t(nx * ny), 0);
    rms.clear();
    empty_cells = 0;
    for (size_t g = 0; g < n_.size(); g++) {
        rms.push_back(n_[g] ? std::sqrt(s2_[g] / n_[g]) : NAN);
        empty_cells += n_[g] == 0;
    }
    if (!empty_cells) return warning = "";
    return warning = "no " + what + " was seen in " + std::to_string(empty_cells) + " of " +
                     std::to_string(nx * ny) + " cells of a " + std::to_string(nx) + " x " +
                     std::to_string(ny) + " grid over the image: the lens model is extrapolated there; " +
                     advice;
}

bool outline_usable(const SphereOut &sphere)
{
    return !(sphere.flags & (BC_FLAG_NO_CENTER | BC_FLAG_TRUNCATED | BC_FLAG_POOR_FIT | BC_FLAG_FEW_POINTS));
}

namespace
{
// One image is one observation: the same image twice (normalised paths) would shrink every 1 sigma.
// Returns the line (or row) that listed it first, or 0 when it is new.
int listed_before(std::map<std::string, int> &listed, const std::string &image, int here)
{
    const auto [it, fresh] = listed.emplace(std::filesystem::path(image).lexically_normal().string(), here);
    return fresh ? 0 : it->second;
}
std::string twice(const std::string &image, const std::string &other)
{
    return "the image " + image + " is listed twice (" + other +
           " too): one image is one observation; counted twice it would shrink every 1 sigma";
}
} // namespace

std::vector<RigFrame> parse_positions_csv(const std::string &text, const std::string &name,
                                          const std::string &dir)
{
    CsvTable t = parse_csv(text, name, 10000);
    const std::vector<std::string> known = {"image", "x_mm", "y_mm", "z_mm"};
    if (t.header.empty() || t.header[0] != "image") { // no header line: the first line is a row
        t.rows.insert(t.rows.begin(), CsvRow{t.header_line, t.header});
        t.header = known;
    }
    const bool unknown = t.header == std::vector<std::string>{"image"};
    if (!unknown && t.header != known)
        input_error(name, "header must be image,x_mm,y_mm,z_mm (or image alone: unknown positions)");
    std::vector<RigFrame> out;
    std::map<std::string, int> lines; // each image (normalised path) and the line that lists it
    for (const CsvRow &r : t.rows) {
        RigFrame f;
        if (unknown) {
            if (r.cells.size() != 1 || r.cells[0].empty()) t.error(r, "needs an image name alone");
            f.image = (std::filesystem::path(dir) / r.cells[0]).string();
            f.pos_mm = {NAN, NAN, NAN};
        } else {
            if (r.cells.size() != 4) t.error(r, "needs image,x_mm,y_mm,z_mm");
            f.image = (std::filesystem::path(dir) / r.cells[0]).string();
            for (size_t k = 0; k < 3; k++) f.pos_mm[k] = t.number(r, k + 1, -1e5, 1e5);
        }
        if (const int first = listed_before(lines, f.image, r.line))
            t.error(r, twice(r.cells[0], "line " + std::to_string(first)));
        out.push_back(f);
    }
    if (out.empty()) input_error(name, "no positions");
    return out;
}

std::vector<RigFrame> parse_positions_rows(const json &rows, const std::string &name, const std::string &dir)
{
    if (!rows.is_array() || rows.empty() || rows.size() > 10000)
        input_error(name, "must be 1..10000 rows [image, x_mm, y_mm, z_mm] (or [image]: unknown positions)");
    const size_t cells = rows[0].is_array() ? rows[0].size() : 0;
    std::vector<RigFrame> out;
    std::map<std::string, int> listed; // each image (normalised path) and the row that lists it, from 1
    for (size_t k = 0; k < rows.size(); k++) {
        const json &r = rows[k];
        const std::string where = name + "[" + std::to_string(k) + "]";
        if (!r.is_array() || (r.size() != 4 && r.size() != 1) || r.size() != cells)
            input_error(where, cells == 1 ? "needs [image] like the first row (unknown positions)"
                                          : "needs [image, x_mm, y_mm, z_mm]");
        if (!r[0].is_string() || r[0].get<std::string>().empty()) input_error(where, "needs an image name first");
        RigFrame f;
        f.image = (std::filesystem::path(dir) / r[0].get<std::string>()).string();
        f.pos_mm = {NAN, NAN, NAN};
        for (size_t c = 1; c < r.size(); c++) {
            if (!r[c].is_number() || !std::isfinite(r[c].get<double>()) || std::fabs(r[c].get<double>()) > 1e5)
                input_error(where, std::string(c == 1 ? "x_mm" : c == 2 ? "y_mm" : "z_mm") +
                                       " must be a number in -100000..100000");
            f.pos_mm[c - 1] = r[c].get<double>();
        }
        if (const int first = listed_before(listed, f.image, int(k) + 1))
            input_error(where, twice(r[0].get<std::string>(), name + "[" + std::to_string(first - 1) + "]"));
        out.push_back(f);
    }
    return out;
}

Rig parse_rig(const std::string &text, const std::string &path)
{
    const json j = parse_json_input(text, path);
    if (!j.is_object()) input_error(path, "must be a JSON object");
    check_keys(j, {"radius_mm", "cameras"}, path, "");
    Rig r;
    r.path = path;
    r.radius_mm = json_number(j, "radius_mm", path, 0.1, 1000);
    if (!j.contains("cameras") || !j["cameras"].is_array() || j["cameras"].empty() ||
        j["cameras"].size() > 16)
        input_error(path, "cameras must be an array of 1..16 cameras");
    const std::string dir = std::filesystem::path(path).parent_path().string();
    std::map<std::string, std::string> owner; // each image (normalised path) and its camera
    for (size_t i = 0; i < j["cameras"].size(); i++) {
        const json &c = j["cameras"][i];
        const std::string cn = path + ": cameras[" + std::to_string(i) + "]";
        // a missing CSV is named before the entry's name is judged (the order the messages have always had)
        if (c.is_object() && c.contains("name") && c["name"].is_string()) {
            check_keys(c, {"name", "width", "height", "positions", "f_guess"}, cn, "");
            if (!c.contains("positions") || !(c["positions"].is_string() || c["positions"].is_array()))
                input_error(cn, "needs positions (a CSV file, or rows [image, x_mm, y_mm, z_mm])");
        }
        std::vector<std::string> taken;
        for (const RigCamera &o : r.cameras) taken.push_back(o.name);
        const CameraEntry e = parse_camera_entry(c, cn, {"positions"}, taken);
        RigCamera rc;
        rc.name = e.name;
        rc.width = e.width;
        rc.height = e.height;
        rc.f_guess = e.f_guess;
        if (c["positions"].is_array()) {
            rc.frames = parse_positions_rows(c["positions"], cn + ".positions", dir);
        } else {
            const std::string csv = (std::filesystem::path(dir) / c["positions"].get<std::string>()).string();
            rc.frames = parse_positions_csv(read_input_file(csv), csv, dir);
        }
        // one image is one camera's: two cameras listing one file would count it twice
        for (const RigFrame &b : rc.frames) {
            const auto [it, fresh] =
                owner.emplace(std::filesystem::path(b.image).lexically_normal().string(), rc.name);
            if (!fresh)
                input_error(cn, "the image " + b.image + " is camera " + it->second +
                                    "'s too: one image is one camera's observation");
        }
        rc.positions_known = std::isfinite(rc.frames[0].pos_mm[0]);
        if (!r.cameras.empty() && rc.positions_known != r.cameras[0].positions_known)
            input_error(cn, "mixes known and unknown positions with the other cameras");
        if (!rc.positions_known && !r.cameras.empty() && rc.frames.size() != r.cameras[0].frames.size())
            input_error(cn, "has " + std::to_string(rc.frames.size()) + " images, camera " +
                                r.cameras[0].name + " " + std::to_string(r.cameras[0].frames.size()) +
                                " (with unknown positions, row k of every CSV is the same position)");
        r.cameras.push_back(rc);
    }
    return r;
}

Rig load_rig(const std::string &path)
{
    return parse_rig(read_input_file(path), path);
}

void SeenImages::add(const Image &img, const std::string &path, const std::string &what)
{
    // a 64-bit hash of the size and the pixels, 8 bytes at a time (a copy is found by comparing them all)
    uint64_t h = 0x9e3779b97f4a7c15ull ^ (uint64_t(img.width) << 32 | img.height);
    auto mix = [&](uint64_t x) {
        h ^= x;
        h *= 0xff51afd7ed558ccdull;
        h ^= h >> 33;
    };
    size_t k = 0;
    for (; k + 8 <= img.data.size(); k += 8) {
        uint64_t x;
        std::memcpy(&x, img.data.data() + k, 8);
        mix(x);
    }
    for (; k < img.data.size(); k++) mix(img.data[k]);
    const auto range = seen_.equal_range(h);
    for (auto q = range.first; q != range.second; ++q) {
        Image loaded;
        const Image &other = read_image(images_, q->second.path, loaded);
        if (other.width == img.width && other.height == img.height && other.data == img.data)
            input_error(path, "(" + what + ") holds the same pixels as " + q->second.path + " (" +
                                  q->second.what +
                                  "): one picture is one observation; counted twice it would shrink every "
                                  "1 sigma");
    }
    seen_.emplace(h, Entry{path, what});
}

std::vector<SphereView> measure_rig_camera(const RigCamera &cam, SeenImages *seen, const ImageSource *images)
{
    std::vector<SphereView> out;
    Params dp;
    dp.correction = "none";
    const bc_params bp = to_fixed(dp);
    bc_workspace ws{};
    Image loaded;
    for (const auto &f : cam.frames) {
        const Image &img = read_image(images, f.image, loaded);
        if (int(img.width) != cam.width || int(img.height) != cam.height)
            input_error(f.image, "is " + std::to_string(img.width) + " x " + std::to_string(img.height) +
                                     ", the camera " + cam.name + " is " + std::to_string(cam.width) + " x " +
                                     std::to_string(cam.height));
        const FrameOut fo = detect_float(img, bp, from_fixed(bp), ws);
        std::vector<const SphereOut *> good;
        for (const auto &s : fo.spheres)
            if (outline_usable(s)) good.push_back(&s);
        if (good.size() != 1)
            input_error(f.image,
                        "shows " + std::to_string(good.size()) +
                            " measurable spheres; one sphere per image is expected (its row in the CSV)");
        if (seen) seen->add(img, f.image, cam.name);
        SphereView v;
        v.pos_mm = f.pos_mm;
        v.edge = good[0]->edge;
        v.ecx = good[0]->ecx;
        v.ecy = good[0]->ecy;
        v.image = f.image;
        out.push_back(v);
    }
    return out;
}

CamScore score_camera(const Camera &cam, const std::array<double, 3> &rvec, const std::array<double, 3> &tvec,
                      const json &t)
{
    CamScore s;
    s.f_err_pct = 100 * (cam.fx - t["fx"].get<double>()) / t["fx"].get<double>();
    s.fy_err_pct = 100 * (cam.fy - t["fy"].get<double>()) / t["fy"].get<double>();
    s.cx_err = cam.cx - t["cx"].get<double>();
    s.cy_err = cam.cy - t["cy"].get<double>();
    ErrorStats held;
    for (const auto &h : t["heldout"]) {
        const std::array<double, 3> P = {h["stage_mm"][0].get<double>(), h["stage_mm"][1].get<double>(),
                                         h["stage_mm"][2].get<double>()};
        const auto uv = project_center(cam, rvec, tvec, P);
        held.add(std::hypot(uv[0] - h["u"].get<double>(), uv[1] - h["v"].get<double>()));
    }
    s.heldout = held.n;
    s.heldout_worst = held.worst;
    s.heldout_rms = held.rms(0);
    return s;
}

} // namespace ballcal
