/*
 * The outline's self-checks (bc_checks.h): shading, the levels, the noise.
 */
#include "bc_checks.h"

#include "ballcal/bc_q.h"

#define SHADE_FLOOR_Q16 459 /* 0.007 */
#define LEVEL_FLOOR_Q16 786 /* 0.012 px */
#define LEVEL_LAGS 2u        /* correlation lags of the levels test's variance (level_var) */

/* Shading: the first harmonic of slope / contrast around the outline.
 * r_i = slope_i / contrast_i in Q16, clamped to +-4 (|r| <= 2^18); the ray
 * directions are Q30, so r c is Q46 (< 2^48) and sums over <= 1024 points
 * stay < 2^58; c^2 sums are Q60 >> 30 (Q30, < 2^41). The harmonic terms
 * a = sum (r - mean) c / sum c^2 come out in Q16. Their 1 sigma is the
 * scatter of r over sqrt(sum c^2). SHADED when the harmonic exceeds both
 * 3 sigma and 0.007: flat discs on the POV-Ray scenes stay below 0.0045 (a
 * silhouette in a steep background gradient reached 0.0062), a
 * lamp 10-30 degrees off the view rays gives 0.008-0.04 and shifts the
 * centre by 4-9 px per unit of it (docs/accuracy.md, "Shading"). */
void bc_shading(bc_workspace *ws, size_t n, bc_sphere *s)
{
    int64_t sr = 0, sf = 0, src = 0, srs = 0, scc = 0, sss = 0, sc = 0, ss = 0, m;
    uint64_t var = 0;
    size_t i, k = 0;
    for (i = 0; i < n; i++) {
        int64_t r, fr, c, sn;
        if (!ws->pts[i].inlier || ws->pts[i].contrast <= 0) continue;
        r = ((int64_t)ws->pts[i].slope * BC_Q16_ONE) / ws->pts[i].contrast;
        if (r > (int64_t)4 * BC_Q16_ONE) r = (int64_t)4 * BC_Q16_ONE;
        if (r < (int64_t)-4 * BC_Q16_ONE) r = (int64_t)-4 * BC_Q16_ONE;
        fr = ((int64_t)ws->pts[i].fall * BC_Q16_ONE) / ws->pts[i].contrast;
        if (fr > (int64_t)4 * BC_Q16_ONE) fr = (int64_t)4 * BC_Q16_ONE;
        if (fr < (int64_t)-4 * BC_Q16_ONE) fr = (int64_t)-4 * BC_Q16_ONE;
        sf += fr;
        ws->scratch[k++] = (int32_t)r;
        c = ws->dir_c[ws->pts[i].ray];
        sn = ws->dir_s[ws->pts[i].ray];
        sr += r;
        src += r * c;
        srs += r * sn;
        scc += (c * c) >> 30;
        sss += (sn * sn) >> 30;
        sc += c;
        ss += sn;
    }
    if (k < 8 || scc <= 0 || sss <= 0) return;
    m = sr / (int64_t)k;
    /* The mean rise beyond the mean fall: a blurred flat edge rises inside as
     * it falls outside (a 1.8 px blur: 0.09 of the contrast each), which is
     * not limb darkening (coaxial() read it as 0.24 px of it and moved a wide
     * lens's centre 0.05 px). |m - mean fall| <= 8 in Q16. */
    s->shade_mean = (bc_q16_t)(m - sf / (int64_t)k);
    /* sum (r - m) c = src - m sc (Q46); divide by scc (Q30) -> Q16 */
    s->shade[0] = (bc_q16_t)((src - m * sc) / scc);
    s->shade[1] = (bc_q16_t)((srs - m * ss) / sss);
    for (i = 0; i < k; i++) {
        int64_t d = (int64_t)ws->scratch[i] - m; /* |d| < 2^19 */
        var += (uint64_t)(d * d);                /* < 2^38 each, 2^48 in all */
    }
    var /= k;
    {
        /* sigma of a term: sqrt(var / scc_units), scc in Q30 -> points */
        uint64_t pts_eq = (uint64_t)(scc >> 30) + 1u;
        int64_t sig = (int64_t)bc_isqrt64(var / pts_eq), h2, lim;
        s->shade_noise = (bc_q16_t)sig;
        h2 = (int64_t)s->shade[0] * s->shade[0] + (int64_t)s->shade[1] * s->shade[1];
        lim = 3 * sig > SHADE_FLOOR_Q16 ? 3 * sig : SHADE_FLOOR_Q16;
        if (h2 > lim * lim) s->flags |= BC_FLAG_SHADED;
    }
}

