/* Both sides of the bounds the core's comparisons draw (issue 42), each with an expected value that does not
 * come from the code under test: a sort for the selection, the thresholds' definition (foreground is
 * v > T bright, v <= T dark) for the row scan, the link's documented window and resync for the decoder, the
 * parts' ceiling for the RESULT records. Each test fails on a one-line mutant that the other suites let
 * through (build/mutate/report.md, make mutate). */
#include "bc_test.h"

#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_core.h"
#include "ballcal/bc_link.h"
#include "ballcal/bc_record.h"

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static uint32_t rnd(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (uint32_t)(rng_state >> 11);
}

static int cmp_i32(const void *a, const void *b)
{
    const int32_t x = *(const int32_t *)a, y = *(const int32_t *)b;
    return (x > y) - (x < y);
}

/* bc_select_i32 (the medians of the outlier, gating and weak-edge tests) against a sort: 20,000 small arrays
 * with many repeated values, every k. (A partition step that narrows with k < j instead of k <= j picks the
 * wrong element in about 15 % of them.) */
static void test_select_matches_sort(void **st)
{
    int32_t v[16], s[16], w[16];
    int trial;
    (void)st;
    for (trial = 0; trial < 20000; trial++) {
        const size_t n = 1 + rnd() % 16;
        const uint32_t range = 1 + rnd() % 6; /* few distinct values: ties everywhere */
        size_t i, k;
        for (i = 0; i < n; i++) v[i] = (int32_t)(rnd() % range) - 2;
        memcpy(s, v, sizeof v);
        qsort(s, n, sizeof s[0], cmp_i32);
        for (k = 0; k < n; k++) {
            memcpy(w, v, sizeof v);
            if (bc_select_i32(w, n, k) != s[k]) {
                print_error("trial %d: n %zu, k %zu: got %d, the sorted array has %d\n", trial, n, k,
                            (int)bc_select_i32(w, n, k), (int)s[k]);
                fail();
            }
        }
    }
}

/* A flat disc of level `disc` on a ground of level `bg`, 8-bit, 160 x 120. */
enum { FW = 160, FH = 120 };
static uint8_t g_px[FW * FH];
static bc_workspace g_ws;
static bc_result g_res;

static void disc_frame(uint8_t bg, uint8_t disc, bc_frame *f)
{
    int x, y;
    for (y = 0; y < FH; y++)
        for (x = 0; x < FW; x++) {
            const int dx = x - 77, dy = y - 61; /* off the 32-pixel words' edges */
            g_px[y * FW + x] = (uint8_t)(dx * dx + dy * dy <= 22 * 22 ? disc : bg);
        }
    f->data = g_px;
    f->width = FW;
    f->height = FH;
    f->stride = FW;
    f->bits = 8;
}

/* Blobs found at a fixed threshold: 1 when the disc is foreground by the definition, 0 when not. */
static uint32_t blobs_at(uint8_t bg, uint8_t disc, uint8_t pol, uint16_t thr)
{
    bc_frame f;
    bc_params p;
    disc_frame(bg, disc, &f);
    bc_params_default(&p);
    p.det.polarity = pol;
    p.det.threshold = thr;
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    return g_res.blobs;
}

/* One disc at one fixed threshold: the blob count its definition gives (bright foreground v > T, dark v <=
 * T). */
static void expect_blobs(uint8_t bg, uint8_t disc, uint8_t pol, uint16_t t)
{
    const uint32_t want = (pol == BC_POL_BRIGHT ? disc > t : disc <= t) ? 1u : 0u;
    const uint32_t got = blobs_at(bg, disc, pol, t);
    if (got != want) {
        print_error("%s disc %u on %u at threshold %u: %u blobs, want %u\n",
                    pol == BC_POL_BRIGHT ? "bright" : "dark", disc, bg, t, got, want);
        fail();
    }
}

/* The 8-bit row scan (32 pixels a step, a SWAR compare whose form changes at tt = 128) at every threshold
 * either side of the disc's level and of 127/128, both polarities. */
