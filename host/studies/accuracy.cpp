// `ballcal sphere accuracy`: the accuracy report of the core on rendered
// frames against ground truth: error against sphere radius, image noise,
// lens distortion and arc coverage, for the exact correction, the plain
// ellipse centre, and the double reference. Writes CSV and PNG plots.
#include "studies/accuracy.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "common/camera.h"
#include "common/input.h"
#include "common/stats.h"
#include "sphere/engine.h"
#include "common/plot.h"
#include "sim/scene.h"

namespace ballcal
{

namespace
{

struct Acc : ErrorStats {
    int flagged = 0, missed = 0;
};

// Measures a scene with the three estimators; measured spheres only (no flag but occluded or imprecise:
// the study is of the centre, whatever the 1 sigma it states).
void measure(const bcr_scene &scene, bc_workspace &ws, Acc &exact, Acc &none, Acc &flt)
{
    Image img = render_image(scene);
    for (int mode = 0; mode < 3; mode++) {
        Params dp = params_for(scene.cam, mode == 1 ? "none" : "exact");
        const bc_params bp = to_fixed(dp);
        FrameOut fo = mode == 2 ? detect_float(img, bp, from_fixed(bp), ws) : detect_fixed(img, bp, ws);
        Acc &a = mode == 0 ? exact : mode == 1 ? none : flt;
        int found = 0;
        for (const auto &sp : fo.spheres) {
            if (sp.flags & ~BC_FLAGS_MEASURED) {
                a.flagged++;
                continue;
            }
            double best = 1e30;
            for (int i = 0; i < scene.nspheres; i++) {
                double u, v, uu, vu;
                bcr_truth(&scene, i, &u, &v, &uu, &vu);
                best = std::min(best, std::hypot(u - sp.u, v - sp.v));
            }
            if (best < 3) {
                a.add(best);
                found++;
            }
        }
        a.missed += std::max(0, scene.nspheres - found - a.flagged);
    }
}

bcr_scene base_scene(double f, double k1, double noise, uint64_t seed, int n, double rpx)
{
    bcr_camera cam{1392, 1040, f, f, 695.5, 519.5, {k1, 0, 0, 0, 0}};
    const double z = 800;
    bcr_scene s = random_scene(cam, n, rpx * z / f, z, z, seed);
    s.bg = 40;
    s.fg = 190;
    s.noise = noise;
    s.blur = 0.7;
    return s;
}

// One sweep of a scene parameter: F frames per value, the three estimators, into NAME.csv, NAME.png and the
// report's array NAME (progress on stderr unless quiet).
nlohmann::json accuracy_sweep(const std::string &out, int F, bool quiet, bc_workspace &ws,
                              const std::string &name, const std::string &xlabel,
                              const std::vector<double> &xs,
                              const std::function<bcr_scene(double, uint64_t)> &make)
{
    nlohmann::json rows = nlohmann::json::array();
    Series se{"exact (fixed point)", {}, {}}, sn{"ellipse centre", {}, {}}, sf{"exact (double ref.)", {}, {}};
    std::ofstream csv(out + "/" + name + ".csv");
    csv << xlabel << ",exact_rms_px,exact_worst_px,ellipse_rms_px,float_rms_px,n,flagged\n";
    for (double x : xs) {
        Acc e, n, f;
        for (int k = 0; k < F; k++) measure(make(x, uint64_t(1000 + k + 17 * x)), ws, e, n, f);
        csv << x << "," << e.rms() << "," << e.worst << "," << n.rms() << "," << f.rms() << "," << e.n << ","
            << e.flagged << "\n";
        se.x.push_back(x);
        se.y.push_back(e.rms());
        sn.x.push_back(x);
        sn.y.push_back(n.rms());
        sf.x.push_back(x);
        sf.y.push_back(f.rms());
        rows.push_back({{"x", x},
                        {"exact_rms_px", e.rms()},
                        {"exact_worst_px", e.worst},
                        {"ellipse_rms_px", n.rms()},
                        {"float_rms_px", f.rms()},
                        {"n", e.n},
                        {"flagged", e.flagged}});
        if (!quiet)
            std::fprintf(stderr, "accuracy: %s\n",
                         (name + " " + xlabel + "=" + sig3(x) + ": exact rms " + sig3(e.rms()) +
                          " px, ellipse " + sig3(n.rms()) + " px, n=" + std::to_string(e.n))
                             .c_str());
    }
    plot_png(out + "/" + name + ".png",
             {"centre error against truth: " + name, xlabel, "RMS error, px", true}, {se, sf, sn});
    return rows;
}

// Arc coverage: one sphere (r = 30 px) slid across the right border, F frames per step, into arc.csv,
// arc.png and the report's array "arc".
nlohmann::json arc_sweep(const std::string &out, int F, bc_workspace &ws)
{
    nlohmann::json rows = nlohmann::json::array();
    Series se{"exact (fixed point)", {}, {}, true}, sn{"ellipse centre", {}, {}, true};
    std::ofstream csv(out + "/arc.csv");
    csv << "arc_deg,exact_err_px,ellipse_err_px,flags\n";
    for (int i = 0; i <= 20; i++) {
        const double off = -24 + 2.7 * i; // centre offset from the last column, px
        for (int k = 0; k < F; k++) {
            bcr_camera cam{1392, 1040, 1500, 1500, 695.5, 519.5, {0, 0, 0, 0, 0}};
            bcr_scene s;
            bcr_scene_default(&s);
            s.cam = cam;
            s.bg = 40;
            s.fg = 190;
            s.noise = 2;
            s.seed = uint64_t(200 + i * 7 + k);
            const double u = 1391 + off, v = 500, z = 800;
            s.s[0] = {{(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z}, 30 * z / 1500};
            s.nspheres = 1;
            Image img = render_image(s);
            double tu, tv, uu, vu;
            bcr_truth(&s, 0, &tu, &tv, &uu, &vu);
            const bc_params bp = to_fixed(params_for(cam, "exact"));
            FrameOut fo = detect_fixed(img, bp, ws);
            if (fo.spheres.empty() || (fo.spheres[0].flags & BC_FLAG_NO_CENTER)) continue;
            const auto &sp = fo.spheres[0];
            const double ee = std::hypot(sp.u - tu, sp.v - tv), en = std::hypot(sp.ecx - tu, sp.ecy - tv);
            csv << sp.arc_deg << "," << ee << "," << en << "," << sp.flags << "\n";
            se.x.push_back(sp.arc_deg);
            se.y.push_back(ee);
            sn.x.push_back(sp.arc_deg);
            sn.y.push_back(en);
            rows.push_back({{"arc_deg", sp.arc_deg},
                            {"exact_err_px", ee},
                            {"ellipse_err_px", en},
                            {"flags", flag_names(sp.flags)}});
        }
    }
    plot_png(out + "/arc.png",
             {"centre error against arc coverage (r = 30 px, cut by the border)", "arc coverage, deg",
              "error, px", true},
             {se, sn});
    return rows;
}

} // namespace

nlohmann::json accuracy_study(const AccuracyOpts &opts)
{
    auto ws = std::make_unique<bc_workspace>();
    const int F = std::max(1, opts.frames);
    nlohmann::json report;
    report["radius"] = accuracy_sweep(
        opts.out, F, opts.json_out, *ws, "radius", "image radius, px", {5, 6, 8, 10, 14, 20, 30, 45, 60},
        [](double r, uint64_t seed) { return base_scene(1500, 0, 2, seed, r > 40 ? 6 : 12, r); });
    report["noise"] =
        accuracy_sweep(opts.out, F, opts.json_out, *ws, "noise", "noise sigma, DN (contrast 150 DN)",
                       {0, 0.5, 1, 2, 3, 4, 6},
                       [](double nz, uint64_t seed) { return base_scene(1500, 0, nz, seed, 12, 20); });
    report["distortion"] = accuracy_sweep(
        opts.out, F, opts.json_out, *ws, "distortion", "k1 (f = 900 px)", {0, -0.05, -0.1, -0.15, -0.2},
        [](double k1, uint64_t seed) { return base_scene(900, k1, 2, seed, 12, 18); });
    report["arc"] = arc_sweep(opts.out, F, *ws);
    if (!opts.json_out) std::fprintf(stderr, "accuracy: arc coverage sweep done\n");
    std::ofstream(opts.out + "/accuracy.json") << report.dump(1) << "\n";
    return report;
}

} // namespace ballcal