/* Levels: the first harmonic of the edge's 80 %-20 % width around the
 * outline. A blurred step between flat plateaus has one width all round
 * whatever the blur; a lamp steepens the inside of the edge on its side,
 * where the 50 % crossing moves inwards, so the outlines at 80 % and 20 %
 * of the contrast are no longer concentric. This sees what the slope
 * harmonic loses under blur (its 2-6 px window is then the blur's own
 * rise): Lambert spheres lit 34 degrees off, blur 0.7-2.5 px, centres
 * 0.012-0.066 px off, give 0.013-0.044 px of it.
 * - The width is made radial with the point's own direction from the
 *   ellipse centre (times the larger of |dx|, |dy| over |d|), not its
 *   ray's: the sampled row passes up to half a pixel from where the ray
 *   meets the outline, which turns the edge by 0.5 / r rad and left
 *   0.005-0.015 px of harmonic on flat discs of r 16-80 px.
 * - A background's gradient raises the outer plateau (read 4-6 px out)
 *   above the edge's own level on its uphill side, which narrows or widens
 *   the edge there (a vignetted backlight, 0.09 DN/px on 210 DN of
 *   contrast: 0.012 px of harmonic, 0.3 DN/px: 0.024). The gradient comes
 *   from a plane through the outer plateaus and each width loses its share
 *   (bc_edge_pt.ramp): 0.007 and 0.004 px left.
 * - The harmonic comes from the differences of opposite rays (k and
 *   k + rays / 2), which cancel every even pattern exactly (the width
 *   changes four-fold with the ray's angle to the sampled axis, 0.17 px for
 *   a sharp edge, as the smoothing is along the axis); an odd ray count
 *   leaves one ray unpaired.
 * - What the pixel grid leaves on flat discs is partly coherent, so the
 *   scatter understates it: noise-free flat discs give 0.002-0.010 px at
 *   r >= 16 px (0.027 at 8 px, where the 1 sigma is 0.013), POV-Ray's flat
 *   and backlit spheres up to 0.011 px at 4.7 sigma. SHADED beyond 4 sigma
 *   and LEVEL_FLOOR (docs/accuracy.md, "Shading under blur").
 * wr (ws->resid, free once the outline is fitted) is indexed by ray.
 * Scaling: widths <= 14 px (Q16 < 2^20), differences < 2^21, times Q30
 * directions < 2^51, sums over <= 512 pairs < 2^60; squared residuals
 * < 2^44, sums < 2^53; the point's offset from the centre < 2^27 (Q16),
 * its square < 2^54. */
/* The background's gradient near the outline, DN/px Q8 (g[0] along x,
 * g[1] along y): a plane through the outer plateaus (bc_edge_pt.lout) of
 * the points with levels; its lever is the sphere's diameter, so a blur's
 * tail in the plateaus, larger where a lamp raises the contrast, hardly
 * moves it. Offsets from the mean point Q4 (< 2^15), levels Q8 (< 2^24):
 * products < 2^39, sums < 2^49; squares < 2^30, sums < 2^40. 0: fewer than
 * 8 points. */
static int bg_gradient(const bc_workspace *ws, size_t n, int64_t g[2])
{
    int64_t mx = 0, my = 0, sxl = 0, syl = 0, sxx = 0, syy = 0, cnt = 0;
    size_t i;
    g[0] = g[1] = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier && ws->pts[i].lv_in > 0) {
            mx += ws->pts[i].x;
            my += ws->pts[i].y;
            cnt++;
        }
    if (cnt < 8) return 0;
    mx /= cnt;
    my /= cnt;
    for (i = 0; i < n; i++) {
        const bc_edge_pt *e = &ws->pts[i];
        int64_t xo, yo;
        if (!e->inlier || e->lv_in <= 0) continue;
        xo = ((int64_t)e->x - mx) / 4096;
        yo = ((int64_t)e->y - my) / 4096;
        sxl += xo * e->lout;
        syl += yo * e->lout;
        sxx += xo * xo;
        syy += yo * yo;
    }
    if (sxx > 0) g[0] = sxl * 16 / sxx;
    if (syy > 0) g[1] = syl * 16 / syy;
    return 1;
}

/* Each ray's radial 80 %-20 % width into wr[0 .. nr), Q16 px, -1 where it
 * has none: lv_in + lv_out less what the gradient g along the sampled axis
 * makes of it (|ramp| < 2^28 Q16 px per DN/px, |g| < 2^24 Q8: < 2^52),
 * times the larger of |dx|, |dy| over |d| of the point from the ellipse
 * centre (the offset < 2^27 Q16, its square < 2^54). */