static void test_threshold_either_side(void **st)
{
    const uint16_t bright_t[] = {1, 126, 127, 128, 129, 199, 200, 254};
    const uint16_t dark_t[] = {39, 40, 126, 127, 128, 129, 199};
    size_t i;
    (void)st;
    for (i = 0; i < sizeof bright_t / sizeof bright_t[0]; i++)
        expect_blobs(0, 200, BC_POL_BRIGHT, bright_t[i]);
    for (i = 0; i < sizeof dark_t / sizeof dark_t[0]; i++) expect_blobs(230, 40, BC_POL_DARK, dark_t[i]);
    /* the disc at the threshold and one beyond it: the comparison's own boundary */
    expect_blobs(20, 128, BC_POL_BRIGHT, 127);
    expect_blobs(20, 128, BC_POL_BRIGHT, 128);
    expect_blobs(20, 129, BC_POL_BRIGHT, 128);
    expect_blobs(230, 127, BC_POL_DARK, 127);
    expect_blobs(230, 128, BC_POL_DARK, 127);
}

/* The link decoder after a candidate whose length is wrong: it swallows what follows as its payload, fails
 * its CRC, and must find every frame that started inside the bytes it held (docs/SPEC-link.md, "Resync"). */
static void test_resync_finds_frames_inside_a_bad_candidate(void **st)
{
    static bc_link_decoder dec;
    uint8_t s[512];
    size_t n = 0, i;
    int k, got = 0, errs = 0;
    uint16_t seqs[8];
    (void)st;
    /* a header announcing 60 payload bytes, 3 of them given */
    s[n++] = BC_LINK_SYNC0;
    s[n++] = BC_LINK_SYNC1;
    s[n++] = BC_LINK_VERSION;
    s[n++] = BC_MSG_LOG;
    s[n++] = 9;
    s[n++] = 0;
    s[n++] = 60;
    s[n++] = 0;
    s[n++] = 'a';
    s[n++] = 'b';
    s[n++] = 'c';
    for (k = 0; k < 4; k++)
        n += (size_t)bc_link_encode(BC_MSG_PING, (uint16_t)(100 + k), "ping", 4, s + n, sizeof s - n);
    bc_link_decoder_init(&dec);
    for (i = 0; i < n; i++) {
        bc_link_frame f;
        int r = bc_link_feed(&dec, s[i], &f);
        while (r != 0) {
            if (r == 1 && got < 8)
                seqs[got++] = f.seq;
            else if (r < 0)
                errs++;
            r = bc_link_poll(&dec, &f);
        }
    }
    assert_int_equal(got, 4);
    for (k = 0; k < 4; k++) assert_int_equal(seqs[k], 100 + k);
    assert_true(errs >= 1);
}

/* The command window (64 sequence numbers): a jump of exactly 64 and the numbers either side of its edge. */
static void test_dedupe_window_edges(void **st)
{
    bc_link_dedupe w;
    (void)st;
    memset(&w, 0, sizeof w);
    assert_int_equal(bc_link_dedupe_accept(&w, 1000), 1);
    assert_int_equal(bc_link_dedupe_accept(&w, 1000 + 64), 1); /* newer by 64: the whole window shifts out */
    assert_int_equal(bc_link_dedupe_accept(&w, 1000), 0);      /* 64 older: beyond the window, refused */
    assert_int_equal(bc_link_dedupe_accept(&w, 1001), 1);      /* 63 older, never seen: inside, accepted */
    assert_int_equal(bc_link_dedupe_accept(&w, 1001), 0);      /* ... once */
    assert_int_equal(bc_link_dedupe_accept(&w, 1000 + 64), 0); /* the latest: a duplicate */
    assert_int_equal(bc_link_dedupe_accept(&w, 1000 + 127),
                     1); /* newer by 63: 1064 moves to bit 63, 1001 out */
    assert_int_equal(bc_link_dedupe_accept(&w, 1000 + 64), 0); /* 63 older, seen */
    assert_int_equal(bc_link_dedupe_accept(&w, 1000 + 63), 0); /* 64 older: beyond */
    /* wrap-around of the 16-bit numbers */
    memset(&w, 0, sizeof w);
    assert_int_equal(bc_link_dedupe_accept(&w, 65530), 1);
    assert_int_equal(bc_link_dedupe_accept(&w, 3), 1); /* 9 newer across the wrap */
    assert_int_equal(bc_link_dedupe_accept(&w, 65530), 0);
    assert_int_equal(bc_link_dedupe_accept(&w, 65531), 1);
}

