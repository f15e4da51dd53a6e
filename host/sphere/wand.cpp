#include "sphere/wand.h"

#include <algorithm>
#include <cmath>
#include <limits>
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
    if (!j.contains("wand") || !j["wand"].is_object()) bad("no \"wand\" block");
    const json &w = j["wand"];
    if (!w.contains("balls") || !w["balls"].is_array() || w["balls"].size() < 2 || w["balls"].size() > 3)
        bad("wand.balls: 2 or 3 balls");
    Wand out;
    for (size_t i = 0; i < w["balls"].size(); i++) {
        const json &b = w["balls"][i];
        const std::string where = "wand.balls[" + std::to_string(i) + "]";
        if (!b.is_object() || !b.contains("name") || !b["name"].is_string() ||
            b["name"].get<std::string>().empty())
            bad(where + ": a name");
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
        Wand::Length len;
        len.a = index(l["balls"][0], where);
        len.b = index(l["balls"][1], where);
        if (len.a == len.b) bad(where + ": a length between a ball and itself");
        len.mm = json_number(l, "mm", name + ": " + where, 0.01, 1e6);
        len.sigma_mm = l.contains("sigma_mm") ? json_number(l, "sigma_mm", name + ": " + where, 0, 1e3) : 0;
        if (len.mm <= out.balls[len.a].radius_mm + out.balls[len.b].radius_mm)
            bad(where + ": " + std::to_string(len.mm) +
                " mm is less than the two radii (the balls would overlap)");
        out.lengths.push_back(len);
    }
    return out;
}

Wand load_wand(const std::string &path)
{
    return parse_wand(parse_json_input(read_input_file(path, size_t(64) << 20), path), path);
}

WandMatch match_wand(const Wand &w, const std::vector<SphereOut> &spheres)
{
    WandMatch m;
    std::vector<int> cand;
    for (size_t i = 0; i < spheres.size(); i++)
        if (!(spheres[i].flags & ~BC_FLAGS_INFO) && spheres[i].has_3d) cand.push_back(int(i));
    m.candidates = int(cand.size());
    const size_t nb = w.balls.size();
    if (cand.size() < nb) return m;
    // every ordered choice of nb distinct candidates (at most 64 spheres: 64^3 for three balls)
    double best = std::numeric_limits<double>::infinity(), second = best;
    std::vector<int> pick(nb), best_pick;
    std::vector<double> best_len;
    const auto centre = [&](int s, size_t ball) {
        const auto &c = spheres[size_t(s)].center_mm;
        const double r = w.balls[ball].radius_mm;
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
            for (const auto &l : w.lengths) {
                const auto pa = centre(cand[idx[l.a]], l.a), pb = centre(cand[idx[l.b]], l.b);
                const double d = std::hypot(pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]);
                lens.push_back(d);
                ss += (d - l.mm) * (d - l.mm);
            }
            const double e = std::sqrt(ss / double(w.lengths.size()));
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

} // namespace ballcal