static void level_widths(const bc_workspace *ws, size_t n, const bc_sphere *s, const int64_t g[2], int32_t *wr,
                         uint32_t nr)
{
    size_t i;
    uint32_t k;
    for (k = 0; k < nr; k++) wr[k] = -1;
    for (i = 0; i < n; i++) {
        const bc_edge_pt *e = &ws->pts[i];
        int64_t dx, dy, d, w, c, sn;
        int horiz;
        if (!e->inlier || e->lv_in <= 0 || e->ray >= nr) continue;
        c = ws->dir_c[e->ray];
        sn = ws->dir_s[e->ray];
        horiz = (c < 0 ? -c : c) >= (sn < 0 ? -sn : sn);
        w = (int64_t)e->lv_in + e->lv_out -
            (((int64_t)e->ramp * (((horiz ? c : sn) >= 0 ? 1 : -1) * g[horiz ? 0 : 1])) >> 8);
        dx = (int64_t)e->x - s->ellipse.cx;
        dy = (int64_t)e->y - s->ellipse.cy;
        dx = dx < 0 ? -dx : dx;
        dy = dy < 0 ? -dy : dy;
        d = (int64_t)bc_isqrt64((uint64_t)(dx * dx) + (uint64_t)(dy * dy));
        if (d <= 0) continue;
        if (w < 0) w = 0;
        wr[e->ray] = (int32_t)(w * (dx > dy ? dx : dy) / d);
    }
}

/* cos 3t and sin 3t from a Q30 direction (4c^3 - 3c, 3s - 4s^3), Q30. */
static void triple(int64_t c, int64_t sn, int64_t *c3, int64_t *s3)
{
    *c3 = 4 * ((((c * c) >> 30) * c) >> 30) - 3 * c;
    *s3 = 3 * sn - 4 * ((((sn * sn) >> 30) * sn) >> 30);
}

/* The variance of one pair's residual d_k = wr[k] - wr[k + half] - 2 (a cos
 * + b sin), Q32 px^2, after the third harmonic (a lamp's width pattern has
 * one; these differences hold only odd harmonics), over np - 4 (the four
 * terms fitted), times the factor by which the correlation of neighbouring
 * pairs (rays share pixels and the smoothing, so the harmonic has fewer
 * independent points than pairs) widens the variance of a mean: the larger
 * of an AR(1) chain's (1 + rho1) / (1 - rho1) and 1 + 2 (rho1 + rho2) from
 * the lag-1 and lag-2 correlations, capped at 16. On flat 11 px discs (rays
 * a pixel apart along the outline, correlated further than an AR(1) chain
 * says) the AR(1) factor alone left E[(h / sigma)^2] / 2 at 1.46 and 1.4 %
 * flagged; with both 1.26 and 0.6 % (more lags change nothing: the rest is
 * the pixel grid's own pattern, deterministic: the 1.21 below). Residuals < 2^22 (Q16),
 * squares and products < 2^44, sums < 2^53; rho Q16; the result < 2^44 x
 * 2^17. */
static uint64_t level_var(const bc_workspace *ws, const int32_t *wr, uint32_t half, int64_t a, int64_t b, uint32_t np)
{
    int64_t s3c = 0, s3s = 0, q3c = 0, q3s = 0, a3, b3, prev[LEVEL_LAGS] = {0}, lag[LEVEL_LAGS] = {0}, rho, f1, f2;
    uint64_t var = 0;
    uint32_t k, j, have = 0; /* consecutive valid pairs before this one, at most LEVEL_LAGS */
    for (k = 0; k < half; k++) {
        int64_t d, c3, s3;
        if (wr[k] < 0 || wr[k + half] < 0) continue;
        triple(ws->dir_c[k], ws->dir_s[k], &c3, &s3);
        d = (int64_t)wr[k] - wr[k + half] - ((2 * (a * ws->dir_c[k] + b * ws->dir_s[k])) >> 30);
        s3c += d * c3;
        s3s += d * s3;
        q3c += (c3 * c3) >> 30;
        q3s += (s3 * s3) >> 30;
    }
    a3 = q3c > 0 ? s3c / q3c : 0;
    b3 = q3s > 0 ? s3s / q3s : 0;
    for (k = 0; k < half; k++) {
        int64_t d, c3, s3;
        if (wr[k] < 0 || wr[k + half] < 0) {
            have = 0;
            continue;
        }
        triple(ws->dir_c[k], ws->dir_s[k], &c3, &s3);
        d = (int64_t)wr[k] - wr[k + half] - ((2 * (a * ws->dir_c[k] + b * ws->dir_s[k])) >> 30) -
            ((a3 * c3 + b3 * s3) >> 30);
        var += (uint64_t)(d * d);
        for (j = 0; j < have; j++) lag[j] += d * prev[j];
        for (j = LEVEL_LAGS - 1u; j > 0; j--) prev[j] = prev[j - 1u];
        prev[0] = d;
        if (have < LEVEL_LAGS) have++;
    }
    if (!var) return 0;
    rho = lag[0] / (int64_t)((var >> 16) + 1u); /* Q16; lag < 2^53: no product to overflow */
    if (rho < 0) rho = 0;
    if (rho > BC_Q16_ONE * 15 / 17) rho = BC_Q16_ONE * 15 / 17; /* (1 + rho) / (1 - rho) <= 16 */
    f1 = (int64_t)BC_Q16_ONE * (BC_Q16_ONE + rho) / (BC_Q16_ONE - rho);
    f2 = BC_Q16_ONE;
    for (j = 0; j < LEVEL_LAGS; j++) f2 += 2 * (lag[j] / (int64_t)((var >> 16) + 1u));
    if (f2 > f1) f1 = f2;
    if (f1 > 16 * (int64_t)BC_Q16_ONE) f1 = 16 * (int64_t)BC_Q16_ONE;
    var /= np > 8u ? np - 4u : np;
    /* and 1.21 (the 1 sigma 1.1 x): what the pixel grid's own pattern leaves in the harmonic beyond what
     * its residuals show (E[(h / sigma)^2] / 2 at 1.10-1.28 on flat discs of 11-33 px without it) */
    return var * (uint64_t)f1 / BC_Q16_ONE * 121u / 100u;
}