/* RESULT parts: ceil(count / BC_RESULT_PER_FRAME), at and either side of its multiples. */
static void test_result_parts_at_multiples(void **st)
{
    static bc_result r;
    uint8_t buf[BC_LINK_MAX_PAYLOAD];
    const uint32_t per = BC_RESULT_PER_FRAME,
                   counts[] = {0, 1, per - 1, per, per + 1, 2 * per, 2 * per + 1, 64};
    size_t i;
    (void)st;
    assert_int_equal(per, (BC_LINK_MAX_PAYLOAD - BC_RESULT_HEADER) / BC_RESULT_RECORD);
    for (i = 0; i < sizeof counts / sizeof counts[0]; i++) {
        const uint32_t c = counts[i], want = c ? (c + per - 1) / per : 1;
        uint32_t part, sent = 0;
        memset(&r, 0, sizeof r);
        r.count = c;
        for (part = 0; part < want; part++) {
            bc_result_head h;
            const int len = bc_result_encode(buf, sizeof buf, 7, 0, 0, 0, 1, &r, part);
            assert_true(len > 0);
            assert_ok(bc_result_decode_head(buf, (size_t)len, &h));
            assert_int_equal(h.nparts, want);
            assert_int_equal(h.part, part);
            assert_int_equal(h.total, c);
            assert_int_equal(h.n, c - part * per < per ? c - part * per : per);
            sent += h.n;
        }
        assert_int_equal(sent, c);
        assert_err(bc_result_encode(buf, sizeof buf, 7, 0, 0, 0, 1, &r, want), BC_ERR_ARG);
    }
}

/* bc_frame_check's bounds as bc_core.h documents them (8..BC_MAX_WIDTH x 8..BC_MAX_HEIGHT, 8..16 bits,
 * stride at least a row), at and either side of each. */
static void test_frame_bounds(void **st)
{
    static const uint8_t px[4];
    bc_frame f = {px, 8, 8, 8, 8};
    (void)st;
    assert_ok(bc_frame_check(&f));
    f.width = 7;
    assert_err(bc_frame_check(&f), BC_ERR_BOUNDS);
    f.width = BC_MAX_WIDTH;
    f.stride = BC_MAX_WIDTH;
    assert_ok(bc_frame_check(&f));
    f.width = BC_MAX_WIDTH + 1u;
    f.stride = BC_MAX_WIDTH + 1u;
    assert_err(bc_frame_check(&f), BC_ERR_BOUNDS);
    f.width = 8;
    f.stride = 8;
    f.height = 7;
    assert_err(bc_frame_check(&f), BC_ERR_BOUNDS);
    f.height = BC_MAX_HEIGHT;
    assert_ok(bc_frame_check(&f));
    f.height = BC_MAX_HEIGHT + 1u;
    assert_err(bc_frame_check(&f), BC_ERR_BOUNDS);
    f.height = 8;
    f.bits = 7;
    assert_err(bc_frame_check(&f), BC_ERR_FORMAT);
    f.bits = 17;
    assert_err(bc_frame_check(&f), BC_ERR_FORMAT);
    f.bits = 9; /* 16-bit storage: two bytes a pixel */
    f.stride = 15;
    assert_err(bc_frame_check(&f), BC_ERR_ARG);
    f.stride = 16;
    assert_ok(bc_frame_check(&f));
    f.bits = 16;
    assert_ok(bc_frame_check(&f));
    f.bits = 8;
    f.stride = 7;
    assert_err(bc_frame_check(&f), BC_ERR_ARG);
    f.data = NULL;
    f.stride = 8;
    assert_err(bc_frame_check(&f), BC_ERR_ARG);
}

/* bc_params_check's ranges as bc_core.h documents them, each at and either side of its edge: radii
 * BC_MIN_RADIUS_PX..BC_MAX_RADIUS_PX, min <= max; polarity and correction enums; the exact correction needs a
 * camera, the polynomial one coefficients; fx, fy >= 16 px; the principal point within half a frame of the
 * largest frame's edges; flags 0/1; radius_mm >= 0; an ROI with x0 < x1, y0 < y1 inside the bounds. */
