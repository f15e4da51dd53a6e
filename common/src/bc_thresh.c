/*
 * Stage 1, the thresholds (bc_find_blobs, bc_blobs.c): the frame's noise,
 * Otsu's split, the polarity, and the global and per-tile thresholds of both
 * polarities. Internal to the core (bc_thresh.h).
 *
 * Scaling and overflow: the Otsu histogram samples every BC_HIST_STEP-th pixel
 * of every BC_HIST_STEP-th row: at most (8192/4)^2 = 2^22 samples, so bin
 * counts and sums (count * 255 < 2^30) fit in uint32; the between-class
 * variance uses int64 (see bc_otsu). The rest is stated where it is done.
 */
#include <string.h>

#include "ballcal/bc_core.h"
#include "bc_thresh.h"

int bc_otsu(const uint32_t hist[256], uint32_t *t_out, uint32_t *mean_lo, uint32_t *mean_hi)
{
    /* Between-class variance wB * wF * (mB - mF)^2 with the means in Q8.
     * total < 2^22 so wB * wF <= total^2 / 4 < 2^44; it is taken >> sw,
     * the smallest shift that brings total^2 under 2^28 (sw = 0 for small
     * ROIs, whose products would otherwise vanish: a 160 x 120 frame has
     * only 300 samples); (mB - mF)^2 < 2^32, taken >> 4 (< 2^28): the
     * criterion is < 2^56 at one common scale for every t. */
    uint64_t total = 0, sum = 0, wb = 0, sb = 0, best = 0;
    uint32_t t, bt = 0, sw = 0;
    int found = 0;
    for (t = 0; t < 256; t++) {
        total += hist[t];
        sum += (uint64_t)t * hist[t];
    }
    if (total == 0) return BC_ERR_TOO_FEW;
    while (sw < 16u && ((total * total) >> sw) >= (1ull << 28)) sw++;
    for (t = 0; t < 255; t++) {
        uint64_t wf, mb, mf, d, crit;
        wb += hist[t];
        sb += (uint64_t)t * hist[t];
        if (wb == 0) continue;
        wf = total - wb;
        if (wf == 0) break;
        mb = (sb << 8) / wb;
        mf = ((sum - sb) << 8) / wf;
        d = mf > mb ? mf - mb : mb - mf;
        crit = ((wb * wf) >> sw) * ((d * d) >> 4);
        if (!found || crit > best) {
            best = crit;
            bt = t;
            found = 1;
        }
    }
    if (!found) return BC_ERR_DEGENERATE;
    *t_out = bt;
    if (mean_lo || mean_hi) {
        uint64_t w0 = 0, s0 = 0;
        for (t = 0; t <= bt; t++) {
            w0 += hist[t];
            s0 += (uint64_t)t * hist[t];
        }
        if (mean_lo) *mean_lo = w0 ? (uint32_t)(s0 / w0) : 0;
        if (mean_hi) *mean_hi = total > w0 ? (uint32_t)((sum - s0) / (total - w0)) : 255;
    }
    return BC_OK;
}

/* Noise model (issue 35). Detection asks of a region that it stands out of
 * its local background by many times the pixel noise, not that it wins a
 * histogram split (which, when spheres cover a small share of the frame,
 * splits the background's noise instead).
 *
 * Noise: the median m of |v(x+1, y) - v(x, y)| over the sparse samples. For
 * Gaussian noise of sigma s the difference has sigma s sqrt 2 and its
 * absolute value the median 0.6745 s sqrt 2 = 0.9539 s, so s = m / 0.9539.
 * Object edges and shading are a minority of neighbour pairs while objects
 * cover under about half the frame; blur leaves white noise white (it acts
 * before the noise), and correlated noise reads low (K below has margin).
 *
 * Quantiles are interpolated within their bin: for data at 8 bits bin m holds
 * the integer m, i.e. noise-continuous values in [m - 1/2, m + 1/2) (bin 0 of
 * an absolute difference [0, 1/2)); for deeper data the 8-bit bins are
 * floors, [m, m + 1). So 0.5 DN of noise on 8-bit data is measured rather
 * than rounded to 0 or 1.
 *
 * Scaling and overflow: counts < 2^22, (count << 8) < 2^30; quantiles and
 * sigma are Q8 at 8-bit scale (< 2^16); the differences' histogram at frame
 * DN holds |d| <= 255, the 8-bit one |d| >> shift. */
#define NOISE_K BC_NOISE_K
#define NOISE_FLOOR_Q8 (BC_NOISE_FLOOR << 8)
#define OTSU_NOISE_SEP 4u /* Otsu's classes closer than 4 sigma split noise, not objects */

/* The `want`-th sample's position (0-based) in a 256-bin histogram, Q8 bin units. exact: the data's
 * values are the bins (8-bit), else the bins are floors; folded: bin 0 holds [0, 1/2) (|d|). */
static uint32_t hist_quantile_q8(const uint32_t *h, uint64_t want, int exact, int folded)
{
    uint64_t below = 0;
    uint32_t m, frac;
    for (m = 0; m < 255u && below + h[m] <= want; m++) below += h[m];
    if (!h[m]) return m << 8;
    frac = (uint32_t)(((want - below) << 8) / h[m]); /* < 256 */
    if (!exact) return (m << 8) + frac;
    if (m == 0) return folded ? frac / 2u : 0u;
    return (m << 8) - 128u + frac;
}