void bc_levels(bc_workspace *ws, size_t n, bc_sphere *s)
{
    int32_t *wr = ws->resid; /* radial width per ray */
    uint32_t nr = s->rays, half = nr / 2u, k, np = 0;
    int64_t sdc = 0, sds = 0, scc = 0, sss = 0, a, b, g[2], sig, lim;
    if (nr < 16u || nr > BC_MAX_EDGE_POINTS || !bg_gradient(ws, n, g)) return;
    level_widths(ws, n, s, g, wr, nr);
    for (k = 0; k < half; k++) {
        int64_t d, c = ws->dir_c[k], sn = ws->dir_s[k];
        if (wr[k] < 0 || wr[k + half] < 0) continue;
        d = (int64_t)wr[k] - wr[k + half];
        sdc += d * c;
        sds += d * sn;
        scc += (c * c) >> 30;
        sss += (sn * sn) >> 30;
        np++;
    }
    if (np < 8u || scc <= 0 || sss <= 0) return;
    a = sdc / (2 * scc);
    b = sds / (2 * sss);
    s->level_shift[0] = (bc_q16_t)a;
    s->level_shift[1] = (bc_q16_t)b;
    /* a term's 1 sigma: sqrt(var / (4 sum c^2)), sum c^2 in points */
    sig = (int64_t)bc_isqrt64(level_var(ws, wr, half, a, b, np) / (4u * ((uint64_t)(scc >> 30) + 1u)));
    s->level_noise = (bc_q16_t)sig;
    lim = 4 * sig > LEVEL_FLOOR_Q16 ? 4 * sig : LEVEL_FLOOR_Q16;
    if (a * a + b * b > lim * lim) s->flags |= BC_FLAG_SHADED;
}

/* Self-check: the outline RMS that noise explains. A crossing on the smoothed
 * profile moves by 0.72 sigma / slope (smoothing weights and plateau means,
 * docs/core.md), slope = grad / 512 DN/px (grad is DN Q8 per 2 px); sigma =
 * 1.048 x the median adjacent-pixel difference outside. pred = 0.72 * 1.048
 * * 512 * med(dn) / med(grad) = 386 med(dn) / med(grad) px, Q16: dn < 2^16,
 * so 386 dn 2^16 < 2^41. MODEL_MISMATCH beyond 3 pred + 0.03 px: blur, an
 * unmodelled edge (shading, an occluder's shadow, a non-sphere). */
void bc_self_check(bc_workspace *ws, size_t n, bc_sphere *s)
{
    size_t i, k = 0;
    int32_t mdn, mg;
    int64_t pred;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier) ws->scratch[k++] = ws->pts[i].dn;
    if (k < 5) return;
    mdn = bc_select_i32(ws->scratch, k, k / 2);
    k = 0;
    for (i = 0; i < n; i++)
        if (ws->pts[i].inlier) ws->scratch[k++] = ws->pts[i].grad;
    mg = bc_select_i32(ws->scratch, k, k / 2);
    if (mg <= 0) return;
    pred = ((int64_t)386 * mdn * BC_Q16_ONE) / mg;
    if (pred > INT32_MAX) pred = INT32_MAX;
    s->fit_pred_px = (bc_q16_t)pred;
    if ((int64_t)s->fit_rms_px > 3 * pred + BC_Q16_ONE * 3 / 100) s->flags |= BC_FLAG_MODEL_MISMATCH;
}
