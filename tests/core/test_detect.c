/* The whole per-frame job on rendered frames, judged against ground truth. */
#include "bc_test.h"

#include "render_util.h"

static bc_workspace ws;
static bc_result res;

static void grid_scene(bcr_scene *s, double f, double k1, double rmin, double rmax, int n, uint64_t seed)
{
    int i;
    uint64_t st = seed * 2654435761u + 1;
    bcr_scene_default(s);
    s->cam.fx = s->cam.fy = f;
    s->cam.dist[0] = k1;
    s->bg = 40;
    s->fg = 190; /* contrast 150 DN */
    s->noise = 2;
    s->seed = seed;
    for (i = 0; i < n; i++) {
        /* a jittered 4 x 3 grid, radii from rmin to rmax px */
        double rpx, z = 800, u, v;
        st = st * 6364136223846793005ull + 1442695040888963407ull;
        rpx = rmin + (rmax - rmin) * (double)(st >> 40) / 16777216.0;
        u = 150 + (i % 4) * 360 + (double)((st >> 20) & 63) - 32;
        v = 150 + ((i / 4) % 3) * 360 + (double)((st >> 8) & 63) - 32;
        tr_place(s, u, v, z, rpx * z / f);
    }
}

/* A w x h camera of focal length f px, principal point at the centre, no spheres. */
static void centred_scene(bcr_scene *s, int w, int h, double f)
{
    bcr_scene_default(s);
    s->cam.width = w;
    s->cam.height = h;
    s->cam.cx = (w - 1) / 2.0;
    s->cam.cy = (h - 1) / 2.0;
    s->cam.fx = s->cam.fy = f;
}

static void vga_scene(bcr_scene *s, double f)
{
    centred_scene(s, 640, 480, f);
}

static tr_stats run(const bcr_scene *s, int corr)
{
    tr_frame fr;
    bc_params p;
    tr_render(s, &fr);
    tr_params(s, &p, corr);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    return tr_compare(s, &res);
}

/* Spheres flagged shaded and nothing else but imprecise: the levels test (bc_sphere.level_shift) is a
 * 4 sigma one whose sigma misses part of what the pixel grid leaves on a flat disc (up to 0.010 px at r
 * 16-35 px, the floor 0.012), so one flat disc of a dozen may carry it; and a dim disc whose outer plateau
 * on one side is a panel's skirt is not a step between flat plateaus. */
static int shaded_alone(const bc_result *r)
{
    uint32_t k;
    int n = 0;
    for (k = 0; k < r->count; k++) {
        uint32_t f = r->s[k].flags & ~BC_FLAGS_INFO & ~(uint32_t)BC_FLAG_IMPRECISE;
        n += f == BC_FLAG_SHADED;
    }
    return n;
}

static void test_exact_large_spheres(void **st)
{
    /* radius 10-40 px, 2 DN noise, 150 DN contrast, no distortion: <= 0.010 px */
    bcr_scene s;
    tr_stats t;
    (void)st;
    grid_scene(&s, 1500, 0, 10, 40, 12, 1);
    t = run(&s, BC_CORR_EXACT);
    print_message("exact r10-40: rms %.4f px worst %.4f px over %d (flagged %d)\n", t.rms, t.worst, t.matched,
                  t.flagged);
    assert_int_equal(t.matched, 12);
    assert_true(t.rms <= 0.010);
    /* the uncorrected ellipse centre is far worse on the same frame */
    t = run(&s, BC_CORR_NONE);
    print_message("none  r10-40: rms %.4f px\n", t.rms);
    assert_true(t.rms > 0.05);
}

static void test_exact_distortion_and_small(void **st)
{
    bcr_scene s;
    tr_stats t;
    (void)st;
    grid_scene(&s, 900, -0.2, 10, 30, 12, 2);
    t = run(&s, BC_CORR_EXACT);
    print_message("exact k1=-0.2: rms %.4f px worst %.4f over %d\n", t.rms, t.worst, t.matched);
    assert_int_equal(t.matched, 12);
    assert_true(t.rms <= 0.020);
    grid_scene(&s, 1500, 0, 6, 10, 12, 3);
    t = run(&s, BC_CORR_EXACT);
    print_message("exact r6-10: rms %.4f px worst %.4f over %d (%d imprecise; trusted worst %.4f)\n", t.rms, t.worst,
                  t.matched, t.imprecise, t.worst_trusted);
    assert_int_equal(t.matched, 12);
    assert_true(t.rms <= 0.020);
    /* 6-10 px at 150 DN over 2 DN: a 1 sigma of 0.0066-0.011 px, most above the core's 0.02 px / 3 */
    assert_true(t.imprecise >= 6);
    assert_true(t.worst_trusted <= 0.02);
}

static void test_center_3d_from_radius(void **st)
{
    /* With the sphere radius known, the distance follows from the cone's
     * half-angle: the 3D centre against truth, within 0.2% of the range. */
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    uint32_t k;
    double worst = 0;
    (void)st;
    grid_scene(&s, 1500, -0.05, 15, 35, 12, 6);
    for (k = 0; k < (uint32_t)s.nspheres; k++) {
        /* one radius (15 mm), depths 600..1100 mm */
        double z = 600 + 45.0 * k, sc = z / s.s[k].c[2];
        s.s[k].c[0] *= sc;
        s.s[k].c[1] *= sc;
        s.s[k].c[2] = z;
        s.s[k].r = 15;
    }
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    p.radius_mm = (bc_q16_t)llround(s.s[0].r * 65536);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 12);
    for (k = 0; k < res.count; k++) {
        int i, bi = 0;
        double best = 1e30, d;
        assert_true(res.s[k].has_3d);
        for (i = 0; i < s.nspheres; i++) {
            double dx = res.s[k].center_mm[0] / 65536.0 - s.s[i].c[0],
                   dy = res.s[k].center_mm[1] / 65536.0 - s.s[i].c[1];
            double dz = res.s[k].center_mm[2] / 65536.0 - s.s[i].c[2];
            d = sqrt(dx * dx + dy * dy + dz * dz);
            if (d < best) {
                best = d;
                bi = i;
            }
        }
        d = best /
            sqrt(s.s[bi].c[0] * s.s[bi].c[0] + s.s[bi].c[1] * s.s[bi].c[1] + s.s[bi].c[2] * s.s[bi].c[2]);
        if (d > worst) worst = d;
    }
    print_message("3D centre from radius: worst %.4f%% of range\n", 100 * worst);
    assert_true(worst <= 0.002);
}

static void test_dark_on_bright_16bit(void **st)
{
    bcr_scene s;
    tr_stats t;
    (void)st;
    grid_scene(&s, 1500, 0, 12, 30, 12, 4);
    s.bits = 16;
    s.bg = 52000;
    s.fg = 13000; /* dark spheres */
    s.noise = 512;
    t = run(&s, BC_CORR_EXACT);
    print_message("16-bit dark: rms %.4f px over %d, polarity %u\n", t.rms, t.matched, res.polarity);
    assert_int_equal(res.polarity, BC_POL_DARK);
    assert_int_equal(t.matched, 12);
    assert_true(t.rms <= 0.010);
}

static void test_half_arc_at_border(void **st)
{
    /* centre on the right border: a 180 degree arc, flagged, still <= 0.1 px */
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    double tu, tv, uu, vu;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.noise = 2;
    s.fg = 190;
    s.bg = 40;
    tr_place(&s, 1391.0, 500.0, 800, 30 * 800 / 1500.0);
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 1);
    bcr_truth(&s, 0, &tu, &tv, &uu, &vu);
    print_message(
        "180 deg arc: error %.4f px, arc %u deg, flags 0x%x, shade harmonic %.4f %.4f (sigma %.4f)\n",
        hypot(res.s[0].u / 65536.0 - tu, res.s[0].v / 65536.0 - tv), res.s[0].arc_deg, res.s[0].flags,
        res.s[0].shade[0] / 65536.0, res.s[0].shade[1] / 65536.0, res.s[0].shade_noise / 65536.0);
    assert_true(res.s[0].flags & BC_FLAG_PARTIAL_ARC);
    /* a flat disc: its shade harmonic is noise, on half an arc too (taken about the arc's own mean rise: with
     * the mean's sign turned it is 0.0127 on the right border, 0.0201 on the bottom one, against a 1 sigma of
     * 0.0028). The flags are not the harmonic's: the
     * cut disc is merged and shaded by other tests (its levels). */
    assert_true(abs(res.s[0].shade[0]) <= 3 * res.s[0].shade_noise + 66 &&
                abs(res.s[0].shade[1]) <= 3 * res.s[0].shade_noise + 66);
    assert_true(res.s[0].flags & BC_FLAG_TRUNCATED);
    assert_true(res.s[0].arc_deg <= 200);
    assert_true(hypot(res.s[0].u / 65536.0 - tu, res.s[0].v / 65536.0 - tv) <= 0.1);
    /* and its other term, on the bottom border */
    s.nspheres = 0;
    tr_place(&s, 700.0, s.cam.height - 1.0, 800, 30 * 800 / 1500.0);
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 1);
    print_message("180 deg arc, bottom: shade harmonic %.4f %.4f (sigma %.4f)\n", res.s[0].shade[0] / 65536.0,
                  res.s[0].shade[1] / 65536.0, res.s[0].shade_noise / 65536.0);
    assert_true(abs(res.s[0].shade[0]) <= 3 * res.s[0].shade_noise + 66 &&
                abs(res.s[0].shade[1]) <= 3 * res.s[0].shade_noise + 66);
}