/* sigma, Q8 DN at 8-bit scale, from ws->dhist; n pairs. */
static uint32_t frame_noise_q8(const bc_workspace *ws, uint64_t n, uint32_t shift)
{
    uint32_t med;
    if (n == 0) return 0;
    /* frame DN while the median is well inside the 255 clip, else the 8-bit scale */
    med = hist_quantile_q8(ws->dhist[0], n / 2u, 1, 1);
    if (med < (128u << 8)) {
        /* med / 0.9539 / 2^shift: 1000 / 954 */
        return (uint32_t)(((uint64_t)med * 1000u / 954u) >> shift);
    }
    med = hist_quantile_q8(ws->dhist[1], n / 2u, shift == 0u, 1);
    return (uint32_t)((uint64_t)med * 1000u / 954u);
}

/* Frame DN threshold (fg: v > t bright, v <= t dark) of a Q8 position at 8-bit scale. */
static uint32_t thr_of_q8(uint32_t q8, int bright, uint32_t shift, uint32_t full)
{
    uint64_t t = bright ? ((uint64_t)q8 << shift) >> 8 : (((uint64_t)q8 << shift) - 1u) >> 8;
    return t > full ? full : (uint32_t)t;
}

/* K sigma of the noise, at least the floor: the step that stands out of a background (Q8 at 8-bit scale). */
static uint32_t k_sigma_q8(uint32_t noise_q8)
{
    uint32_t step = NOISE_K * noise_q8;
    return step < NOISE_FLOOR_Q8 ? NOISE_FLOOR_Q8 : step;
}

/* Threshold (frame DN, foreground v > t bright, v <= t dark) K sigma (at least the floor) beyond a
 * background level, both Q8 at 8-bit scale; `extra_q8` widens the step (a share of the classes' distance).
 * Returns 0 when the step leaves the data's range (nothing can be foreground). */
static int noise_step(uint32_t level_q8, uint32_t noise_q8, uint32_t extra_q8, int bright, uint32_t shift,
                      uint32_t full, uint32_t *thr)
{
    uint32_t step = k_sigma_q8(noise_q8);
    if (extra_q8 > step) step = extra_q8;
    if (bright ? (((uint64_t)(level_q8 + step) << shift) >> 8) >= full : level_q8 <= step) return 0;
    *thr = thr_of_q8(bright ? level_q8 + step : level_q8 - step, bright, shift, full);
    return 1;
}

/* The Q8 threshold position (8-bit scale) a tile gets from its background
 * level `lvl` (a 25th/75th percentile bin, bright/dark) and its histogram
 * split `t8` (foreground: bin > t8): the background's median (the percentile
 * plus 0.674 sigma of Gaussian noise) and a step of K sigma, or half the way
 * to the split when that is further: the split of bright classes is half way
 * to them, so a region a quarter as bright as the brightest is still found,
 * and every edge is then measured at its own mid-level (bc_ray_edge). */
static uint32_t tile_step_q8(uint32_t lvl, uint32_t t8, uint32_t noise_q8, int bright, uint32_t exact)
{
    uint32_t step = k_sigma_q8(noise_q8), off = (noise_q8 * 690u) >> 10; /* 0.674 sigma */
    uint32_t level = (lvl << 8) + (exact ? 0u : 128u), split = ((t8 + 1u) << 8) - (exact ? 128u : 0u), v;
    if (bright) {
        level += off;
        if (split > level && (split - level) / 2u > step) step = (split - level) / 2u;
        v = level + step;
    } else {
        level = level > off ? level - off : 0u;
        if (level > split && (level - split) / 2u > step) step = (level - split) / 2u;
        v = level > step ? level - step : 0u;
    }
    return v < 1u ? 1u : v > 0xFFFEu ? 0xFFFEu : v;
}

/* Fills the tiles marked 0xFFFF from their 4-neighbours, growing inwards
 * (BC_TILES passes reach every tile); values < 0xFFFF. */
static void fill_tiles(uint32_t *q)
{
    uint32_t pass, k;
    for (pass = 0; pass < BC_TILES; pass++) {
        uint32_t tx, ty, missing = 0;
        for (ty = 0; ty < BC_TILES; ty++)
            for (tx = 0; tx < BC_TILES; tx++) {
                uint32_t sum = 0, m = 0, i = ty * BC_TILES + tx;
                if (q[i] != 0xFFFFu) continue;
                if (tx > 0 && q[i - 1u] < 0xFFFFu) sum += q[i - 1u], m++;
                if (tx + 1u < BC_TILES && q[i + 1u] < 0xFFFFu) sum += q[i + 1u], m++;
                if (ty > 0 && q[i - BC_TILES] < 0xFFFFu) sum += q[i - BC_TILES], m++;
                if (ty + 1u < BC_TILES && q[i + BC_TILES] < 0xFFFFu) sum += q[i + BC_TILES], m++;
                if (m)
                    q[i] = 0x10000u + sum / m; /* filled this pass: not a source yet */
                else
                    missing++;
            }
        for (k = 0; k < BC_TILES * BC_TILES; k++)
            if (q[k] > 0xFFFFu) q[k] -= 0x10000u;
        if (!missing) break;
    }
}

