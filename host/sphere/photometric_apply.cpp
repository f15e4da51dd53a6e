// What the host makes of a photometric fit (photometric.h): whether it explains the pixels, the bound a
// centre it stands behind must meet, the fit put into the sphere's record, and the fit's JSON. The fit itself
// is photometric.cpp's.
#include "sphere/photometric.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/Dense>

namespace ballcal
{

// The largest 1 sigma (px, along the worst axis) and the largest move from the core's centre (px) of a
// refined centre the host stands behind (apply_photometric): 0.1 px, and 1 % of the radius (the outline's
// semi-minor axis). A fit of a 4-7 px sphere states a 1 sigma that its error exceeds 5-10 times (836821,
// 481789, 935946 on the randomized bench: 0.36-1.19 px at 0.07-0.13); from 10 px it holds to 0.1 px.
// On the bench a flat 0.05 px bound trusted 54.1 % of the eligible spheres, 0.1 px 60.9 % with 4 more
// trusted-but-wrong (all under 7 px), this one 58.5 % with none more (beyond 3 sigma 2.8 -> 2.9 %).
constexpr double kMaxRefinedSigmaPx = 0.10;
constexpr double kMaxRefinedSigmaShare = 0.01;
constexpr double kMaxRefineShiftPx = 1.0;
// A sphere under this semi-minor axis that is lit (the fit's light term) or shaded (the core's flag) has too
// few pixels to tell its shading from its centre: on the randomized bench 2 of 13 lamp-lit 4-5 px spheres,
// flagged shaded, were refined by a flat-disc fit 0.24-0.40 px off at a stated 0.034-0.038 px (7-11 sigma);
// none of the 5-6 px ones beyond 2.8 sigma.
constexpr double kMinLitRadiusPx = 5.0;
bool photometric_explains(const PhotoFit &fit, std::string *why)
{
    if (!fit.ok) {
        if (why) *why = fit.why;
        return false;
    }
    // The model explains the pixels to within their noise, or it does not. Allowance: a quarter above the
    // background's noise, 1 % of the edge's contrast (the Gaussian edge spread is not exactly the optics'
    // and the pixel's), half a DN of quantisation; and no 10-degree sector at twice that (a structured
    // residual: an object in the band, a stem the threshold missed).
    const double contrast =
        std::fabs(fit.ambient - fit.background) +
        std::sqrt(fit.light[0] * fit.light[0] + fit.light[1] * fit.light[1] + fit.light[2] * fit.light[2]);
    const double lim = 1.25 * fit.noise_dn + 0.01 * contrast + 0.5;
    char buf[200];
    if (fit.rms_dn > lim) {
        std::snprintf(buf, sizeof buf,
                      "residual %.2f DN over the %.2f DN that %.2f DN of background noise allows", fit.rms_dn,
                      lim, fit.noise_dn);
        if (why) *why = buf;
        return false;
    }
    if (fit.worst_sector_rms_dn > 2 * lim) {
        std::snprintf(buf, sizeof buf,
                      "a 10-degree sector's residual %.2f DN is over twice the %.2f DN that %.2f DN of "
                      "background noise allows",
                      fit.worst_sector_rms_dn, lim, fit.noise_dn);
        if (why) *why = buf;
        return false;
    }
    return true;
}

double max_trusted_sigma_px(double radius_px)
{
    return std::min(kMaxRefinedSigmaPx, kMaxRefinedSigmaShare * radius_px);
}

// The refined centre taken into the sphere's record when its fit is trusted (its covariance, the
// bounds above), with its path and notes. Over 80 lines: each refusal is one test with its own note.
bool apply_photometric(const PhotoFit &fit, const Camera &cam, double radius_mm, SphereOut &sphere)
{
    if (!fit.ok) {
        sphere.photo_why = "photometric refinement failed: " + fit.why;
        return false;
    }
    std::string why;
    if (!photometric_explains(fit, &why)) {
        sphere.photo_why = "photometric refinement refused (the core's centre kept): " + why;
        return false;
    }
    // A fit that explains the pixels but pins the centre down no better than this, or moves it further than
    // any lamp's pull (0.05-0.7 px on the bench), is not a measurement to stand behind (a 3 px blur: 1.7 px
    // moves, 1 sigma up to 5 px): the core's centre and flags stay.
    // The 1 sigma judged is the one stated (center_sigma_px): the larger axis of the fit's covariance with
    // the lighting model's share of the move.
    const double m2 = fit.model_sigma_px * fit.model_sigma_px;
    const std::array<double, 3> stated = {fit.center_cov[0] + m2, fit.center_cov[1], fit.center_cov[2] + m2};
    const double sig = cov_sigma_max(stated);
    const double max_sig = max_trusted_sigma_px(sphere.eb);
    char buf[200];
    if (!(sig <= max_sig) || fit.shift_px > kMaxRefineShiftPx) {
        std::snprintf(
            buf, sizeof buf,
            "photometric refinement refused (the core's centre kept): its centre moved %.3f px (at most "
            "%.1f) with a 1 sigma of %.3f px (at most %.3f: 0.1 px and 1 %% of the %.1f px radius)",
            fit.shift_px, kMaxRefineShiftPx, sig, max_sig, sphere.eb);
        sphere.photo_why = buf;
        return false;
    }
    if ((!fit.unlit || (sphere.flags & BC_FLAG_SHADED)) && sphere.eb < kMinLitRadiusPx) {
        std::snprintf(
            buf, sizeof buf,
            "photometric refinement refused (the core's centre kept): a %s sphere of %.1f px radius, "
            "under %.0f px, has too few pixels to tell its shading from its centre",
            fit.unlit ? "shaded" : "lit", sphere.eb, kMinLitRadiusPx);
        sphere.photo_why = buf;
        return false;
    }
    // Without a lit term the model is a flat disc, which the outline measures too (docs/accuracy.md): the fit
    // stands in for the outline where the outline was flagged for its shading, or where the two agree within
    // 3 of their combined 1 sigma (the fit's stated, the outline's own), the fit being the more precise (a
    // backlit 34 px sphere under a 2 px blur: the outline 0.032 px off at 0.013, the fit 0.010 at 0.008).
    // Where they do not, the outline stays (a backlit 35 px sphere in a vignetted corner: the unlit fit
    // 0.072 px off at a stated 0.011, the outline 0.007: the model's plane background does not hold there).
    const double outline_sig = sphere.has_cov ? cov_sigma_max(sphere.center_cov) : 0;
    if (fit.unlit && !(sphere.flags & (BC_FLAG_SHADED | BC_FLAG_MODEL_MISMATCH)) &&
        !(sig < outline_sig && fit.shift_px <= 3 * std::hypot(sig, outline_sig))) {
        sphere.photo_why =
            "photometric refinement not applied (the core's centre kept): the sphere is unlit, a flat "
            "disc its outline measures as well";
        return false;
    }
    sphere.u = fit.u;
    sphere.v = fit.v;
    sphere.u_und = fit.u_und;
    sphere.v_und = fit.v_und;
    if (sphere.has_3d && radius_mm > 0 && fit.sin_alpha > 0) {
        const Eigen::Vector3d w =
            Eigen::Vector3d((fit.u_und - cam.cx) / cam.fx, (fit.v_und - cam.cy) / cam.fy, 1.0).normalized() *
            (radius_mm / fit.sin_alpha);
        for (int k = 0; k < 3; k++) sphere.center_mm[size_t(k)] = w[k];
    }
    // the refined centre's covariance replaces the outline's (none known: none stated): the fit's, and the
    // lighting model's share of its move in each axis
    sphere.center_cov = stated;
    sphere.has_cov = fit.center_cov[0] > 0 && fit.center_cov[2] > 0;
    sphere.path = SpherePath::photometric;
    sphere.photo_why.clear();
    // the fit explains the pixels: the shading is modelled and the model matches, and the centre no longer
    // rests on the outline's points, so their residual (poor_fit: a glint, a lamp's ripple, noise on a small
    // sphere) is not the centre's (on the randomized bench: 49.4 -> 52.3 % of the eligible spheres trusted,
    // trusted-but-wrong 12 -> 11). Geometry flags (truncated, merged, partial_arc, no_center, few_points,
    // ...) are the outline's and stay. Its 1 sigma, stated, replaces the outline's: imprecise (the outline's
    // above the core's 0.02 px / 3) is the outline's too; the host stands within 5 of its own.
    // A sphere found as a hole in another object (a sphere seen in a panel or a card) has a clean outline;
    // one that fits it badly is a glint or a reflection inside that object (a lamp's highlight on a dark
    // glossy sphere, r 5 px, refined 3-4.7 px from any sphere with a stated 1 sigma of 0.03-0.05 on the
    // randomized bench): the outline's flags stay.
    const bool hole = (uint32_t(sphere.blob_polarity) & BC_POL_HOLE) != 0;
    sphere.flags &= ~uint32_t(BC_FLAG_SHADED | BC_FLAG_IMPRECISE |
                              (hole ? 0u : uint32_t(BC_FLAG_MODEL_MISMATCH | BC_FLAG_POOR_FIT)));
    return true;
}

nlohmann::json photometric_json(const PhotoFit &fit)
{
    if (!fit.ok) return {{"ok", false}, {"why", fit.why}};
    return {{"ok", true},
            {"shift_px", fit.shift_px},
            {"model_sigma_px", fit.model_sigma_px},
            {"sigma_px", fit.sigma_px},
            {"light_dn", fit.light},
            {"ambient_dn", fit.ambient},
            {"background_dn", fit.background},
            {"rms_dn", fit.rms_dn},
            {"worst_sector_rms_dn", fit.worst_sector_rms_dn},
            {"unlit", fit.unlit},
            {"quadratic_ok", fit.quad_ok},
            {"quadratic_chi2", fit.quad_chi2},
            {"quadratic_dn", fit.quad},
            {"quadratic_move_px", fit.quad_move_px},
            {"noise_dn", fit.noise_dn},
            {"pixels", fit.pixels},
            {"arc_deg", fit.arc_deg},
            {"sectors_dropped", fit.sectors_dropped},
            {"iterations", fit.iterations}};
}

} // namespace ballcal