static void test_largest_sphere_in_corner_16bit(void **st)
{
    /* The bounds at their extremes: a ~1000 px radius sphere near a frame
     * corner, 16-bit pixels near full scale. */
    bcr_scene s;
    tr_stats t;
    (void)st;
    centred_scene(&s, 2200, 2200, 2000);
    s.bits = 16;
    s.bg = 2000;
    s.fg = 64000;
    s.noise = 300;
    s.blur = 1.0;
    /* image radius f tan(alpha) = 950 px: sin(alpha) = 0.429 */
    tr_place(&s, 1150, 1150, 1000, 1000 * sin(atan(950.0 / 2000)));
    t = run(&s, BC_CORR_EXACT);
    print_message("r~960 px 16-bit: rms %.4f over %d flagged %d rays %u pts %u\n", t.rms, t.matched,
                  t.flagged, res.count ? res.s[0].rays : 0, res.count ? res.s[0].edge_points : 0);
    assert_int_equal(res.count, 1);
    assert_int_equal(t.matched, 1);
    assert_true(t.rms <= 0.05);
}

static void test_bad_frames_give_nothing_unflagged(void **st)
{
    /* blank, saturated, noise only */
    static uint8_t img[256 * 200];
    bc_frame f = {img, 256, 200, 256, 8};
    bc_params p;
    uint32_t i, k;
    uint64_t r = 7;
    (void)st;
    bc_params_default(&p);
    memset(img, 30, sizeof img);
    assert_ok(bc_detect_spheres(&f, &p, &ws, &res));
    assert_int_equal(res.count, 0);
    memset(img, 255, sizeof img);
    assert_ok(bc_detect_spheres(&f, &p, &ws, &res));
    assert_int_equal(res.count, 0);
    for (i = 0; i < sizeof img; i++) {
        r ^= r << 13;
        r ^= r >> 7;
        r ^= r << 17;
        img[i] = (uint8_t)(100 + (r & 7));
    }
    assert_ok(bc_detect_spheres(&f, &p, &ws, &res));
    for (k = 0; k < res.count; k++) assert_true(res.s[k].flags != 0);
}

static void test_merged_and_cut_are_flagged(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    uint32_t k;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.fg = 190;
    s.bg = 40;
    tr_place(&s, 400, 400, 800, 25 * 800 / 1500.0);
    tr_place(&s, 449, 400, 800, 25 * 800 / 1500.0); /* overlapping images */
    tr_place(&s, 900, 300, 800, 20 * 800 / 1500.0);
    tr_place(&s, 921, 321, 800, 10 * 800 / 1500.0); /* a small one touching */
    tr_place(&s, 5, 800, 800, 20 * 800 / 1500.0);   /* cut by the left border */
    tr_place(&s, 1100, 8, 800, 20 * 800 / 1500.0);  /* cut by the top border */
    s.occ[0].x0 = 600;
    s.occ[0].y0 = 700;
    s.occ[0].x1 = 700;
    s.occ[0].y1 = 730;
    s.occ[0].level = 190; /* a bar */
    s.nocc = 1;
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_true(res.count >= 1);
    for (k = 0; k < res.count; k++) {
        print_message("sphere at %.1f %.1f flags 0x%x\n", res.s[k].u / 65536.0, res.s[k].v / 65536.0,
                      res.s[k].flags);
        assert_true(res.s[k].flags != 0);
    }
}

static void test_glint_and_post_are_rejected(void **st)
{
    /* A specular glint on the outline and a thin mounting post crossing it:
     * the outline points there are rejected and the centre stays good. */
    bcr_scene s;
    tr_stats t;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.fg = 190;
    s.bg = 40;
    s.noise = 2;
    tr_place(&s, 500, 400, 800, 30 * 800 / 1500.0);
    s.occ[0].x0 = 524;
    s.occ[0].y0 = 380;
    s.occ[0].x1 = 533;
    s.occ[0].y1 = 386;
    s.occ[0].level = 255;
    s.occ[1].x0 = 497;
    s.occ[1].y0 = 425;
    s.occ[1].x1 = 501;
    s.occ[1].y1 = 1040;
    s.occ[1].level = 60;
    s.nocc = 2;
    t = run(&s, BC_CORR_EXACT);
    print_message("glint + post: rms %.4f px, matched %d flagged %d, pts %u of %u rays\n", t.rms, t.matched,
                  t.flagged, res.count ? res.s[0].edge_points : 0, res.count ? res.s[0].rays : 0);
    assert_int_equal(res.count, 1);
    assert_int_equal(t.matched, 1);
    assert_true(t.rms <= 0.02);
    assert_true(res.s[0].edge_points < res.s[0].rays);
    /* A post near the threshold grey may join the sphere's blob: then the
     * result must be flagged; an unflagged result must be right. */
    for (s.occ[1].level = 90; s.occ[1].level <= 150; s.occ[1].level += 20) {
        t = run(&s, BC_CORR_EXACT);
        print_message("post at %.0f DN: matched %d (rms %.4f) flagged %d unmatched %d\n", s.occ[1].level,
                      t.matched, t.rms, t.flagged, t.unmatched);
        assert_int_equal(t.unmatched, 0);
        assert_true(t.matched == 0 || t.rms <= 0.03);
    }
}

static void test_random_frames_no_ub(void **st)
{
    /* Random sizes, content, bit depth, ROI and polarity, and half the
     * frames with values above their bit depth: every call returns a code
     * and never touches memory it should not (ASan/UBSan). */
    uint64_t r = 99;
    int it;
    (void)st;
    for (it = 0; it < 60; it++) {
        uint32_t w, h, bits, i, k;
        size_t n;
        uint8_t *buf;
        bc_frame f;
        bc_params p;
        int err;
        r ^= r << 13;
        r ^= r >> 7;
        r ^= r << 17;
        w = 8 + (uint32_t)(r % 700);
        h = 8 + (uint32_t)((r >> 12) % 500);
        bits = (r >> 24) & 1 ? 8 : 9 + (uint32_t)((r >> 25) % 8);
        n = (size_t)w * h * (bits > 8 ? 2 : 1);
        buf = malloc(n);
        assert_non_null(buf);
        for (i = 0; i < n; i++) {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            /* blocks of constant value so that blobs form */
            buf[i] = (uint8_t)(((i / 37) % 5 == 0) ? 230 : (r & 0x3F));
        }
        /* Every other frame keeps its bits above the depth set (a driver
         * that leaves junk there): still a code, never UB. */
        if (bits > 8 && it % 2 == 0)
            for (i = 0; i + 1 < n; i += 2) buf[i + 1] &= (uint8_t)((1u << (bits - 8)) - 1u);
        f.data = buf;
        f.width = w;
        f.height = h;
        f.bits = (uint8_t)bits;
        f.stride = w * (bits > 8 ? 2u : 1u);
        bc_params_default(&p);
        p.det.polarity = (uint8_t)((r >> 30) % 3);
        if ((r >> 33) & 1) {
            p.det.roi[0] = (uint16_t)((r >> 34) % w);
            p.det.roi[1] = (uint16_t)((r >> 44) % h);
            p.det.roi[2] = (uint16_t)(p.det.roi[0] + 1 + (r >> 50) % w);
            p.det.roi[3] = (uint16_t)(p.det.roi[1] + 1 + (r >> 54) % h);
        }
        err = bc_detect_spheres(&f, &p, &ws, &res);
        assert_true(err <= 0 && err >= BC_ERR_MIN);
        if (!err)
            for (k = 0; k < res.count; k++) assert_true(res.s[k].edge_points <= BC_MAX_EDGE_POINTS);
        free(buf);
    }
}

static void test_largest_frames(void **st)
{
    /* Frames at the size bound (8192 x 8192), 8 and 16 bit, with a disc of
     * radius 900 px near the far corner and one cut by the edge: the job
     * completes, and the whole sphere is found to within 0.05 px. */
    const uint32_t W = BC_MAX_WIDTH, H = BC_MAX_HEIGHT;
    int bits;
    (void)st;
    for (bits = 8; bits <= 16; bits += 8) {
        size_t bpp = bits > 8 ? 2 : 1, x, y;
        uint8_t *img = malloc((size_t)W * H * bpp);
        bc_frame f;
        bc_params p;
        uint32_t k;
        int found = 0;
        assert_non_null(img);
        for (y = 0; y < H; y++)
            for (x = 0; x < W; x++) {
                double dx = (double)x - 7200.25, dy = (double)y - 7199.75, d = sqrt(dx * dx + dy * dy) - 900;
                double dx2 = (double)x - 8150, dy2 = (double)y - 300, d2 = sqrt(dx2 * dx2 + dy2 * dy2) - 200;
                double cov = d < -0.5  ? 1
                             : d > 0.5 ? 0
                                       : 0.5 - d,
                       cov2 = d2 < -0.5  ? 1
                              : d2 > 0.5 ? 0
                                         : 0.5 - d2;
                double v = 30 + 170 * (cov > cov2 ? cov : cov2);
                if (bpp == 1)
                    img[y * W + x] = (uint8_t)(v + 0.5);
                else {
                    uint16_t w = (uint16_t)(v * 256 + 0.5);
                    memcpy(img + 2 * (y * W + x), &w, 2);
                }
            }
        f.data = img;
        f.width = W;
        f.height = H;
        f.stride = (uint32_t)(W * bpp);
        f.bits = (uint8_t)bits;
        bc_params_default(&p);
        assert_ok(bc_detect_spheres(&f, &p, &ws, &res));
        for (k = 0; k < res.count; k++) {
            if (res.s[k].flags) continue;
            assert_true(fabs(res.s[k].u / 65536.0 - 7200.25) < 0.05 &&
                        fabs(res.s[k].v / 65536.0 - 7199.75) < 0.05);
            found++;
        }
        print_message("%d-bit %ux%u: %u spheres, %d unflagged\n", bits, W, H, res.count, found);
        assert_int_equal(found, 1);
        free(img);
    }
}