/* Per-tile thresholds from Q8 positions q[] (0xFFFF: none, the global one), used when some tile's
 * differs from the global threshold by more than `margin` frame DN. */
static void set_tiles(bc_workspace *ws, uint32_t *q, uint32_t margin, uint32_t shift, uint32_t full)
{
    uint32_t k, use = 0;
    int bright = ws->polarity == BC_POL_BRIGHT;
    fill_tiles(q);
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        uint32_t v = q[k] == 0xFFFFu ? ws->threshold : thr_of_q8(q[k], bright, shift, full);
        ws->tile_thr[k] = v;
        if ((v > ws->threshold ? v - ws->threshold : ws->threshold - v) > margin) use = 1;
    }
    if (!use) {
        for (k = 0; k < BC_TILES * BC_TILES; k++) ws->tile_thr[k] = ws->threshold;
        return;
    }
    ws->local = 1;
}

/* Local thresholds for an uneven background (a vignetted backlight, an
 * illumination gradient): light falls off multiplicatively, so each tile's
 * samples are divided by its background level over the frame's, Otsu runs on
 * that flattened histogram, and a tile's split is the flattened one scaled
 * back by its level; its threshold is then the noise step from its own
 * background (tile_step_q8). A tile's background level is the 25th (bright
 * spheres on a dark background) or 75th percentile of its samples, which
 * holds while spheres cover under three quarters of it; the frame's is the
 * median of the tiles' on the background's side of the frame's split. A tile whose level is outside 0.25-4
 * times the frame's is mostly sphere (or clipped) and takes the mean of its neighbours' thresholds, so a
 * large sphere stays whole. Used only when some tile's threshold differs from the global one by more than 1/8
 * of the class distance: frames with an even background keep the global threshold exactly. 8-bit histogram
 * domain (levels < 256, products < 2^16; the flattened histogram's counts are the sparse samples', < 2^22);
 * thresholds as Q8 positions (< 2^16), then at frame bits. Counts per tile < 2^16. */
static void local_thresholds(bc_workspace *ws, uint32_t t, uint32_t shift, uint32_t full)
{
    uint32_t k, v, nv = 0, ref, t2, mlo, mhi;
    uint32_t lvl[BC_TILES * BC_TILES], q[BC_TILES * BC_TILES];
    int32_t sorted[BC_TILES * BC_TILES];
    int bright = ws->polarity == BC_POL_BRIGHT;
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        uint32_t n = 0, c = 0, want;
        lvl[k] = 0xFFFFu; /* no samples */
        for (v = 0; v < 256u; v++) n += ws->tile_hist[k][v];
        if (n < 8u) continue;
        want = bright ? n / 4u : n - n / 4u;
        for (v = 0; v < 256u; v++) {
            c += ws->tile_hist[k][v];
            if (c > want) break;
        }
        lvl[k] = v > 255u ? 255u : v;
        /* the frame's level from the tiles on the background's side of the frame's split (the others
         * are mostly sphere, or deep in a vignette) */
        if (bright ? lvl[k] <= t : lvl[k] > t) sorted[nv++] = (int32_t)lvl[k];
    }
    if (nv == 0) return;
    ref = (uint32_t)bc_select_i32(sorted, nv, nv / 2u);
    if (ref == 0) return;
    /* a background 0.25-4 x the frame's is light falling off; beyond, the
     * tile is mostly sphere (or clipped): it takes its neighbours' */
    for (k = 0; k < BC_TILES * BC_TILES; k++)
        if (lvl[k] == 0xFFFFu || lvl[k] * 4u < ref || lvl[k] > ref * 4u || (bright ? lvl[k] > t : lvl[k] <= t))
            lvl[k] = 0xFFFFu; /* ... or its background's percentile is on the spheres' side of the split */
    /* Otsu again on the samples with each tile's light divided out: the
     * flattened frame's threshold and classes (ws->hist is free by now) */
    bc_memset(ws->hist, 0, sizeof ws->hist);
    for (k = 0; k < BC_TILES * BC_TILES; k++)
        for (v = 0; v < 256u; v++) {
            uint32_t b = lvl[k] == 0xFFFFu ? v : (v * ref + lvl[k] / 2u) / lvl[k];
            ws->hist[b > 255u ? 255u : b] += ws->tile_hist[k][v];
        }
    if (bc_otsu(ws->hist, &t2, &mlo, &mhi) || mhi <= mlo) return;
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        uint32_t t8;
        q[k] = 0xFFFFu;
        if (lvl[k] == 0xFFFFu) continue;
        t8 = (t2 * lvl[k] + ref / 2u) / ref;
        t8 = t8 < 1u ? 1u : t8 > 254u ? 254u : t8;
        q[k] = tile_step_q8(lvl[k], t8, ws->noise_q8, bright, shift == 0u);
    }
    set_tiles(ws, q, ((mhi - mlo) << shift) / 8u, shift, full);
}

/* The tiles' medians (8-bit bins; 0xFFFF: fewer than 8 samples) and the samples more than `step_bins`
 * bins beyond their own tile's median, above (hi) and below (lo): objects stand out of their local
 * background, a vignette or a gradient does not. */
