#include "sphere/wand.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "common/input.h"

namespace ballcal
{

using nlohmann::json;

Wand parse_wand(const json &j, const std::string &name)
{
    auto bad = [&](const std::string &what) { throw std::runtime_error(name + ": " + what); };
    if (!j.is_object() || !j.contains("format") || !j["format"].is_string() || j["format"] != "ballcal-wand")
        bad("not a WAND.json (format \"ballcal-wand\")");
    if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int>() != 1)
        bad("version must be 1");
    // the whole file's keys: sphere detect --wand and calibrate-wand read the same file, checked alike
    check_keys(j, {"format", "version", "wand", "cameras", "frames", "check_frames"}, name, "");
    if (!j.contains("wand") || !j["wand"].is_object()) bad("no \"wand\" block");
    const json &w = j["wand"];
    check_keys(w, {"balls", "lengths"}, name, "wand.");
    if (!w.contains("balls") || !w["balls"].is_array() || w["balls"].size() < 2 || w["balls"].size() > 3)
        bad("wand.balls: 2 or 3 balls");
    Wand out;
    for (size_t i = 0; i < w["balls"].size(); i++) {
        const json &b = w["balls"][i];
        const std::string where = "wand.balls[" + std::to_string(i) + "]";
        if (!b.is_object() || !b.contains("name") || !b["name"].is_string() ||
            b["name"].get<std::string>().empty())
            bad(where + ": a name");
        check_keys(b, {"name", "radius_mm"}, name, where + ".");
        Wand::Ball ball;
        ball.name = b["name"].get<std::string>();
        ball.radius_mm = json_number(b, "radius_mm", name + ": " + where, 0.01, 1e4);
        for (const auto &o : out.balls) {
            if (o.name == ball.name) bad(where + ": the name " + ball.name + " twice");
            if (std::fabs(o.radius_mm - ball.radius_mm) < 1e-9 && w["balls"].size() == 3)
                bad(where + ": radius " + std::to_string(ball.radius_mm) + " mm is " + o.name +
                    "'s too (a three-ball wand's balls are told apart by their radii)");
        }
        out.balls.push_back(ball);
    }
    auto index = [&](const json &n, const std::string &where) {
        if (!n.is_string()) bad(where + ": ball names");
        for (size_t i = 0; i < out.balls.size(); i++)
            if (out.balls[i].name == n.get<std::string>()) return i;
        bad(where + ": no ball named " + n.get<std::string>());
        return size_t(0);
    };
    if (!w.contains("lengths") || !w["lengths"].is_array() || w["lengths"].empty() || w["lengths"].size() > 3)
        bad("wand.lengths: 1 to 3 lengths");
    for (size_t i = 0; i < w["lengths"].size(); i++) {
        const json &l = w["lengths"][i];
        const std::string where = "wand.lengths[" + std::to_string(i) + "]";
        if (!l.is_object() || !l.contains("balls") || !l["balls"].is_array() || l["balls"].size() != 2)
            bad(where + ": \"balls\": two ball names");
        check_keys(l, {"balls", "mm", "sigma_mm"}, name, where + ".");
        Wand::Length len;
        len.a = index(l["balls"][0], where);
        len.b = index(l["balls"][1], where);
        if (len.a == len.b) bad(where + ": a length between a ball and itself");
        len.mm = json_number(l, "mm", name + ": " + where, 0.01, 1e6);
        len.sigma_mm = l.contains("sigma_mm") ? json_number(l, "sigma_mm", name + ": " + where, 0, 1e3) : 0;
        if (len.mm <= out.balls[len.a].radius_mm + out.balls[len.b].radius_mm)
            bad(where + ": " + std::to_string(len.mm) +
                " mm is less than the two radii (the balls would overlap)");
        for (const auto &o : out.lengths)
            if ((o.a == len.a && o.b == len.b) || (o.a == len.b && o.b == len.a))
                bad(where + ": the length " + out.balls[len.a].name + "-" + out.balls[len.b].name + " twice");
        out.lengths.push_back(len);
    }
    // The bar: two balls and one length, or three on one line (every length given). A bent bar would need
    // a 6-DOF pose per frame; nothing in ballcal models it, so neither reader takes it.
    if (out.balls.size() == 2 && out.lengths.size() != 1) bad("wand.lengths: a two-ball wand has one length");
    if (out.balls.size() == 3) {
        if (out.lengths.size() != 3)
            bad("wand.lengths: a three-ball wand needs its three lengths (AB, AC, BC)");
        std::vector<double> l;
        for (const auto &x : out.lengths) l.push_back(x.mm);
        std::sort(l.begin(), l.end());
        if (std::fabs(l[2] - l[0] - l[1]) > 1e-4 * l[2])
            bad("wand.lengths: the three balls are not on one line (the longest length, " + sig3(l[2]) +
                " mm, is not the sum of the other two, " + sig3(l[0]) + " + " + sig3(l[1]) +
                " mm): only straight wands are supported");
    }
    return out;
}