static void test_saturated_and_quarter_arc_are_flagged(void **st)
{
    /* 16-bit spheres overexposed past full scale (clipped at 65535) are
     * flagged saturated; a sphere in a corner showing a quarter of its
     * outline is flagged partial_arc and truncated. */
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.bits = 16;
    s.bg = 4000;
    s.fg = 90000; /* beyond 16 bits: clipped */
    s.noise = 200;
    tr_place(&s, 500, 400, 800, 25 * 800 / 1500.0);
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 1);
    assert_true(res.s[0].flags & BC_FLAG_SATURATED);
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    tr_place(&s, 1391 - 3, 1039 - 3, 800, 40 * 800 / 1500.0); /* centre 3 px inside the corner */
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 1);
    print_message("quarter arc: arc %u deg, flags 0x%x\n", res.s[0].arc_deg, res.s[0].flags);
    assert_true(res.s[0].flags & BC_FLAG_PARTIAL_ARC);
    assert_true(res.s[0].flags & BC_FLAG_TRUNCATED);
    assert_true(res.s[0].arc_deg <= 120);
}

/* The default camera (f 1500 px) with one sphere of r px at (u, v), z 800 mm,
 * held by a stem `width` of its diameter wide of its own grey, running from
 * its centre down out of the frame. */
static void stem_scene(bcr_scene *s, double r, double u, double v, double width, double bg, double fg,
                       double noise)
{
    bcr_scene_default(s);
    s->cam.fx = s->cam.fy = 1500;
    s->bg = bg;
    s->fg = fg;
    s->noise = noise;
    tr_place(s, u, v, 800, r * 800 / 1500.0);
    s->occ[0].x0 = u - r * width;
    s->occ[0].x1 = u + r * width;
    s->occ[0].y0 = v;
    s->occ[0].y1 = 1100;
    s->occ[0].level = fg;
    s->nocc = 1;
}

/* A sphere held by a stem a third of its diameter wide, running down out of
 * the frame (front-lit and as a backlit silhouette): one blob, not one disc.
 * The core finds the inscribed disc, fits the arc that is the sphere's and
 * reports it occluded, as accurate as a free sphere. */
static void test_sphere_on_stem(void **st)
{
    int dark;
    (void)st;
    for (dark = 0; dark <= 1; dark++) {
        bcr_scene s;
        tr_stats t;
        stem_scene(&s, 24, 500, 400, 1.0 / 3, dark ? 200 : 40, dark ? 25 : 190, 2);
        tr_place(&s, 1000, 500, 800, 20 * 800 / 1500.0); /* a free one beside it */
        t = run(&s, BC_CORR_EXACT);
        print_message("%s stem: %u spheres, matched %d rms %.4f worst %.4f flagged %d\n",
                      dark ? "dark" : "bright", res.count, t.matched, t.rms, t.worst, t.flagged);
        assert_int_equal(res.count, 2);
        assert_int_equal(t.matched, 2);
        assert_int_equal(t.flagged, 0);
        assert_true(t.rms <= 0.015); /* docs/accuracy.md: stems up to a third, 0.015 px */
        assert_true((res.s[0].flags | res.s[1].flags) & BC_FLAG_OCCLUDED);
        assert_true(res.s[0].arc_deg >= 300 && res.s[1].arc_deg >= 300);
    }
}

/* A sphere whose short stem, a quarter of its diameter, runs off the frame's
 * bottom 10 px below its outline: the blob touches the border but the sphere
 * is whole (make povray-check's bench-backlit-stems-quarter: such a sphere was
 * `truncated` and lost). The blob is measured from its inscribed disc, whose
 * rays stay in the frame: occluded, not truncated, as accurate as a free one.
 * The same sphere moved down 14 px is cut by the border and stays truncated. */
static void test_stem_off_the_frame_is_not_a_cut(void **st)
{
    int cut;
    (void)st;
    for (cut = 0; cut <= 1; cut++) {
        bcr_scene s;
        tr_stats t;
        stem_scene(&s, 24, 500, 1006 + 14 * cut, 0.25, 200, 25, 1.5); /* 1392 x 1040 */
        t = run(&s, BC_CORR_EXACT);
        print_message("%s: %u spheres, flags 0x%x, matched %d, %.4f px off\n", cut ? "cut" : "whole",
                      res.count, res.count ? res.s[0].flags : 0u, t.matched, t.rms);
        assert_int_equal(res.count, 1);
        if (cut) {
            assert_true(res.s[0].flags & BC_FLAG_TRUNCATED);
            continue;
        }
        assert_int_equal(res.s[0].flags & ~(uint32_t)BC_FLAGS_MEASURED, 0);
        assert_true(res.s[0].flags & BC_FLAG_OCCLUDED);
        assert_int_equal(t.matched, 1);
        assert_true(t.rms <= 0.015);
    }
}

/* Small spheres (r 9 px) under a 2.5 px blur, three of them on stems a third
 * of their diameter wide running out of the frame. The plateaus of a ray's
 * edge are read along the ray: read along the sampled row, at 45 deg they
 * were 2.8-4.2 px from the edge and, on a sphere this small, across its
 * middle, and the outlines' RMS was 0.31-0.35 px (poor_fit). A blurred stem
 * is a ridge of the blob's distance transform, not a second disc: one of
 * the three was merged at the blob's centroid, 44 px off. Now every outline
 * fits (RMS at most 0.15 px), the free spheres within 0.02 px (flagged
 * imprecise: their 1 sigma is 0.014-0.019 px), the stemmed ones occluded,
 * within 0.15 px. */
static void test_small_blurred_spheres_on_stems(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    const double r = 9;
    uint32_t i, k;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.bg = 40;
    s.fg = 190;
    s.noise = 1;
    s.blur = 2.5;
    s.seed = 3;
    for (i = 0; i < 6; i++) {
        const double u = 150 + i * 180, v = i < 3 ? 300 : 700;
        tr_place(&s, u, v, 800, r * 800 / 1500.0);
        if (i < 3) {
            s.occ[i].x0 = u - r / 3;
            s.occ[i].x1 = u + r / 3;
            s.occ[i].y0 = v;
            s.occ[i].y1 = 1100;
            s.occ[i].level = s.fg;
        }
    }
    s.nocc = 3;
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 6);
    for (k = 0; k < res.count; k++) {
        const bc_sphere *q = &res.s[k];
        const double u = q->u / 65536.0, v = q->v / 65536.0;
        const int stem = v < 500;
        const double e = hypot(u - (150 + 180 * floor((u - 60) / 180)), v - (stem ? 300 : 700));
        print_message("%s: flags 0x%x, outline RMS %.3f px, %.4f px off\n", stem ? "on a stem" : "free", q->flags,
                      q->fit_rms_px / 65536.0, e);
        assert_false(q->flags & (BC_FLAG_POOR_FIT | BC_FLAG_NO_CENTER | BC_FLAG_MERGED | BC_FLAG_FEW_POINTS));
        assert_true(q->fit_rms_px <= (bc_q16_t)(0.15 * 65536));
        if (stem) {
            assert_true(q->flags & BC_FLAG_OCCLUDED);
            assert_true(e <= 0.15);
        } else {
            assert_true(e <= 0.02);
        }
    }
}

/* A near sphere (r 46 px) that covers half of one of the 8 x 8 threshold
 * tiles, and two small ones, bright on a dark ground at 14 bits (a review's
 * frame, remade). That tile's median, taken from its sparse samples, lands
 * between the background and the spheres, across Otsu's split, in a step
 * the vignette rule called gradual: the frame was judged by its noise, the
 * tile's background samples outvoted the spheres' and the polarity came out
 * dark, and nothing was found. A tile whose median stands alone beyond the
 * split, every neighbour on the other side by over half the classes'
 * distance, is an object (split_is_background): all three are found,
 * bright, each within 3 of its 1 sigma. */
static void test_near_sphere_holding_half_a_tile(void **st)
{
    bcr_scene s;
    tr_stats t;
    (void)st;
    centred_scene(&s, 1069, 729, 2471);
    s.bits = 14;
    s.bg = 28.5 * 64;
    s.fg = 92 * 64;
    s.noise = 5.7 * 64;
    s.blur = 0.45;
    s.seed = 7;
    tr_place(&s, 203.2, 219.0, 1000, 46.0 * 1000 / 2471.0);
    tr_place(&s, 672.7, 573.1, 1000, 10.7 * 1000 / 2471.0);
    tr_place(&s, 1011.8, 539.1, 1000, 10.2 * 1000 / 2471.0);
    t = run(&s, BC_CORR_EXACT);
    print_message("half a tile: %u spheres, polarity %u, %d matched (rms %.4f px)\n", res.count, res.polarity,
                  t.matched, t.rms);
    assert_int_equal(res.count, 3);
    assert_int_equal(res.polarity, BC_POL_BRIGHT);
    assert_int_equal(t.matched, 3);
    assert_true(t.worst <= 0.12); /* all imprecise: 1 sigma 0.017 px (r 46), 0.033-0.037 (r 10), within 3 of it */
}