static void tile_medians(const bc_workspace *ws, uint32_t step_bins, uint32_t *med, uint64_t *hi,
                         uint64_t *lo)
{
    uint32_t k, v;
    *hi = *lo = 0;
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        const uint16_t *h = ws->tile_hist[k];
        uint32_t n = 0, c = 0;
        med[k] = 0xFFFFu;
        for (v = 0; v < 256u; v++) n += h[v];
        if (n < 8u) continue;
        for (v = 0; v < 256u; v++) {
            c += h[v];
            if (c > n / 2u) break;
        }
        med[k] = v > 255u ? 255u : v;
        for (v = 0; v < 256u; v++) {
            if (v > med[k] + step_bins) *hi += h[v];
            if (v + step_bins < med[k]) *lo += h[v];
        }
    }
}

/* Otsu's split t (classes sep bins apart) is the background's own variation (a vignette, a gradient) when
 * the tiles' medians cross it between neighbours, and every crossing is gradual (a step under 3/4 of the
 * classes' distance: a strong vignette's steps reach half of it); a large sphere's edge crosses it in one
 * step of about the whole distance, and small objects leave every tile's median on the background's side;
 * a near one may hold half a tile, whose median then stands alone beyond t (an island, below). */
static int split_is_background(const uint32_t *med, uint32_t t, uint32_t sep)
{
    uint32_t tx, ty, crossings = 0;
    for (ty = 0; ty < BC_TILES; ty++)
        for (tx = 0; tx < BC_TILES; tx++) {
            uint32_t k = ty * BC_TILES + tx, d;
            for (d = 0; d < 2u; d++) {
                uint32_t k2 = d ? k + BC_TILES : k + 1u, a, b;
                if (d ? ty + 1u >= BC_TILES : tx + 1u >= BC_TILES) continue;
                if (med[k] == 0xFFFFu || med[k2] == 0xFFFFu) continue;
                a = med[k] < med[k2] ? med[k] : med[k2];
                b = med[k] < med[k2] ? med[k2] : med[k];
                if (a > t || b <= t) continue;
                if ((b - a) * 4u > sep * 3u) return 0; /* abrupt: an object's edge */
                crossings++;
            }
            /* An island: a tile on one side of t whose every neighbour is on the other by more than half
             * the classes' distance is an object covering half of that tile (a near sphere's median among
             * the background's: 72 against 28 with the classes 68 apart), not a vignette's peak. */
            if (med[k] != 0xFFFFu) {
                int hi = med[k] > t, island = 0, n;
                for (n = 0; n < 4; n++) {
                    int nx = (int)tx + (n == 0 ? -1 : n == 1 ? 1 : 0), ny = (int)ty + (n == 2 ? -1 : n == 3 ? 1 : 0);
                    uint32_t m2, dd;
                    if (nx < 0 || ny < 0 || nx >= (int)BC_TILES || ny >= (int)BC_TILES) continue;
                    m2 = med[(uint32_t)ny * BC_TILES + (uint32_t)nx];
                    if (m2 == 0xFFFFu) continue;
                    dd = m2 > med[k] ? m2 - med[k] : med[k] - m2;
                    if ((m2 > t) == hi || dd * 2u <= sep) {
                        island = 0;
                        break;
                    }
                    island = 1;
                }
                if (island) return 0;
            }
        }
    return crossings > 0;
}

/* Each tile's threshold position (Q8, 8-bit scale; 0xFFFF: the tile has no samples) for objects of one
 * polarity when the frame is judged by its noise: each tile's median is its background (objects cover a
 * small share of every tile), its threshold K sigma beyond, and half the largest step to a neighbour's
 * median further (the background's variation inside the tile). A threshold beyond the data's range is
 * clamped to it, or with `none` set 0 (nothing in the tile can be foreground). Q8 positions < 2^16
 * (medians < 256, steps < 2^16). */
static void noise_tile_q8(const bc_workspace *ws, const uint32_t *med, int bright, uint32_t shift, int none,
                          uint32_t *q)
{
    uint32_t k, step = k_sigma_q8(ws->noise_q8);
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        uint32_t level, tx = k % BC_TILES, ty = k / BC_TILES, slope = 0, st, j, v;
        const uint32_t nb[4] = {tx ? k - 1u : k, tx + 1u < BC_TILES ? k + 1u : k, ty ? k - BC_TILES : k,
                                ty + 1u < BC_TILES ? k + BC_TILES : k};
        q[k] = 0xFFFFu;
        if (med[k] == 0xFFFFu) continue;
        /* the background varies inside a tile by about half the step to its neighbours (a gradient,
         * a vignette): the threshold keeps that far from it too */
        for (j = 0; j < 4u; j++)
            if (med[nb[j]] != 0xFFFFu) {
                uint32_t d = med[nb[j]] > med[k] ? med[nb[j]] - med[k] : med[k] - med[nb[j]];
                if (d > slope) slope = d;
            }
        st = step + (slope << 7);
        level = (med[k] << 8) + (shift ? 128u : 0u);
        v = bright ? level + st : level > st ? level - st : 0u;
        q[k] = v < 1u ? (none ? 0u : 1u) : v > 0xFFFEu ? (none ? 0u : 0xFFFEu) : v;
    }
}

/* Local thresholds when the frame has no two classes (spheres are a small share of it, or dim, or the
 * classes were a vignette's): noise_tile_q8, used when some tile's differs from the global one by more
 * than K sigma / 2 (a gradient, a vignette). */