Wand load_wand(const std::string &path)
{
    return parse_wand(parse_json_input(read_input_file(path, size_t(64) << 20), path), path);
}

WandMatch match_wand(const Wand &wand, const std::vector<SphereOut> &spheres)
{
    WandMatch m;
    std::vector<int> cand;
    for (size_t i = 0; i < spheres.size(); i++)
        if (!(spheres[i].flags & ~BC_FLAGS_INFO) && spheres[i].has_3d) cand.push_back(int(i));
    m.candidates = int(cand.size());
    const size_t nb = wand.balls.size();
    if (cand.size() < nb) return m;
    // every ordered choice of nb distinct candidates (at most 64 spheres: 64^3 for three balls)
    double best = std::numeric_limits<double>::infinity(), second = best;
    std::vector<int> pick(nb), best_pick;
    std::vector<double> best_len;
    const auto centre = [&](int s, size_t ball) {
        const auto &c = spheres[size_t(s)].center_mm;
        const double r = wand.balls[ball].radius_mm;
        return std::array<double, 3>{c[0] * r, c[1] * r, c[2] * r};
    };
    std::vector<size_t> idx(nb, 0);
    for (;;) {
        bool distinct = true;
        for (size_t a = 0; a < nb; a++)
            for (size_t b = a + 1; b < nb; b++) distinct = distinct && idx[a] != idx[b];
        if (distinct) {
            double ss = 0;
            std::vector<double> lens;
            for (const auto &l : wand.lengths) {
                const auto pa = centre(cand[idx[l.a]], l.a), pb = centre(cand[idx[l.b]], l.b);
                const double d = std::hypot(pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]);
                lens.push_back(d);
                ss += (d - l.mm) * (d - l.mm);
            }
            const double e = std::sqrt(ss / double(wand.lengths.size()));
            if (e < best) {
                second = best;
                best = e;
                best_len = lens;
                best_pick.assign(nb, 0);
                for (size_t a = 0; a < nb; a++) best_pick[a] = cand[idx[a]];
            } else if (e < second)
                second = e;
        }
        size_t k = 0;
        while (k < nb && ++idx[k] == cand.size()) idx[k++] = 0;
        if (k == nb) break;
    }
    m.found = true;
    m.sphere = best_pick;
    m.length_mm = best_len;
    m.rms_error_mm = best;
    m.second_rms_error_mm = std::isfinite(second) ? second : 0;
    m.ambiguous = std::isfinite(second) && second < 3 * best + 1.0;
    return m;
}

// ---- WAND.json as a session --------------------------------------------------------------------