/* A ring and two equal overlapping spheres are not one sphere: never trusted. */
static void test_ring_and_pair_not_trusted(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    uint32_t k;
    int x, y;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.bg = 40;
    s.fg = 190;
    s.noise = 1;
    tr_place(&s, 800, 500, 800, 25 * 800 / 1500.0);
    tr_place(&s, 835, 500, 800, 25 * 800 / 1500.0);
    tr_render(&s, &fr);
    /* an annulus, outer radius 40 px, inner 26 px, at (300, 300) */
    for (y = 250; y <= 350; y++)
        for (x = 250; x <= 350; x++) {
            double d = hypot(x - 300.0, y - 300.0);
            if (d <= 40 && d >= 26) ((uint8_t *)fr.buf)[(size_t)y * fr.f.stride + (size_t)x] = 190;
        }
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    for (k = 0; k < res.count; k++) {
        print_message("blob at %.1f %.1f flags 0x%x\n", res.s[k].u / 65536.0, res.s[k].v / 65536.0,
                      res.s[k].flags);
        assert_true(res.s[k].flags & ~BC_FLAGS_INFO);
    }
}

/* 12-bit data LSB-aligned in 16-bit storage (a Mono12 camera) gives the
 * centres of the same data shifted to full scale, and saturates at 4095. */
static void test_12bit_same_as_full_scale(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    bc_result a;
    uint32_t k;
    size_t i, n;
    (void)st;
    grid_scene(&s, 1500, 0, 12, 30, 12, 9);
    s.bits = 12;
    s.bg = 40 * 16;
    s.fg = 190 * 16;
    s.noise = 2 * 16;
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &a));
    assert_int_equal(a.count, 12);
    n = (size_t)fr.f.width * fr.f.height;
    for (i = 0; i < n; i++) ((uint16_t *)fr.buf)[i] = (uint16_t)(((uint16_t *)fr.buf)[i] << 4);
    fr.f.bits = 16;
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    assert_int_equal(res.count, a.count);
    for (k = 0; k < a.count; k++) {
        double du = (a.s[k].u - res.s[k].u) / 65536.0, dv = (a.s[k].v - res.s[k].v) / 65536.0;
        assert_true(fabs(du) <= 0.001 && fabs(dv) <= 0.001);
        assert_int_equal(a.s[k].flags, res.s[k].flags);
        assert_int_equal(a.s[k].contrast, res.s[k].contrast);
        assert_int_equal(a.s[k].flags & ~(uint32_t)BC_FLAGS_MEASURED, 0); /* the 12 px ones may be imprecise */
    }
    /* bright spheres clipped at 4095 are saturated at 12 bits */
    for (i = 0; i < n; i++) {
        uint16_t v = (uint16_t)(((uint16_t *)fr.buf)[i] >> 4);
        ((uint16_t *)fr.buf)[i] = (uint16_t)(v > 2000 ? 4095 : v);
    }
    fr.f.bits = 12;
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_true(res.count >= 1);
    for (k = 0; k < res.count; k++) assert_true(res.s[k].flags & BC_FLAG_SATURATED);
}

/* Shading across each sphere (its grey changes from one side to the other)
 * pulls the step-edge outline: the core flags it, and never flags flat discs. */
static void test_shading_is_flagged(void **st)
{
    bcr_scene s;
    uint32_t k;
    (void)st;
    grid_scene(&s, 1500, 0, 15, 35, 12, 5);
    run(&s, BC_CORR_EXACT);
    for (k = 0; k < res.count; k++) {
        assert_false(res.s[k].flags & BC_FLAG_SHADED);
        assert_true(hypot(res.s[k].shade[0], res.s[k].shade[1]) < 459);
    }
    s.shade = 40; /* DN across one radius: the grey runs 150..230 over a sphere */
    run(&s, BC_CORR_EXACT);
    assert_int_equal(res.count, 12);
    for (k = 0; k < res.count; k++) {
        print_message("shade %.4f %.4f (sigma %.4f) flags 0x%x\n", res.s[k].shade[0] / 65536.0,
                      res.s[k].shade[1] / 65536.0, res.s[k].shade_noise / 65536.0, res.s[k].flags);
        assert_true(res.s[k].flags & BC_FLAG_SHADED);
    }
}

/* A Lambert lamp 34 degrees off the view rays steepens the inside of the edge on its side; under a
 * 1.2-2.5 px blur the slope harmonic's 2-6 px window is the blur's own rise and loses it, while the centre
 * moves 0.02-0.07 px (a review's spheres of r 100-260 px). The outlines at 20 % and 80 % of the contrast
 * are then not concentric (bc_sphere.level_shift): shaded, and no trusted centre 0.02 px off. The same
 * discs without the lamp, under the same blur, are not flagged. */
static void test_lamp_under_blur_is_flagged(void **st)
{
    static const double blur[3] = {1.2, 2.0, 2.5};
    bcr_scene s;
    tr_stats t;
    uint32_t k, b, shaded;
    (void)st;
    for (b = 0; b < 3; b++) {
        grid_scene(&s, 3000, 0, 90, 120, 3, 11);
        s.bg = 30;
        s.fg = 158.5; /* 120 + 0.35 x 110: the review's 120..230 DN sphere */
        s.noise = 1;
        s.blur = blur[b];
        t = run(&s, BC_CORR_EXACT);
        assert_int_equal(t.matched + t.flagged, 3);
        for (k = 0; k < res.count; k++) {
            print_message("flat, blur %.1f: levels %.4f %.4f (sigma %.4f) flags 0x%x\n", blur[b],
                          res.s[k].level_shift[0] / 65536.0, res.s[k].level_shift[1] / 65536.0,
                          res.s[k].level_noise / 65536.0, res.s[k].flags);
            assert_false(res.s[k].flags & BC_FLAG_SHADED);
        }
        s.lamp = 71.5;
        s.lamp_dir[0] = s.lamp_dir[1] = -0.4 / 0.9960;
        s.lamp_dir[2] = 0.82 / 0.9960;
        t = run(&s, BC_CORR_EXACT);
        print_message("lamp, blur %.1f: worst trusted %.4f px\n", blur[b], t.worst_trusted);
        assert_true(t.worst_trusted <= 0.02);
        for (k = 0, shaded = 0; k < res.count; k++) {
            print_message("  levels %.4f %.4f (sigma %.4f) flags 0x%x\n", res.s[k].level_shift[0] / 65536.0,
                          res.s[k].level_shift[1] / 65536.0, res.s[k].level_noise / 65536.0, res.s[k].flags);
            shaded += (res.s[k].flags & BC_FLAG_SHADED) != 0;
        }
        assert_int_equal(shaded, res.count);
    }
}

/* Candidates that are not measured are counted: specks below min_radius_px,
 * and a frame with no contrast is marked flat. */
static void test_unmeasured_are_counted(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    int i;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.bg = 40;
    s.fg = 190;
    tr_place(&s, 500, 500, 800, 20 * 800 / 1500.0);
    for (i = 0; i < 5; i++) tr_place(&s, 100 + 150 * i, 150, 800, 2.5 * 800 / 1500.0); /* 2.5 px specks */
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    assert_int_equal(res.count, 1);
    assert_int_equal(res.too_small, 5);
    assert_int_equal(res.flat, 0);
    memset(fr.buf, 77, (size_t)fr.f.stride * fr.f.height);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    assert_int_equal(res.count, 0);
    assert_int_equal(res.flat, 1);
}

/* Dark silhouettes on a backlight that falls from full at the right to 45 %
 * at the left and 35 % more into the corners: one global threshold takes the
 * dim side's background for spheres; per-tile thresholds follow the light. */
static void test_uneven_backlight(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    tr_stats t;
    int x, y;
    (void)st;
    grid_scene(&s, 1500, 0, 15, 30, 12, 6);
    s.bg = 230;
    s.fg = 20;
    s.noise = 1.5;
    tr_render(&s, &fr);
    for (y = 0; y < s.cam.height; y++)
        for (x = 0; x < s.cam.width; x++) {
            uint8_t *q = (uint8_t *)fr.buf + (size_t)y * fr.f.stride + (size_t)x;
            double dx = (x - s.cam.cx) / s.cam.cx, dy = (y - s.cam.cy) / s.cam.cy;
            double g = (0.45 + 0.55 * x / (s.cam.width - 1.0)) * (1 - 0.35 * (dx * dx + dy * dy) / 2);
            *q = (uint8_t)lround(*q * g);
        }
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    t = tr_compare(&s, &res);
    for (x = 0; x < (int)res.count; x++)
        if (res.s[x].flags & ~BC_FLAGS_INFO)
            print_message("  flagged at %.1f %.1f: 0x%x, area %u, levels %.4f %.4f (sigma %.4f)\n",
                          res.s[x].u / 65536.0, res.s[x].v / 65536.0, res.s[x].flags, res.s[x].area_px,
                          res.s[x].level_shift[0] / 65536.0, res.s[x].level_shift[1] / 65536.0,
                          res.s[x].level_noise / 65536.0);
    print_message("uneven backlight: local %u, %u spheres, matched %d rms %.4f worst %.4f flagged %d\n",
                  res.local_threshold, res.count, t.matched, t.rms, t.worst, t.flagged);
    assert_int_equal(res.local_threshold, 1);
    assert_int_equal(res.count, 12);
    assert_true(shaded_alone(&res) <= 1); /* here the one at (886, 518): levels 0.0122 px at 4.1 sigma */
    assert_int_equal(t.matched + shaded_alone(&res), 12);
    assert_true(t.rms <= 0.010);
    /* an even background keeps the one global threshold */
    run(&s, BC_CORR_EXACT);
    assert_int_equal(res.local_threshold, 0);
}