static void noise_tiles(bc_workspace *ws, const uint32_t *med, uint32_t shift, uint32_t full)
{
    uint32_t q[BC_TILES * BC_TILES];
    noise_tile_q8(ws, med, ws->polarity == BC_POL_BRIGHT, shift, 0, q);
    set_tiles(ws, q, (k_sigma_q8(ws->noise_q8) << shift) >> 9, shift, full);
}

/* Tile k's sparse samples in the 8-bit bins lo..hi (inclusive; hi clamped to 255; none when lo > hi), < 2^16. */
static uint32_t tile_count(const bc_workspace *ws, uint32_t k, uint32_t lo, uint32_t hi)
{
    uint32_t v, n = 0;
    for (v = lo; v <= hi && v < 256u; v++) n += ws->tile_hist[k][v];
    return n;
}

/* Tile thresholds (frame DN; BC_THR_NONE where nothing can be foreground) for objects of one polarity from
 * the tiles' medians: noise_tile_q8, each tile taking the most cautious of its 3 x 3 neighbourhood's (a tile
 * mostly covered by a large sphere has the sphere's level for its median, and the background beside the
 * sphere would stand out of it; a neighbour's median is the background's). Returns 0 when no tile has
 * samples. */
static int cautious_tiles(const bc_workspace *ws, const uint32_t *med, int bright, uint32_t shift, uint32_t full,
                          uint32_t *thr)
{
    uint32_t k, q[BC_TILES * BC_TILES];
    noise_tile_q8(ws, med, bright, shift, 1, q);
    fill_tiles(q);
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        uint32_t t, c = q[k], tx = k % BC_TILES, ty = k / BC_TILES, i, j;
        if (c == 0xFFFFu) return 0; /* no tile has samples */
        for (j = ty ? ty - 1u : 0u; j <= ty + 1u && j < BC_TILES; j++)
            for (i = tx ? tx - 1u : 0u; i <= tx + 1u && i < BC_TILES; i++) {
                uint32_t n = q[j * BC_TILES + i];
                if (c && (n == 0u || (bright ? n > c : n < c))) c = n; /* 0: nothing can be foreground */
            }
        t = c ? thr_of_q8(c, bright, shift, full) : BC_THR_NONE;
        if (bright && t >= full) t = BC_THR_NONE;
        thr[k] = t;
    }
    return 1;
}

/* The other polarity's thresholds (ws->tile_thr2): cautious_tiles on that side, in every frame (two classes
 * or one: a dark sphere in front of a bright panel stands out of the panel's median, not of the frame's
 * classes). Returns the sparse samples beyond them (8-bit bins strictly beyond the threshold's): none, and
 * the other polarity is not searched. Counts < 2^22. */
static uint32_t other_tiles(bc_workspace *ws, const uint32_t *med, uint32_t shift, uint32_t full)
{
    uint32_t k, beyond = 0;
    const int bright = ws->polarity != BC_POL_BRIGHT;
    if (!cautious_tiles(ws, med, bright, shift, full, ws->tile_thr2)) return 0;
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        const uint32_t t = ws->tile_thr2[k], b = t >> shift;
        if (t == BC_THR_NONE) continue;
        if (bright)
            beyond += tile_count(ws, k, b + 1u, 255u);
        else if (b)
            beyond += tile_count(ws, k, 0u, b - 1u);
    }
    return beyond;
}

/* The dim thresholds (ws->tile_thr3): cautious_tiles on the frame's own side. With two classes the frame's
 * threshold lies a quarter of the way to the bright class, and an object a tenth as bright as the brightest
 * (or beside a bright panel) is below it. Returns whether a 2 x 2 block of sparse samples (8 px apart)
 * lies between the two thresholds: a plateau that only the dim ones find, at least 11 px across (a sphere
 * of 7-8 px radius and up; the blur's skirt around a brighter object, a few px wide, holds no such block),
 * and the dim pass runs (ws->dim). The previous sample row's in-between marks: 1 byte a sample, at most
 * BC_MAX_WIDTH / BC_HIST_STEP = 1024; a row of tiles none of which can hold a dim object is skipped. */