static void test_params_bounds(void **st)
{
    bc_params p;
    const int32_t one = BC_Q16_ONE;
    (void)st;
#define WITH(stmt, want)                                                                                     \
    do {                                                                                                     \
        bc_params_default(&p);                                                                               \
        p.has_camera = 1;                                                                                    \
        p.cam.fx = p.cam.fy = 1000 * one;                                                                    \
        p.cam.cx = 320 * one;                                                                                \
        p.cam.cy = 240 * one;                                                                                \
        stmt;                                                                                                \
        if (bc_params_check(&p) != (want)) {                                                                 \
            print_error("%s: %s, want %s\n", #stmt, bc_strerror(bc_params_check(&p)), bc_strerror(want));    \
            fail();                                                                                          \
        }                                                                                                    \
    } while (0)
    WITH((void)0, BC_OK);
    WITH(p.det.polarity = BC_POL_DARK, BC_OK);
    WITH(p.det.polarity = BC_POL_DARK + 1, BC_ERR_ARG);
    WITH(p.det.min_radius_px = BC_MIN_RADIUS_PX - 1u, BC_ERR_ARG);
    WITH(p.det.min_radius_px = BC_MIN_RADIUS_PX, BC_OK);
    WITH(p.det.max_radius_px = BC_MAX_RADIUS_PX, BC_OK);
    WITH(p.det.max_radius_px = BC_MAX_RADIUS_PX + 1u, BC_ERR_ARG);
    WITH((p.det.min_radius_px = 20, p.det.max_radius_px = 20), BC_OK);
    WITH((p.det.min_radius_px = 21, p.det.max_radius_px = 20), BC_ERR_ARG);
    WITH(p.correction = BC_CORR_EXACT, BC_OK);
    WITH(p.correction = BC_CORR_EXACT + 1, BC_ERR_ARG);
    WITH((p.correction = BC_CORR_EXACT, p.has_camera = 0), BC_ERR_ARG);
    WITH(p.correction = BC_CORR_POLY, BC_ERR_ARG);
    WITH((p.correction = BC_CORR_POLY, p.has_poly = 1), BC_OK);
    WITH(p.has_poly = 2, BC_ERR_ARG);
    WITH(p.has_camera = 2, BC_ERR_ARG);
    WITH(p.cam.fx = 16 * one, BC_OK);
    WITH(p.cam.fx = 16 * one - 1, BC_ERR_ARG);
    WITH(p.cam.fy = 16 * one, BC_OK);
    WITH(p.cam.fy = 16 * one - 1, BC_ERR_ARG);
    WITH(p.cam.cx = -(int32_t)(BC_MAX_WIDTH / 2u) * one, BC_OK);
    WITH(p.cam.cx = -(int32_t)(BC_MAX_WIDTH / 2u) * one - 1, BC_ERR_ARG);
    WITH(p.cam.cx = (int32_t)(BC_MAX_WIDTH * 3u / 2u) * one, BC_OK);
    WITH(p.cam.cx = (int32_t)(BC_MAX_WIDTH * 3u / 2u) * one + 1, BC_ERR_ARG);
    WITH(p.cam.cy = -(int32_t)(BC_MAX_HEIGHT / 2u) * one, BC_OK);
    WITH(p.cam.cy = -(int32_t)(BC_MAX_HEIGHT / 2u) * one - 1, BC_ERR_ARG);
    WITH(p.cam.cy = (int32_t)(BC_MAX_HEIGHT * 3u / 2u) * one, BC_OK);
    WITH(p.cam.cy = (int32_t)(BC_MAX_HEIGHT * 3u / 2u) * one + 1, BC_ERR_ARG);
    WITH((p.has_camera = 0, p.cam.fx = 0), BC_OK); /* no camera: its fields are not read */
    WITH(p.radius_mm = 0, BC_OK);
    WITH(p.radius_mm = -1, BC_ERR_ARG);
    WITH((p.det.roi[0] = 10, p.det.roi[1] = 10, p.det.roi[2] = 11, p.det.roi[3] = 11), BC_OK);
    WITH((p.det.roi[0] = 10, p.det.roi[1] = 10, p.det.roi[2] = 10, p.det.roi[3] = 11), BC_ERR_ARG);
    WITH((p.det.roi[0] = 10, p.det.roi[1] = 10, p.det.roi[2] = 11, p.det.roi[3] = 10), BC_ERR_ARG);
    WITH((p.det.roi[2] = BC_MAX_WIDTH, p.det.roi[3] = BC_MAX_HEIGHT), BC_OK);
    WITH((p.det.roi[2] = BC_MAX_WIDTH + 1u, p.det.roi[3] = BC_MAX_HEIGHT + 1u), BC_ERR_ARG);
    WITH(p.det.roi[0] = 5, BC_OK); /* x0 alone (x1 = y1 = 0): the full frame */
#undef WITH
}

/* bc_clz64 at every bit: 63 - i for the top bit at i, whatever lies below it, and 64 for 0. */
static void test_clz_every_bit(void **st)
{
    int i;
    (void)st;
    assert_int_equal(bc_clz64(0), 64);
    for (i = 0; i < 64; i++) {
        const uint64_t top = (uint64_t)1 << i;
        assert_int_equal(bc_clz64(top), 63 - i);
        assert_int_equal(bc_clz64(top | (top - 1u)), 63 - i);
        assert_int_equal(bc_clz64(top | (rnd() & (top - 1u))), 63 - i);
    }
}

/* The disc frame with an 800 px camera centred on the frame, exact correction and a 10 mm sphere radius. */
static void disc_with_camera(bc_frame *f, bc_params *p)
{
    disc_frame(30, 200, f);
    bc_params_default(p);
    p->has_camera = 1;
    p->cam.fx = p->cam.fy = 800 * BC_Q16_ONE;
    p->cam.cx = (FW / 2) * BC_Q16_ONE;
    p->cam.cy = (FH / 2) * BC_Q16_ONE;
    p->correction = BC_CORR_EXACT;
    p->radius_mm = 10 * BC_Q16_ONE;
}

/* The 3D centre's flag is 1 exactly when a camera and the sphere's radius are given (bc_core.h: has_3d), and
 * the correction applied is the one asked for. */
static void test_has_3d_exactly_when_it_can(void **st)
{
    bc_frame f;
    bc_params p;
    (void)st;
    disc_with_camera(&f, &p);
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.count, 1);
    assert_int_equal(g_res.s[0].has_3d, 1);
    assert_int_equal(g_res.s[0].correction, BC_CORR_EXACT);
    assert_true(g_res.s[0].center_mm[2] > 0);
    p.radius_mm = 0;
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.s[0].has_3d, 0);
    p.correction = BC_CORR_NONE;
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.s[0].correction, BC_CORR_NONE);
}