/* Issue 35: detection from a noise model. Small grey spheres, 44 DN above the
 * background with 3 DN of noise, cover 0.25 % of a 5 Mpx frame: Otsu splits
 * the background's noise there (the frame was refused as flat); every sphere
 * must be found and trusted, and the frame's noise measured. */
static void test_small_dim_spheres_on_large_frame(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    tr_stats t;
    int i;
    (void)st;
    centred_scene(&s, 2448, 2048, 2200);
    s.bg = 60;
    s.fg = 104;
    s.noise = 3;
    s.blur = 0.9;
    s.seed = 35;
    for (i = 0; i < 14; i++) /* radii 12-22 px at 1 m: r_mm = r_px / 2.2 */
        tr_place(&s, 250 + (i % 7) * 320.0 + 17 * (i / 7), 600 + (i / 7) * 800.0 + 23 * (i % 3), 1000,
                 (12 + (i * 10) / 13) / 2.2);
    tr_render(&s, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    t = tr_compare(&s, &res);
    for (i = 0; i < (int)res.count; i++)
        if (res.s[i].flags & ~BC_FLAGS_INFO)
            print_message("  flagged at %.1f %.1f: 0x%x, contrast %u, fit %.3f px (predicted %.3f)\n",
                          res.s[i].u / 65536.0, res.s[i].v / 65536.0, res.s[i].flags, res.s[i].contrast,
                          res.s[i].fit_rms_px / 65536.0, res.s[i].fit_pred_px / 65536.0);
    print_message(
        "14 small dim spheres: noise %.2f DN (truth 3), threshold %u, %u spheres, matched %d rms %.4f "
        "worst %.4f flagged %d\n",
        res.noise / 256.0, res.threshold, res.count, t.matched, t.rms, t.worst, t.flagged);
    assert_int_equal(res.flat, 0);
    /* all found; at this noise (the centres' 1 sigma is about 0.02 px) the shading
     * test may flag one of 14 */
    assert_int_equal(res.count, 14);
    assert_int_equal(t.matched + t.flagged, 14);
    assert_true(t.flagged <= 1);
    /* r 12-22 px at 44 DN over 3 DN: a 1 sigma of 0.02-0.03 px, so none is trusted to 0.02 px */
    assert_true(t.imprecise >= 12);
    assert_true(t.worst_trusted <= 0.02);
    assert_true(t.rms <= 0.05);
    assert_true(res.noise >= (uint16_t)(2.7 * 256) && res.noise <= (uint16_t)(3.3 * 256));
}

/* Spheres of different brightness in one frame: 200-DN discs and one 90-DN
 * disc on a 40-DN background (Otsu's split, 94-120 DN, is above the dim one).
 * The dim disc is found and trusted; each edge is measured at its own level. */
/* Renders a (with its noise) plus b minus b's background (b without noise:
 * blur is linear, so the sum is the frame of both scenes' spheres exactly). */
static void render_sum(const bcr_scene *a, const bcr_scene *b, tr_frame *fr)
{
    tr_frame fd;
    int x, y;
    const int bits = a->bits;
    tr_render(a, fr);
    tr_render(b, &fd);
    for (y = 0; y < a->cam.height; y++)
        for (x = 0; x < a->cam.width; x++) {
            size_t o = (size_t)y * fr->f.stride + (size_t)x * (bits > 8 ? 2u : 1u);
            int32_t va, vb, v;
            if (bits == 8) {
                va = ((uint8_t *)fr->buf)[o];
                vb = ((uint8_t *)fd.buf)[o];
            } else {
                uint16_t a16, b16;
                memcpy(&a16, (uint8_t *)fr->buf + o, 2);
                memcpy(&b16, (uint8_t *)fd.buf + o, 2);
                va = a16;
                vb = b16;
            }
            v = va + vb - (int32_t)b->bg;
            if (v < 0) v = 0;
            if (bits == 8)
                ((uint8_t *)fr->buf)[o] = (uint8_t)(v > 255 ? 255 : v);
            else {
                uint16_t w = (uint16_t)(v > 65535 ? 65535 : v);
                memcpy((uint8_t *)fr->buf + o, &w, 2);
            }
        }
    free(fd.buf);
}

static void test_dim_disc_among_bright(void **st)
{
    /* 200-DN discs and one dimmer disc on 40 DN: at 90 DN (0.31 of the bright contrast) the frame's threshold
     * finds it; at 60 DN (0.125) it is below that threshold, a quarter of the way to the bright class, and
     * the dim pass finds it; at 48 DN (8 DN, 4 sigma) nothing can */
    static const double dims[] = {90, 60, 48};
    size_t c;
    (void)st;
    for (c = 0; c < 3; c++) {
        bcr_scene s, d;
        tr_frame fr;
        bc_params p;
        tr_stats t;
        grid_scene(&s, 1500, 0, 15, 30, 12, 6);
        s.bg = 40;
        s.fg = 200;
        s.noise = 2;
        d = s;
        d.fg = dims[c];
        d.noise = 0;
        d.nspheres = 1;
        d.s[0] = s.s[5];
        s.s[5] = s.s[--s.nspheres]; /* the dim one replaces sphere 5 */
        render_sum(&s, &d, &fr);
        tr_params(&s, &p, BC_CORR_EXACT);
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        free(fr.buf);
        s.s[s.nspheres++] = d.s[0];
        t = tr_compare(&s, &res);
        print_message("disc at %.0f DN among 200-DN ones on 40: threshold %u, dim pass %u, %u spheres, matched %d "
                      "rms %.4f worst %.4f flagged %d\n",
                      dims[c], res.threshold, ws.dim, res.count, t.matched, t.rms, t.worst, t.flagged);
        assert_int_equal(res.other_polarity, 0); /* nothing dark stands out: no second pass */
        assert_int_equal(t.flagged, 0);
        assert_true(t.worst <= 0.03);
        assert_true(t.worst_trusted <= 0.02);
        if (c < 2) {
            assert_int_equal(res.count, 12);
            assert_int_equal(t.matched, 12);
            assert_int_equal(ws.dim, c == 1);
        } else {
            assert_int_equal(res.count, 11);
        }
    }
}

/* A bright panel (170 DN above a 30-DN background, the frame's middle third, top to bottom) with six dark
 * spheres in front of it and six dim bright ones beside it (40 DN: under a quarter of the panel's contrast).
 * The dark ones stand out of the panel by 140 DN but not of the background (the other polarity's thresholds
 * keep to it): they are the panel's holes, found on the panel's own level. The dim ones are found on the
 * background measured outside the panel (a tile beside it has the panel's level for its median otherwise).
 * Every sphere is found and measured; the panel is reported and flagged. */
static void test_panel_holes_and_dim_beside(void **st)
{
    int bits;
    (void)st;
    for (bits = 8; bits <= 12; bits += 4) {
        bcr_scene s, d;
        tr_frame fr, fd;
        bc_params p;
        tr_stats t;
        int i, x, y, dark = 0;
        const double sc = bits == 8 ? 1.0 : 16.0;
        const int x0 = 330, x1 = 1050; /* the panel: columns 1 and 2 of the grid */
        grid_scene(&s, 1500, 0, 15, 30, 12, 11);
        s.bits = bits;
        s.bg = 30 * sc;
        s.fg = 70 * sc;
        s.noise = 2 * sc;
        d = s;
        d.bg = 200 * sc;
        d.fg = 60 * sc;
        d.nspheres = 0;
        for (i = 0; i < 12; i++)
            if (i % 4 == 1 || i % 4 == 2) d.s[d.nspheres++] = s.s[i];
        s.nspheres = 0;
        for (i = 0; i < 12; i++)
            if (i % 4 == 0 || i % 4 == 3) s.s[s.nspheres++] = s.s[i];
        tr_render(&s, &fr);
        tr_render(&d, &fd);
        for (y = 0; y < s.cam.height; y++)
            for (x = x0; x < x1; x++) {
                const size_t bpp = bits > 8 ? 2u : 1u, o = (size_t)y * fr.f.stride + (size_t)x * bpp;
                memcpy((uint8_t *)fr.buf + o, (const uint8_t *)fd.buf + o, bpp);
            }
        free(fd.buf);
        for (i = 0; i < d.nspheres; i++) s.s[s.nspheres++] = d.s[i];
        tr_params(&s, &p, BC_CORR_EXACT);
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        free(fr.buf);
        t = tr_compare(&s, &res);
        for (i = 0; i < (int)res.count; i++) {
            dark += res.s[i].polarity == BC_POL_DARK;
            if (res.s[i].flags & ~(BC_FLAGS_INFO | (uint32_t)BC_FLAG_IMPRECISE))
                print_message("  flagged at %.1f %.1f: 0x%x, levels %.4f %.4f (sigma %.4f)\n", res.s[i].u / 65536.0,
                              res.s[i].v / 65536.0, res.s[i].flags, res.s[i].level_shift[0] / 65536.0,
                              res.s[i].level_shift[1] / 65536.0, res.s[i].level_noise / 65536.0);
        }
        print_message("panel, %d-bit: frame %s, dim pass %u, %u found (%d dark), matched %d rms %.4f worst %.4f "
                      "trusted worst %.4f flagged %d imprecise %d\n",
                      bits, res.polarity == BC_POL_DARK ? "dark" : "bright", ws.dim, res.count, dark, t.matched,
                      t.rms, t.worst, t.worst_trusted, t.flagged, t.imprecise);
        assert_int_equal(res.count, 13); /* the twelve and the panel */
        assert_int_equal(dark, 6);
        assert_true(shaded_alone(&res) <= 1); /* at 8 bits the dim one at (1242, 510), beside the panel */
        assert_int_equal(t.matched + shaded_alone(&res), 12);
        assert_int_equal(t.flagged, 1 + shaded_alone(&res)); /* the panel: truncated, not an ellipse */
        assert_int_equal(ws.dim, 1);
        /* the dim ones are imprecise (40 DN at 2 DN of noise: 1 sigma 0.014-0.018 px, within 2 sigma here) */
        assert_true(t.worst <= 0.06);
        assert_true(t.worst_trusted <= 0.02);
    }
}

/* What lies inside a sphere is no sphere, and a hole near its panel's edge is not trusted (a review's
 * cases). (1) A bright sphere of 200 px radius with three dark reflections (r 8-20 px, 100 DN below it)
 * and a dark printed ring (r 11-18): the sphere's blob spans 4 sigma of its moments along x and y like any
 * filled ellipse, so it is not searched for holes, and nothing inside it is reported (the ring's bright
 * inside included). (2) A dark sphere in front of a bright panel with a
 * lit spot of 10 px radius inside it: the sphere is found (the spot gives way), the spot is not reported;
 * a second panel overlaps the first 6 px beside it, and the seam's edge in its edge windows flags it. (3) A
 * dark sphere 5 px from the panel's corner edges, whose edges the panel pulls by 0.02 px: flagged. */
static void test_nothing_inside_a_sphere(void **st)
{
    bcr_scene s, c;
    tr_frame fr, fd;
    bc_params p;
    uint32_t i, dark = 0, trusted_bright = 0;
    int x, y;
    (void)st;
    /* (1) */
    vga_scene(&s, 1500);
    s.bg = 30;
    s.fg = 200;
    s.noise = 1;
    tr_place(&s, 320, 240, 1500, 200);
    c = s;
    c.bg = 100;
    c.fg = 0; /* adds -100 inside its discs */
    c.noise = 0;
    c.nspheres = 0;
    tr_place(&c, 250, 200, 1500, 20);
    tr_place(&c, 400, 230, 1500, 12);
    tr_place(&c, 330, 330, 1500, 8);
    tr_place(&c, 230, 320, 1500, 18); /* a printed ring: r 18 less its inside r 11, added back below */
    render_sum(&s, &c, &fr);
    c.bg = 0;
    c.fg = 100;
    c.nspheres = 0;
    tr_place(&c, 230, 320, 1500, 11);
    tr_render(&c, &fd);
    for (i = 0; i < (uint32_t)(s.cam.width * s.cam.height); i++) {
        const int v = ((uint8_t *)fr.buf)[i] + ((const uint8_t *)fd.buf)[i];
        ((uint8_t *)fr.buf)[i] = (uint8_t)(v > 255 ? 255 : v);
    }
    free(fd.buf);
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    for (i = 0; i < res.count; i++) dark += res.s[i].polarity == BC_POL_DARK;
    print_message("a sphere with three dark reflections and a printed ring: %u found, %u dark\n", res.count, dark);
    assert_int_equal(dark, 0);
    assert_int_equal(res.count, 1); /* the ring's inside, bright and parted from the sphere by it, is none */
    /* (2) and (3): a panel at x 100-540, y 60-420 (200 DN on 30); a dark sphere (r 40) with a lit spot, and a
     * dark sphere (r 20) 5 px inside the panel's top-left corner */
    vga_scene(&s, 1500);
    s.bg = 200;
    s.fg = 40;
    s.noise = 1;
    tr_place(&s, 380, 250, 1500, 40);
    tr_place(&s, 125.3, 85.6, 1500, 20);
    c = s;
    c.bg = 0;
    c.fg = 150; /* the spot: 40 + 150 DN */
    c.noise = 0;
    c.nspheres = 0;
    tr_place(&c, 392, 238, 1500, 10);
    render_sum(&s, &c, &fr);
    s.bg = 30;
    s.nspheres = 0;
    tr_render(&s, &fd);
    for (y = 0; y < s.cam.height; y++)
        for (x = 0; x < s.cam.width; x++)
            if (x < 100 || x >= 540 || y < 60 || y >= 420)
                ((uint8_t *)fr.buf)[(size_t)y * fr.f.stride + (size_t)x] =
                    ((const uint8_t *)fd.buf)[(size_t)y * fd.f.stride + (size_t)x];
            else if (x >= 426) /* a second panel, 15 DN darker, overlapping: its seam 6 px from the spotted one */
                ((uint8_t *)fr.buf)[(size_t)y * fr.f.stride + (size_t)x] -= 15;
    free(fd.buf);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    dark = 0;
    for (i = 0; i < res.count; i++) {
        const double u = res.s[i].u / 65536.0, v = res.s[i].v / 65536.0;
        print_message("  %s at %.2f %.2f flags 0x%x\n", res.s[i].polarity == BC_POL_DARK ? "dark" : "bright", u, v,
                      res.s[i].flags);
        if (res.s[i].polarity == BC_POL_DARK) {
            dark++;
            if (hypot(u - 380, v - 250) < 2) /* found whole despite its spot; the seam beside it: merged */
                assert_true(fabs(u - 380) < 0.05 && fabs(v - 250) < 0.05 && (res.s[i].flags & BC_FLAG_MERGED));
            if (hypot(u - 125.3, v - 85.6) < 2) assert_true(res.s[i].flags & BC_FLAG_MERGED);
        } else if (!(res.s[i].flags & ~BC_FLAGS_INFO))
            trusted_bright++;
    }
    print_message("a panel with a lit-spot sphere and a corner one: %u found, %u dark, %u bright trusted\n",
                  res.count, dark, trusted_bright);
    assert_int_equal(dark, 2);
    assert_int_equal(trusted_bright, 0);
}

/* An elongated blob (a streak, a spot of glare: axes 24 and 10 px) fits an
 * ellipse well but is no sphere's image near the centre of a 1500 px lens
 * (a/b there is 1.0): with the camera, model_mismatch, not trusted; the
 * sphere beside it stays trusted. */
static void test_elongated_blob_is_not_a_sphere(void **st)
{
    bcr_scene s;
    tr_frame fr;
    bc_params p;
    tr_stats t;
    int x, y;
    uint32_t k, streak = 0;
    (void)st;
    bcr_scene_default(&s);
    s.cam.fx = s.cam.fy = 1500;
    s.fg = 190;
    s.bg = 40;
    s.noise = 2;
    tr_place(&s, 400, 400, 800, 25 * 800 / 1500.0);
    tr_render(&s, &fr);
    for (y = 450; y < 650; y++)
        for (x = 800; x < 1000; x++) {
            /* an ellipse at (900, 550), semi-axes 24 and 10 px, 30 deg, with a 2 px ramp */
            const double dx = x - 900.0, dy = y - 550.0, c = cos(0.5236), sn = sin(0.5236);
            const double ex = (dx * c + dy * sn) / 24.0, ey = (-dx * sn + dy * c) / 10.0;
            const double d = (sqrt(ex * ex + ey * ey) - 1.0) * 10.0; /* ~px outside, along the minor axis */
            const double w = d < -1.0 ? 1.0 : d > 1.0 ? 0.0 : 0.5 - d / 2.0;
            uint8_t *q = (uint8_t *)fr.buf + (size_t)y * fr.f.stride + (size_t)x;
            *q = (uint8_t)(*q + (int)(w * 150.0 + 0.5));
        }
    tr_params(&s, &p, BC_CORR_EXACT);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    t = tr_compare(&s, &res);
    for (k = 0; k < res.count; k++)
        if (res.s[k].u > 800 * 65536) {
            streak++;
            print_message("elongated blob: a %.2f b %.2f px, rms %.3f px, flags 0x%x\n", res.s[k].ellipse.a / 65536.0,
                          res.s[k].ellipse.b / 65536.0, res.s[k].fit_rms_px / 65536.0, res.s[k].flags);
            assert_true(res.s[k].flags & BC_FLAG_MODEL_MISMATCH);
        }
    assert_int_equal(streak, 1);
    assert_int_equal(t.matched, 1); /* the sphere, trusted */
    assert_true(t.rms <= 0.02);
}


/* A bright sphere beside a dark one on grey (r 25 px): 2 px apart each pulls
 * the other's edge by up to 0.15 px, and both are merged (not trusted); 3.5
 * and 8 px apart both are trusted, within 0.02 px. */
static void test_side_by_side_is_merged(void **st)
{
    static const double gaps[] = {2.0, 3.5, 8.0}; /* 3.5-6 px: worst 0.0043-0.0112 px measured */
    size_t g;
    (void)st;
    for (g = 0; g < 3; g++) {
        bcr_scene s, d;
        tr_frame fr;
        bc_params p;
        tr_stats t;
        uint32_t k, merged = 0;
        bcr_scene_default(&s);
        s.cam.fx = s.cam.fy = 1500;
        s.bg = 120;
        s.fg = 210;
        s.noise = 1.5;
        tr_place(&s, 500.3, 400.6, 800, 25 * 800 / 1500.0);
        d = s;
        d.fg = 30;
        d.noise = 0;
        d.nspheres = 0;
        tr_place(&d, 500.3 + 50 + gaps[g], 400.6, 800, 25 * 800 / 1500.0);
        render_sum(&s, &d, &fr);
        s.s[s.nspheres++] = d.s[0];
        tr_params(&s, &p, BC_CORR_EXACT);
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        free(fr.buf);
        t = tr_compare(&s, &res);
        for (k = 0; k < res.count; k++) merged += (res.s[k].flags & BC_FLAG_MERGED) != 0;
        print_message("bright and dark %.1f px apart: %u spheres, %u merged, trusted %d (worst %.4f px)\n", gaps[g],
                      res.count, merged, t.matched, t.worst);
        if (g == 0) {
            assert_true(merged >= 2);
            assert_int_equal(t.matched, 0);
        } else {
            assert_int_equal(t.matched, 2);
            assert_true(t.worst <= 0.02);
        }
    }
}

/* A large disc on a background less than 4x darker (r 60 px, 200 on 60 DN,
 * 640 x 480): the tiles it covers hold its level for their background's
 * percentile; they take their neighbours' threshold, and the disc is found
 * whole (it was cut in two merged halves). */
static void test_large_disc_on_grey(void **st)
{
    bcr_scene s;
    tr_stats t;
    (void)st;
    vga_scene(&s, 800);
    s.bg = 60;
    s.fg = 200;
    s.noise = 1.5;
    tr_place(&s, 300.3, 200.7, 600, 60 * 600 / 800.0);
    t = run(&s, BC_CORR_EXACT);
    print_message("r 60 px disc, 200 on 60 DN: %u spheres, trusted %d, error %.4f px\n", res.count, t.matched, t.worst);
    assert_int_equal(res.count, 1);
    assert_int_equal(t.matched, 1);
    assert_true(t.worst <= 0.02);
}

/* A blurred flat disc is not limb darkening. A wide lens (f 599 px), a
 * 137 px sphere 28 deg off the axis, an optical blur of 1.82 px and no noise:
 * the blurred edge rises inside as it falls outside (0.09 of the contrast
 * each), and the coaxial correction, which read the rise as a ring light's
 * limb darkening, moved the exact centre 0.055 px and trusted it (the 1 sigma
 * was 0.003 px). The rise is now taken beyond the fall: no shift, the centre
 * within 0.01 px (0.0075 measured), trusted. A frame cut around the sphere:
 * the principal point lies outside it. */
static void test_blur_is_not_limb_darkening(void **st)
{
    bcr_scene s;
    tr_stats t;
    (void)st;
    bcr_scene_default(&s);
    s.cam.width = 400;
    s.cam.height = 400;
    s.cam.fx = s.cam.fy = 599.4;
    s.cam.cx = 200 + 65.2;
    s.cam.cy = 200 + 309.4;
    s.bg = 40 * 256.0;
    s.fg = 210 * 256.0;
    s.bits = 16;
    s.noise = 0;
    s.blur = 1.82;
    tr_place(&s, 200.3, 200.6, 94.5, 15);
    t = run(&s, BC_CORR_EXACT);
    print_message("blur 1.82 px, r 137 px at 28 deg, f 599 px: %u spheres, trusted %d, error %.4f px, "
                  "interior rise beyond the fall %.4f\n",
                  res.count, t.matched, t.worst, res.count ? res.s[0].shade_mean / 65536.0 : 0.0);
    assert_int_equal(res.count, 1);
    assert_int_equal(t.matched, 1);
    assert_true(t.worst <= 0.01);
    assert_true(res.s[0].shade_mean < 655); /* 0.01: below the coaxial rule's 0.011 */
}

/* A dark sphere whose centre is lit above the threshold (a coaxial lamp on a
 * steel ball against a bright ground): its blob is a ring, whose area is
 * 0.39 of what its second moments give a filled ellipse, and the blob stage
 * flagged it merged (15 isolated spheres of a 12 Mpx bench frame, seed
 * 83283). The outline is found inwards from the blob's box, so the hole does
 * not reach it: when it fits one ellipse cleanly and that ellipse holds the
 * blob's area, and the hole is not the ground showing through, the sphere is
 * one (bc_hollow_is_one). Two hollow spheres and a filled one, 8-bit: none
 * merged, each trusted within 0.02 px. A washer (the hole the ground) stays
 * merged. */
static void test_hollow_dark_sphere(void **st)
{
    bcr_scene s, c;
    tr_frame fr;
    bc_params p;
    tr_stats t;
    uint32_t i, merged = 0;
    const double u[3] = {160.3, 420.6, 300.2}, v[3] = {150.4, 170.8, 340.5};
    (void)st;
    vga_scene(&s, 1000);
    s.bg = 200;
    s.fg = 60;
    s.noise = 1;
    c = s;
    c.bg = 0;
    c.fg = 190; /* the centre, 60 + 190 DN: above the frame's threshold */
    c.noise = 0;
    c.nspheres = 0;
    for (i = 0; i < 3; i++) {
        tr_place(&s, u[i], v[i], 500, 25 * 500 / 1000.0);
        if (i < 2) tr_place(&c, u[i], v[i], 500, 12 * 500 / 1000.0);
    }
    render_sum(&s, &c, &fr);
    tr_params(&s, &p, BC_CORR_EXACT);
    p.det.polarity = BC_POL_DARK; /* the centres' sharp discs are bright objects of their own */
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    t = tr_compare(&s, &res);
    for (i = 0; i < res.count; i++) merged += (res.s[i].flags & BC_FLAG_MERGED) != 0;
    print_message("hollow dark spheres (a ring of blob each) and a filled one: %u spheres, %u merged, trusted %d, "
                  "worst %.4f px\n",
                  res.count, merged, t.matched, t.worst);
    assert_int_equal(res.count, 3);
    assert_int_equal(merged, 0);
    assert_int_equal(t.matched, 3);
    assert_true(t.worst <= 0.02);
    /* a washer: the same ring, its hole the ground (60 + 140 = 200 DN) showing through, stays merged */
    s.nspheres = c.nspheres = 1;
    c.fg = 140;
    render_sum(&s, &c, &fr);
    assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
    free(fr.buf);
    print_message("a washer (its hole the ground): %u spheres, flags 0x%x\n", res.count, res.count ? res.s[0].flags : 0);
    assert_int_equal(res.count, 1);
    assert_true(res.s[0].flags & BC_FLAG_MERGED);
}

/* A wide lens's corner (f 600 px, 64 deg off the axis, within the core's
 * 1.5 on the normalised plane): a sphere images with an axis ratio of 2.3,
 * which the blob stage took for two objects (its limit was 2 whatever the
 * field), and two such spheres side by side, 40 px apart across their
 * elongation, were merged for their semi-major axes' sum (56 px) although
 * 15 px of background parts them. Now the blob's limit follows the field
 * (1.25^2 (1 + x^2 + y^2) in the variance ratio) and the side-by-side rule
 * looks for a gap along the line joining the centres: three spheres (the
 * third 140 px nearer the axis), none
 * merged, each trusted within 0.02 px. */
static void test_wide_lens_elongated_spheres(void **st)
{
    bcr_scene s;
    tr_stats t;
    uint32_t i, merged = 0;
    const double f = 600, x0 = 1.38, off = 20 / 600.0 / 1.41421356;
    (void)st;
    bcr_scene_default(&s);
    s.cam.width = 320;
    s.cam.height = 240;
    s.cam.fx = s.cam.fy = f;
    s.cam.cx = 200 - x0 * f;
    s.cam.cy = 120 - x0 * f;
    s.bg = 40;
    s.fg = 190;
    s.noise = 0.5;
    tr_place(&s, s.cam.cx + (x0 - off) * f, s.cam.cy + (x0 + off) * f, 100, 2);
    tr_place(&s, s.cam.cx + (x0 + off) * f, s.cam.cy + (x0 - off) * f, 100, 2);
    tr_place(&s, s.cam.cx + x0 * f - 140, s.cam.cy + x0 * f, 100, 2);
    t = run(&s, BC_CORR_EXACT);
    for (i = 0; i < res.count; i++) {
        merged += (res.s[i].flags & BC_FLAG_MERGED) != 0;
        if (res.s[i].flags & ~BC_FLAGS_MEASURED) print_message("  sphere %u flags 0x%x\n", i, res.s[i].flags);
    }
    print_message("wide lens corner (x, y 1.38, f 600 px): %u spheres, %u merged, axes %.1f x %.1f px, trusted "
                  "%d, worst %.4f px\n",
                  res.count, merged, res.count ? res.s[0].ellipse.a / 65536.0 : 0.0,
                  res.count ? res.s[0].ellipse.b / 65536.0 : 0.0, t.matched, t.worst);
    assert_int_equal(res.count, 3);
    assert_int_equal(merged, 0);
    assert_int_equal(t.matched, 3);
    assert_true(t.worst <= 0.02);
}

/* Bright and dark spheres in one frame (steel beside ceramic) on a grey
 * background, 8 and 16 bits: every sphere found and trusted, each with its own
 * polarity; with the polarity set, only that one's. The two renders are
 * added (blur is linear), the dark set without noise: its edges are exact. */
static void test_both_polarities(void **st)
{
    int bits;
    (void)st;
    for (bits = 8; bits <= 16; bits += 8) {
        bcr_scene s, d;
        tr_frame fr;
        bc_params p;
        tr_stats t;
        int i, dark = 0;
        const double sc = bits == 8 ? 1.0 : 256.0;
        grid_scene(&s, 1500, 0, 15, 30, 12, 9);
        s.bits = bits;
        s.bg = 120 * sc;
        s.fg = 215 * sc;
        s.noise = 2 * sc;
        d = s;
        d.fg = 30 * sc;
        d.noise = 0;
        d.nspheres = 0;
        for (i = 0; i < 12; i += 2) d.s[d.nspheres++] = s.s[i + 1]; /* every other one is dark */
        s.nspheres = 0;
        for (i = 0; i < 12; i += 2) s.s[s.nspheres++] = s.s[i];
        render_sum(&s, &d, &fr);
        for (i = 0; i < d.nspheres; i++) s.s[s.nspheres++] = d.s[i];
        tr_params(&s, &p, BC_CORR_EXACT);
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        t = tr_compare(&s, &res);
        for (i = 0; i < (int)res.count; i++) dark += res.s[i].polarity == BC_POL_DARK;
        print_message("both polarities, %d-bit: frame %s, other searched %u, %u spheres (%d dark), matched %d "
                      "rms %.4f worst %.4f flagged %d\n",
                      bits, res.polarity == BC_POL_DARK ? "dark" : "bright", res.other_polarity, res.count, dark,
                      t.matched, t.rms, t.worst, t.flagged);
        assert_int_equal(res.other_polarity, 1);
        assert_int_equal(res.count, 12);
        assert_int_equal(dark, 6);
        /* the shaded test is a 3 sigma one: one flat disc of 12 may carry it (here the bright one at
         * (130, 522) at 8 bits does, shade cos 3.2 sigma, at global thresholds 125-167 as well) */
        assert_true(t.flagged <= 1);
        assert_int_equal(t.matched + t.flagged, 12);
        assert_true(t.worst <= 0.03);
        assert_true(t.worst_trusted <= 0.02);
        /* each sphere's polarity is its own: the ones placed dark are the dark ones */
        for (i = 0; i < (int)res.count; i++) {
            int k, best = 0;
            double bd = 1e30;
            for (k = 0; k < s.nspheres; k++) {
                double u, v, uu, vu, dd;
                bcr_truth(&s, k, &u, &v, &uu, &vu);
                dd = hypot(u - res.s[i].u / 65536.0, v - res.s[i].v / 65536.0);
                if (dd < bd) bd = dd, best = k;
            }
            assert_int_equal(res.s[i].polarity, best >= 6 ? BC_POL_DARK : BC_POL_BRIGHT);
        }
        /* the polarity set: that one's only */
        p.det.polarity = BC_POL_BRIGHT;
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        assert_int_equal(res.other_polarity, 0);
        assert_int_equal(res.count, 6);
        for (i = 0; i < (int)res.count; i++) assert_int_equal(res.s[i].polarity, BC_POL_BRIGHT);
        free(fr.buf);
    }
}

/* The frame's noise, from neighbour differences, within 10 % of the truth at
 * 0.5-8 DN (8-bit) and at 16 bits (3 DN, and 3 DN at 8-bit scale = 768 DN),
 * with spheres covering part of the frame. */
static void test_noise_is_measured(void **st)
{
    static const struct {
        int bits;
        double noise, fg, bg, want8;
    } c[] = {{8, 0.5, 200, 40, 0.5},
             {8, 3, 200, 40, 3},
             {8, 8, 200, 40, 8},
             {16, 3, 50000, 9000, 3 / 256.0},
             {16, 768, 50000, 9000, 3}};
    size_t k;
    (void)st;
    for (k = 0; k < sizeof c / sizeof c[0]; k++) {
        bcr_scene s;
        tr_frame fr;
        bc_params p;
        grid_scene(&s, 1500, 0, 15, 30, 12, 6);
        s.bits = c[k].bits;
        s.noise = c[k].noise;
        s.fg = c[k].fg;
        s.bg = c[k].bg;
        tr_render(&s, &fr);
        tr_params(&s, &p, BC_CORR_EXACT);
        assert_ok(bc_detect_spheres(&fr.f, &p, &ws, &res));
        free(fr.buf);
        print_message("noise %.3g DN at %d bits: measured %.4f DN at 8-bit scale (truth %.4f), %u spheres\n",
                      c[k].noise, c[k].bits, res.noise / 256.0, c[k].want8, res.count);
        /* Q8 at 8-bit scale: within 10 %, or one step of 1/256 DN */
        assert_true(fabs(res.noise - c[k].want8 * 256) <= fmax(0.1 * c[k].want8 * 256, 1.0));
        assert_int_equal(res.count, 12);
    }
}

static void test_invalid_arguments(void **st)
{
    static uint8_t img[64 * 64];
    bc_frame f = {img, 64, 64, 64, 8};
    bc_params p;
    (void)st;
    bc_params_default(&p);
    assert_err(bc_detect_spheres(NULL, &p, &ws, &res), BC_ERR_ARG);
    f.width = BC_MAX_WIDTH + 1;
    assert_err(bc_detect_spheres(&f, &p, &ws, &res), BC_ERR_BOUNDS);
    f.width = 64;
    f.stride = 63;
    assert_err(bc_detect_spheres(&f, &p, &ws, &res), BC_ERR_ARG);
    f.stride = 64;
    f.bits = 7;
    assert_err(bc_detect_spheres(&f, &p, &ws, &res), BC_ERR_FORMAT);
    f.bits = 8;
    p.correction = BC_CORR_EXACT; /* without a camera */
    assert_err(bc_detect_spheres(&f, &p, &ws, &res), BC_ERR_ARG);
}

/* Otsu on a sparse histogram of a small ROI (300 samples, 4 % of them on
 * the sphere): the threshold must fall between the classes. Before the
 * adaptive scaling every criterion rounded to 0 below ~512 samples and the
 * threshold landed in the background noise (found by the firmware tests). */
static void test_otsu_small_histogram(void **state)
{
    uint32_t h[256] = {0}, t = 0, lo = 0, hi = 0, k;
    (void)state;
    for (k = 0; k < 288; k++) h[28u + k % 5u]++;
    h[200] = 12;
    assert_ok(bc_otsu(h, &t, &lo, &hi));
    assert_true(t >= 32 && t < 200);
    assert_int_equal(hi, 200);
    /* and at the largest total (2^22 samples), no overflow: the same split */
    for (k = 0; k < 256; k++) h[k] *= 13981u;
    assert_ok(bc_otsu(h, &t, &lo, &hi));
    assert_true(t >= 32 && t < 200);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_otsu_small_histogram),
        cmocka_unit_test(test_exact_large_spheres),
        cmocka_unit_test(test_exact_distortion_and_small),
        cmocka_unit_test(test_dark_on_bright_16bit),
        cmocka_unit_test(test_center_3d_from_radius),
        cmocka_unit_test(test_half_arc_at_border),
        cmocka_unit_test(test_largest_sphere_in_corner_16bit),
        cmocka_unit_test(test_bad_frames_give_nothing_unflagged),
        cmocka_unit_test(test_merged_and_cut_are_flagged),
        cmocka_unit_test(test_glint_and_post_are_rejected),
        cmocka_unit_test(test_random_frames_no_ub),
        cmocka_unit_test(test_largest_frames),
        cmocka_unit_test(test_saturated_and_quarter_arc_are_flagged),
        cmocka_unit_test(test_invalid_arguments),
        cmocka_unit_test(test_sphere_on_stem),
        cmocka_unit_test(test_small_blurred_spheres_on_stems),
        cmocka_unit_test(test_stem_off_the_frame_is_not_a_cut),
        cmocka_unit_test(test_near_sphere_holding_half_a_tile),
        cmocka_unit_test(test_ring_and_pair_not_trusted),
        cmocka_unit_test(test_12bit_same_as_full_scale),
        cmocka_unit_test(test_shading_is_flagged),
        cmocka_unit_test(test_lamp_under_blur_is_flagged),
        cmocka_unit_test(test_unmeasured_are_counted),
        cmocka_unit_test(test_uneven_backlight),
        cmocka_unit_test(test_small_dim_spheres_on_large_frame),
        cmocka_unit_test(test_dim_disc_among_bright),
        cmocka_unit_test(test_panel_holes_and_dim_beside),
        cmocka_unit_test(test_nothing_inside_a_sphere),
        cmocka_unit_test(test_noise_is_measured),
        cmocka_unit_test(test_both_polarities),
        cmocka_unit_test(test_elongated_blob_is_not_a_sphere),
        cmocka_unit_test(test_side_by_side_is_merged),
        cmocka_unit_test(test_large_disc_on_grey),
        cmocka_unit_test(test_blur_is_not_limb_darkening),
        cmocka_unit_test(test_wide_lens_elongated_spheres),
        cmocka_unit_test(test_hollow_dark_sphere),
    };
    return cmocka_run_group_tests_name("detect", tests, NULL, NULL);
}