static int dim_tiles(const bc_frame *f, bc_workspace *ws, const uint32_t roi[4], const uint32_t *med, uint32_t shift,
                     uint32_t full)
{
    uint32_t x, y, k, any = 0;
    uint8_t above[BC_MAX_WIDTH / BC_HIST_STEP + 1u], scan[BC_TILES * BC_TILES];
    const int bright = ws->polarity == BC_POL_BRIGHT;
    if (!cautious_tiles(ws, med, bright, shift, full, ws->tile_thr3)) return 0;
    bc_memset(scan, 1, sizeof scan);
    /* a tile whose dim threshold is no lower than its own holds nothing in between; one whose sparse samples
     * (its histogram, 8-bit bins, counted inclusively) have none in between is not scanned (it holds no
     * dim object) */
    for (k = 0; k < BC_TILES * BC_TILES; k++) {
        const uint32_t lo = ws->tile_thr3[k], hi = ws->local ? ws->tile_thr[k] : ws->threshold;
        if (lo == BC_THR_NONE || (bright ? lo >= hi : lo <= hi)) {
            ws->tile_thr3[k] = BC_THR_NONE;
            continue;
        }
        if (tile_count(ws, k, (bright ? lo : hi) >> shift, (bright ? hi : lo) >> shift)) any = 1;
        else scan[k] = 0;
    }
    if (!any) return 0;
    bc_memset(above, 0, sizeof above);
    for (y = roi[1]; y < roi[3]; y += BC_HIST_STEP) {
        uint32_t left = 0, c = 0, ty = (y - ws->tile_y0) / ws->tile_h, tx = 0, xnext = ws->tile_x0 + ws->tile_w;
        const uint32_t *t3, *t1;
        const uint8_t *sc;
        if (ty >= BC_TILES) ty = BC_TILES - 1u;
        t3 = &ws->tile_thr3[ty * BC_TILES];
        t1 = &ws->tile_thr[ty * BC_TILES];
        sc = &scan[ty * BC_TILES];
        k = 0;
        while (k < BC_TILES && !(sc[k] && t3[k] != BC_THR_NONE)) k++;
        if (k == BC_TILES) { /* no tile of this row can hold a dim object */
            bc_memset(above, 0, sizeof above);
            continue;
        }
        for (x = roi[0]; x < roi[2]; x += BC_HIST_STEP, c++) {
            uint32_t v, band = 0, lo, hi;
            while (x >= xnext && tx + 1u < BC_TILES) {
                tx++;
                xnext += ws->tile_w;
            }
            lo = t3[tx];
            if (sc[tx] && lo != BC_THR_NONE) {
                hi = ws->local ? t1[tx] : ws->threshold;
                v = bc_frame_px(f, x, y);
                band = bright ? (v > lo && v <= hi) : (v <= lo && v > hi);
            }
            if (band && left && above[c] && c && above[c - 1u]) {
                ws->dim = 1;
                return 1;
            }
            /* this row's sample left of this one replaces the one above it, now read */
            if (c) above[c - 1u] = (uint8_t)left;
            left = band;
        }
        if (c) above[c - 1u] = (uint8_t)left;
    }
    return 0;
}

void bc_roi_of(const bc_frame *f, const bc_params *p, uint32_t r[4])
{
    if (p->det.roi[2] || p->det.roi[3]) {
        r[0] = p->det.roi[0];
        r[1] = p->det.roi[1];
        r[2] = p->det.roi[2] < f->width ? p->det.roi[2] : f->width;
        r[3] = p->det.roi[3] < f->height ? p->det.roi[3] : f->height;
        if (r[0] >= r[2]) r[0] = r[2] ? r[2] - 1 : 0;
        if (r[1] >= r[3]) r[1] = r[3] ? r[3] - 1 : 0;
    } else {
        r[0] = 0;
        r[1] = 0;
        r[2] = f->width;
        r[3] = f->height;
    }
}