namespace
{
std::vector<WandSession::Frame> parse_frames(const json &j, const char *key, const WandSession &session,
                                             const std::string &path, bool required)
{
    std::vector<WandSession::Frame> out;
    if (!j.contains(key)) {
        if (required) input_error(path, std::string("no \"") + key + "\": the synchronised frames");
        return out;
    }
    const json &fr = j[key];
    if (!fr.is_array() || (required && fr.empty()) || fr.size() > 100000)
        input_error(path,
                    std::string(key) + " must be an array of " + (required ? "1" : "0") + "..100000 frames");
    const std::string dir = std::filesystem::path(path).parent_path().string();
    for (size_t k = 0; k < fr.size(); k++) {
        const std::string where = path + ": " + key + "[" + std::to_string(k) + "]";
        const json &f = fr[k];
        if (!f.is_object()) input_error(where, "must be an object {\"frame\", \"images\"}");
        check_keys(f, {"frame", "images"}, where, "");
        WandSession::Frame o;
        const double id = json_number(f, "frame", where, 0, 1e9);
        if (id != std::floor(id))
            input_error(where, "frame " + sig3(id) + ": a frame id must be a whole number (0..1000000000)");
        o.id = int(id);
        if (!f.contains("images") || !f["images"].is_object() || f["images"].empty())
            input_error(where, "images must map camera names to image files");
        o.images.assign(session.cameras.size(), "");
        for (const auto &[cam, img] : f["images"].items()) {
            size_t ci = session.cameras.size();
            for (size_t i = 0; i < session.cameras.size(); i++)
                if (session.cameras[i].name == cam) ci = i;
            if (ci == session.cameras.size()) input_error(where, "images: no camera named '" + cam + "'");
            if (!img.is_string() || img.get<std::string>().empty())
                input_error(where, "images." + cam + " must be a file name");
            o.images[ci] = (std::filesystem::path(dir) / img.get<std::string>()).string();
        }
        for (size_t p = 0; p < out.size(); p++)
            if (out[p].id == o.id)
                input_error(where, "frame " + std::to_string(o.id) + " twice (" + key + "[" +
                                       std::to_string(p) + "] is frame " + std::to_string(o.id) + " too)");
        out.push_back(o);
    }
    return out;
}

// An image is one observation: listed twice (the same frame under two ids, a frame given another's images,
// two cameras' entries naming one file, a check frame that is a solve frame) it would count twice and
// shrink every 1 sigma (by sqrt 2 for a session listed twice), or check the solve against itself. Refused
// naming both entries and the file. Paths are compared as written relative to WAND.json, normalised
// ("cam0/./f1.pgm" is "cam0/f1.pgm"); copies under other names are caught when measured (calibrate-wand).
void refuse_repeats(const WandSession &session, const std::string &path)
{
    struct Where {
        const char *key;
        size_t index;
        int id;
        size_t cam;
    };
    std::map<std::string, Where> seen;
    std::map<int, Where> ids;
    for (const auto &[key, list] :
         {std::pair<const char *, const std::vector<WandSession::Frame> *>{"frames", &session.frames},
          {"check_frames", &session.check_frames}}) {
        for (size_t k = 0; k < list->size(); k++) {
            const WandSession::Frame &f = (*list)[k];
            const std::string here =
                std::string(key) + "[" + std::to_string(k) + "] (frame " + std::to_string(f.id) + ")";
            if (std::string(key) == "check_frames") {
                const auto it = ids.find(f.id);
                if (it != ids.end() && std::string(it->second.key) == "frames")
                    input_error(path, here + " is also frames[" + std::to_string(it->second.index) +
                                          "]: a check frame must be one the solve does not use");
            }
            ids.emplace(f.id, Where{key, k, f.id, 0});
            for (size_t c = 0; c < f.images.size(); c++) {
                if (f.images[c].empty()) continue;
                const std::string norm = std::filesystem::path(f.images[c]).lexically_normal().string();
                const auto [it, fresh] = seen.emplace(norm, Where{key, k, f.id, c});
                if (fresh) continue;
                const Where &o = it->second;
                const std::string other = std::string(o.key) + "[" + std::to_string(o.index) + "] (frame " +
                                          std::to_string(o.id) + ")";
                const std::string what =
                    o.key == std::string(key) && o.index == k
                        ? "its cameras " + session.cameras[o.cam].name + " and " + session.cameras[c].name +
                              " both name the image " + f.images[c]
                        : "the image " + f.images[c] + " (" + session.cameras[c].name + ") is " + other +
                              "'s too (" + session.cameras[o.cam].name + ")";
                input_error(path,
                            here + ": " + what +
                                ": an image is one observation; listed twice it would count twice and "
                                "shrink every 1 sigma" +
                                (std::string(key) != o.key ? " (a check frame must be one the solve does "
                                                             "not use)"
                                                           : ""));
            }
        }
    }
}
} // namespace

WandSession parse_wand_session(const std::string &text, const std::string &path)
{
    const json j = parse_json_input(text, path);
    WandSession s;
    s.path = path;
    s.wand = parse_wand(j, path); // checks the file's keys too
    if (!j.contains("cameras") || !j["cameras"].is_array() || j["cameras"].empty() || j["cameras"].size() > 8)
        input_error(path, "cameras must be an array of 1..8 cameras");
    for (size_t i = 0; i < j["cameras"].size(); i++) {
        const json &c = j["cameras"][i];
        const std::string where = path + ": cameras[" + std::to_string(i) + "]";
        std::vector<std::string> taken;
        for (const auto &o : s.cameras) taken.push_back(o.name);
        const CameraEntry e = parse_camera_entry(c, where, {}, taken);
        WandSession::Cam rc;
        rc.name = e.name;
        rc.width = e.width;
        rc.height = e.height;
        rc.f_guess = e.f_guess;
        s.cameras.push_back(rc);
    }
    s.frames = parse_frames(j, "frames", s, path, true);
    s.check_frames = parse_frames(j, "check_frames", s, path, false);
    refuse_repeats(s, path);
    return s;
}

WandSession load_wand_session(const std::string &path)
{
    return parse_wand_session(read_input_file(path, size_t(64) << 20), path);
}

} // namespace ballcal
