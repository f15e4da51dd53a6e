/* Render a scene with ground truth and run the core on it (tests only). */
#ifndef BALLCAL_TEST_RENDER_UTIL_H
#define BALLCAL_TEST_RENDER_UTIL_H

#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_core.h"
#include "bc_render.h"

typedef struct tr_frame {
    bc_frame f;
    void *buf;
} tr_frame;

static inline void tr_render(const bcr_scene *s, tr_frame *out)
{
    size_t n = (size_t)s->cam.width * (size_t)s->cam.height, i;
    uint16_t *px = malloc(n * sizeof *px);
    double *work = malloc(2 * n * sizeof *work);
    if (!px || !work) abort();
    if (bcr_render(s, px, work)) abort();
    free(work);
    out->f.width = (uint32_t)s->cam.width;
    out->f.height = (uint32_t)s->cam.height;
    out->f.bits = (uint8_t)s->bits;
    if (s->bits == 8) {
        uint8_t *b = malloc(n);
        if (!b) abort();
        for (i = 0; i < n; i++) b[i] = (uint8_t)px[i];
        free(px);
        out->buf = b;
        out->f.stride = out->f.width;
    } else {
        out->buf = px;
        out->f.stride = out->f.width * 2;
    }
    out->f.data = out->buf;
}

static inline void tr_params(const bcr_scene *s, bc_params *p, int correction)
{
    int k;
    bc_params_default(p);
    p->correction = (uint8_t)correction;
    p->has_camera = 1;
    p->cam.fx = (bc_q16_t)llround(s->cam.fx * 65536);
    p->cam.fy = (bc_q16_t)llround(s->cam.fy * 65536);
    p->cam.cx = (bc_q16_t)llround(s->cam.cx * 65536);
    p->cam.cy = (bc_q16_t)llround(s->cam.cy * 65536);
    for (k = 0; k < 5; k++) p->cam.dist[k] = (bc_q28_t)llround(s->cam.dist[k] * 268435456.0);
}

/* Place a sphere of radius r_mm so that its centre images at (u, v) in the
 * distorted frame, at depth z. */
static inline void tr_place(bcr_scene *s, double u, double v, double z, double r_mm)
{
    double x, y;
    bcr_sphere *o = &s->s[s->nspheres++];
    bcr_undistort(&s->cam, (u - s->cam.cx) / s->cam.fx, (v - s->cam.cy) / s->cam.fy, &x, &y);
    o->c[0] = x * z;
    o->c[1] = y * z;
    o->c[2] = z;
    o->r = r_mm;
}

typedef struct tr_stats {
    double rms, worst;
    int matched, flagged, unmatched;
    int imprecise;        /* of matched: flagged imprecise alone (a 1 sigma above BC_TRUST_SIGMA_Q16) */
    double worst_trusted; /* the worst of the matched that are trusted (the core's 0.02 px promise) */
} tr_stats;

/* Match each reported sphere to the nearest truth; measured ones count (no
 * flag but the informational BC_FLAGS_INFO, i.e. occluded, and imprecise: a
 * centre the core measured and states a 1 sigma for that is too large for its
 * 0.02 px promise; each is checked to be one). */
static inline tr_stats tr_compare(const bcr_scene *s, const bc_result *r)
{
    tr_stats st;
    double sum = 0;
    uint32_t k;
    memset(&st, 0, sizeof st);
    for (k = 0; k < r->count; k++) {
        double u = r->s[k].u / 65536.0, v = r->s[k].v / 65536.0, best = 1e30;
        int i;
        for (i = 0; i < s->nspheres; i++) {
            double tu, tv, uu, vu, d;
            bcr_truth(s, i, &tu, &tv, &uu, &vu);
            d = hypot(tu - u, tv - v);
            if (d < best) best = d;
        }
        if (r->s[k].flags & ~(BC_FLAGS_INFO | BC_FLAG_IMPRECISE)) {
            st.flagged++;
            continue;
        }
        if (best > 5) {
            st.unmatched++;
            continue;
        }
        st.matched++;
        if (r->s[k].flags & BC_FLAG_IMPRECISE) {
            st.imprecise++;
            print_message("  imprecise at %.1f %.1f: 1 sigma %.4f %.4f px, error %.4f px\n", u, v,
                          r->s[k].center_sigma[0] / 65536.0, r->s[k].center_sigma[1] / 65536.0, best);
            assert_true(r->s[k].center_sigma[0] > BC_TRUST_SIGMA_Q16 || r->s[k].center_sigma[1] > BC_TRUST_SIGMA_Q16);
        } else if (best > st.worst_trusted)
            st.worst_trusted = best;
        sum += best * best;
        if (best > st.worst) st.worst = best;
    }
    st.rms = st.matched ? sqrt(sum / st.matched) : 0;
    return st;
}

#endif