int bc_set_thresholds(const bc_frame *f, const bc_params *p, bc_workspace *ws, const uint32_t roi[4], uint32_t *xm,
                      uint32_t *tt)
{
    uint32_t x, y, t, mlo = 0, mhi = 0, full = (f->bits == 8) ? 255u : 65535u, shift = (uint32_t)f->bits - 8u, i;
    uint64_t above = 0, below = 0, npairs = 0, thi = 0, tlo = 0;
    uint32_t med[BC_TILES * BC_TILES];
    int pol, err, two_classes = 0;

    /* Threshold: a sparse histogram of the top 8 significant bits (the frame's and per tile), and the
     * differences of horizontal neighbours for the noise. */
    bc_memset(ws->hist, 0, sizeof ws->hist);
    bc_memset(ws->tile_hist, 0, sizeof ws->tile_hist);
    bc_memset(ws->dhist, 0, sizeof ws->dhist);
    ws->local = 0;
    ws->tile_x0 = roi[0];
    ws->tile_y0 = roi[1];
    ws->tile_w = (roi[2] - roi[0] + BC_TILES - 1u) / BC_TILES;
    ws->tile_h = (roi[3] - roi[1] + BC_TILES - 1u) / BC_TILES;
    for (y = roi[1]; y < roi[3]; y += BC_HIST_STEP) {
        uint16_t *th = ws->tile_hist[(size_t)((y - roi[1]) / ws->tile_h) * BC_TILES];
        for (x = roi[0]; x < roi[2]; x += BC_HIST_STEP) {
            uint32_t v = bc_frame_px(f, x, y), b = v >> shift;
            if (b > 255u) b = 255u;
            ws->hist[b]++;
            th[((x - roi[0]) / ws->tile_w) * 256u + b]++;
            if (x + 1u < roi[2]) {
                uint32_t w = bc_frame_px(f, x + 1u, y), d = w > v ? w - v : v - w;
                ws->dhist[0][d > 255u ? 255u : d]++;
                d >>= shift;
                ws->dhist[1][d > 255u ? 255u : d]++;
                npairs++;
            }
        }
    }
    ws->noise_q8 = frame_noise_q8(ws, npairs, shift);
    if (p->det.threshold) {
        ws->threshold = p->det.threshold;
        t = p->det.threshold >> shift;
    } else {
        err = bc_otsu(ws->hist, &t, &mlo, &mhi);
        if (err == BC_ERR_DEGENERATE || err == BC_ERR_TOO_FEW) {
            /* one grey level everywhere (blank or saturated): nothing to find */
            ws->flat = 1;
            ws->threshold = full;
            ws->polarity = (uint8_t)(p->det.polarity ? p->det.polarity : BC_POL_BRIGHT);
            return 0;
        }
        if (err) return err;
        ws->threshold = ((t + 1u) << shift) - 1u;
        /* A contrast the user asked for: the two classes must differ by it. */
        if (p->det.min_contrast && mhi - mlo < p->det.min_contrast / 2u + 1u) {
            ws->flat = 1;
            ws->polarity = (uint8_t)(p->det.polarity ? p->det.polarity : BC_POL_BRIGHT);
            return 0; /* nothing measurable: no blobs */
        }
        /* Otsu's classes closer than a few sigma split the background's noise (spheres a small share
         * of the frame, or dim): the frame is judged by its noise alone. */
        two_classes = mhi > mlo && ((mhi - mlo) << 8) >= OTSU_NOISE_SEP * ws->noise_q8 + 256u;
        {
            tile_medians(ws, (k_sigma_q8(ws->noise_q8) + 255u) >> 8, med, &thi, &tlo);
        }
        /* ... or Otsu split a vignette or a gradient of the background from itself */
        if (two_classes && split_is_background(med, t, mhi - mlo)) two_classes = 0;
    }
    pol = p->det.polarity;
    if (p->det.threshold || two_classes) {
        /* Auto polarity: the background is the class that holds the ROI's
         * border (spheres seldom touch it), even when a near sphere fills most
         * of the frame; the area minority decides only a tie. */
        for (x = roi[0]; x < roi[2]; x += 2) {
            above += bc_frame_px(f, x, roi[1]) > ws->threshold;
            above += bc_frame_px(f, x, roi[3] - 1u) > ws->threshold;
            below += 2u;
        }
        for (y = roi[1]; y < roi[3]; y += 2) {
            above += bc_frame_px(f, roi[0], y) > ws->threshold;
            above += bc_frame_px(f, roi[2] - 1u, y) > ws->threshold;
            below += 2u;
        }
        below -= above; /* border samples at or below the threshold */
        if (above == below) {
            above = below = 0;
            for (i = 0; i < 256; i++) {
                if (i <= t)
                    below += ws->hist[i];
                else
                    above += ws->hist[i];
            }
        }
        if (pol == BC_POL_AUTO)
            pol = above <= below ? BC_POL_BRIGHT : BC_POL_DARK;
        else if (!p->det.threshold && pol != (above <= below ? BC_POL_BRIGHT : BC_POL_DARK))
            two_classes = 0; /* the polarity set is the background's side: its objects stand out of the
                              * tiles' medians (dark and bright spheres on grey, the bright ones asked for) */
    }
    if (!p->det.threshold && !two_classes) {
        /* One class: the polarity is the side with samples K sigma from their own tile's median (the
         * local background). */
        if (pol == BC_POL_AUTO) pol = thi >= tlo ? BC_POL_BRIGHT : BC_POL_DARK;
        if ((pol == BC_POL_BRIGHT ? thi : tlo) == 0) {
            ws->flat = 1; /* nothing stands out of the noise */
            ws->polarity = (uint8_t)pol;
            return 0;
        }
    }
    ws->polarity = (uint8_t)pol;
    if (!p->det.threshold) {
        /* The background's level: the median of its class (or of the frame, when it has one class);
         * the threshold K sigma beyond it, or a quarter of the way to the bright class (bright: the
         * split is half way to it). */
        uint64_t n = 0, nb = 0;
        uint32_t level, extra = 0, split = ((t + 1u) << 8) - (shift ? 0u : 128u);
        for (i = 0; i < 256; i++) {
            n += ws->hist[i];
            if (i <= t) nb += ws->hist[i];
        }
        if (!two_classes)
            level = hist_quantile_q8(ws->hist, n / 2u, shift == 0u, 0);
        else if (pol == BC_POL_BRIGHT)
            level = hist_quantile_q8(ws->hist, nb / 2u, shift == 0u, 0);
        else
            level = hist_quantile_q8(ws->hist, nb + (n - nb) / 2u, shift == 0u, 0);
        if (two_classes)
            extra = pol == BC_POL_BRIGHT ? (split > level ? (split - level) / 2u : 0u)
                                         : (level > split ? (level - split) / 2u : 0u);
        if (!noise_step(level, ws->noise_q8, extra, pol == BC_POL_BRIGHT, shift, full, &ws->threshold))
            return 0; /* no value can be foreground */
    }
    if (pol == BC_POL_BRIGHT) {
        *xm = 0;
        *tt = ws->threshold;
    } else {
        *xm = full;
        *tt = full - ws->threshold - 1u;
    }
    if (ws->threshold >= full && pol == BC_POL_BRIGHT) return 0;
    for (i = 0; i < BC_TILES * BC_TILES; i++) ws->tile_thr[i] = ws->threshold;
    if (!p->det.threshold) {
        if (two_classes)
            local_thresholds(ws, t, shift, full);
        else
            noise_tiles(ws, med, shift, full);
        /* objects of the other polarity, where some sample stands out of its tile on that side */
        if (p->det.polarity == BC_POL_AUTO && other_tiles(ws, med, shift, full)) ws->other = 1;
        /* dim objects of the frame's polarity, below a threshold a quarter of the way to the bright class:
         * searched after the first passes (bc_dim_thresholds) */
        if (two_classes) ws->dim = 2u;
    }
    return 1;
}