/* The 3D centre's range (bc_core.h: Q16 mm, 32.7 m): a 22 px disc at f 800 px is 36.4 radii of the sphere
 * away, so a 800 mm sphere's centre is 29.1 m off (has_3d, linear in the radius to rounding) and a 1000 mm
 * one's 36.4 m, beyond the range: no 3D centre, its image centre as it was (bc_sphere.c). */
static void test_center_mm_range(void **st)
{
    bc_frame f;
    bc_params p;
    bc_sphere s10;
    int k;
    (void)st;
    disc_with_camera(&f, &p);
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.count, 1);
    s10 = g_res.s[0];
    assert_int_equal(s10.has_3d, 1);
    p.radius_mm = 800 * BC_Q16_ONE;
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.s[0].has_3d, 1);
    assert_true(g_res.s[0].center_mm[2] > (int32_t)(29000.0 * BC_Q16_ONE));
    for (k = 0; k < 3; k++) /* 80 times the 10 mm sphere's, to its rounding (80 x 1/2 LSB) and 1e-6 */
        assert_true(llabs((long long)g_res.s[0].center_mm[k] - 80LL * s10.center_mm[k]) <=
                    41 + llabs(80LL * s10.center_mm[k]) / 1000000);
    p.radius_mm = 1000 * BC_Q16_ONE;
    assert_ok(bc_detect_spheres(&f, &p, &g_ws, &g_res));
    assert_int_equal(g_res.count, 1);
    assert_int_equal(g_res.s[0].has_3d, 0);
    assert_int_equal(g_res.s[0].flags & BC_FLAG_NO_CENTER, 0);
    assert_int_equal(g_res.s[0].u, s10.u);
    assert_int_equal(g_res.s[0].v, s10.v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_select_matches_sort),
        cmocka_unit_test(test_threshold_either_side),
        cmocka_unit_test(test_resync_finds_frames_inside_a_bad_candidate),
        cmocka_unit_test(test_dedupe_window_edges),
        cmocka_unit_test(test_result_parts_at_multiples),
        cmocka_unit_test(test_frame_bounds),
        cmocka_unit_test(test_params_bounds),
        cmocka_unit_test(test_clz_every_bit),
        cmocka_unit_test(test_has_3d_exactly_when_it_can),
        cmocka_unit_test(test_center_mm_range),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