/* The tiles' histograms again (ws->tile_hist), of the sparse samples outside every object found so far, their
 * boxes widened by BC_DIM_MARGIN px (the blur's skirt): a tile beside a large object (a bright panel, a near
 * sphere) then has its background for its median, not the object's level, and a dim sphere beside it stands
 * out of it. A sample row's excluded columns are marked in one byte per sample (at most BC_MAX_WIDTH /
 * BC_HIST_STEP + 1), from the boxes that meet the row; counts a subset of the first histograms' (< 2^16). */
#define BC_DIM_MARGIN 4u
static void tile_hists_outside(const bc_frame *f, bc_workspace *ws, const uint32_t roi[4], uint32_t shift)
{
    uint8_t out[BC_MAX_WIDTH / BC_HIST_STEP + 1u];
    const uint32_t ncols = (roi[2] - roi[0] + BC_HIST_STEP - 1u) / BC_HIST_STEP;
    uint32_t x, y, j, c;
    bc_memset(ws->tile_hist, 0, sizeof ws->tile_hist);
    for (y = roi[1]; y < roi[3]; y += BC_HIST_STEP) {
        uint16_t *th = ws->tile_hist[(size_t)((y - roi[1]) / ws->tile_h) * BC_TILES];
        bc_memset(out, 0, ncols);
        for (j = 0; j < ws->nfound; j++) {
            const bc_blob_info *o = &ws->found[j];
            uint32_t x0, x1, c0, c1;
            if (y + BC_DIM_MARGIN < o->y0 || y > (uint32_t)o->y1 + BC_DIM_MARGIN) continue;
            x0 = o->x0 > roi[0] + BC_DIM_MARGIN ? o->x0 - BC_DIM_MARGIN : roi[0];
            x1 = (uint32_t)o->x1 + BC_DIM_MARGIN;
            c0 = (x0 - roi[0] + BC_HIST_STEP - 1u) / BC_HIST_STEP; /* the first sample at or after x0 */
            c1 = x1 < roi[2] ? (x1 - roi[0]) / BC_HIST_STEP : ncols - 1u;
            if (c0 <= c1) bc_memset(out + c0, 1, c1 - c0 + 1u);
        }
        for (x = roi[0], c = 0; x < roi[2]; x += BC_HIST_STEP, c++) {
            uint32_t b;
            if (out[c]) continue;
            b = bc_frame_px(f, x, y) >> shift;
            th[((x - roi[0]) / ws->tile_w) * 256u + (b > 255u ? 255u : b)]++;
        }
    }
}

int bc_dim_thresholds(const bc_frame *f, bc_workspace *ws, const uint32_t roi[4])
{
    uint32_t med[BC_TILES * BC_TILES], shift = (uint32_t)f->bits - 8u, full = (f->bits == 8) ? 255u : 65535u;
    uint64_t thi, tlo;
    if (ws->dim != 2u) return 0;
    ws->dim = 0;
    tile_hists_outside(f, ws, roi, shift);
    tile_medians(ws, (k_sigma_q8(ws->noise_q8) + 255u) >> 8, med, &thi, &tlo);
    return dim_tiles(f, ws, roi, med, shift, full);
}

/* A hole's threshold (bc_find_blobs' hole pass): the level of object o's own samples (every
 * BC_HOLE_STEP-th pixel of every BC_HOLE_STEP-th row of its box that is its foreground; ws->hist, 8-bit
 * bins), its median m, and a step beyond it towards the other polarity of K sigma of the frame's noise, or
 * twice the distance from m to the samples' quartile on that side when that is further (the object's own
 * shading and gradient: a panel lit from one side). Returns 0 when the object has fewer than 64 samples or
 * the step leaves the data's range. Counts < 2^22 (a box of at most 2^26 px over 16), Q8 < 2^16. */
#define BC_HOLE_STEP 4u
int bc_hole_threshold(const bc_frame *f, bc_workspace *ws, const bc_blob_info *o, uint32_t *thr)
{
    uint32_t x, y, v, shift = (uint32_t)f->bits - 8u, full = (f->bits == 8) ? 255u : 65535u, n = 0, c;
    uint32_t m, q, step;
    const int hole_bright = BC_POL_OF(o->polarity) == BC_POL_DARK;
    bc_memset(ws->hist, 0, sizeof ws->hist);
    for (y = o->y0; y <= o->y1; y += BC_HOLE_STEP)
        for (x = o->x0; x <= o->x1; x += BC_HOLE_STEP) {
            v = bc_frame_px(f, x, y);
            if (!bc_is_fg_pol(ws, v, (int32_t)x, (int32_t)y, o->polarity)) continue;
            v >>= shift;
            ws->hist[v > 255u ? 255u : v]++;
            n++;
        }
    if (n < 64u) return 0;
    m = hist_quantile_q8(ws->hist, n / 2u, shift == 0u, 0);
    q = hist_quantile_q8(ws->hist, hole_bright ? n - n / 10u : n / 10u, shift == 0u, 0);
    c = k_sigma_q8(ws->noise_q8);
    step = c + (m > q ? m - q : q - m);
    return noise_step(m, ws->noise_q8, step, hole_bright, shift, full, thr);
}

