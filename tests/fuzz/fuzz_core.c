/* libFuzzer harness: the whole per-frame job on arbitrary frames. The first
 * 12 bytes choose width, height, bit depth, polarity, ROI and correction;
 * the rest is pixel data, repeated to fill the frame. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_core.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* The largest frame the harness draws: 1024 x 776 pixels of 16 bits. */
#define FRAME_MAX (1024u * 776u * 2u)
#define GUARD 64u

/* The frame lives in one static buffer instead of a fresh malloc per input:
 * ASan maps a block this large anew each time, and its page faults and
 * unmapping took 45 % of the run. The bytes around the frame are poisoned by
 * hand, so that a read past either end is reported as it would be for a
 * malloc'ed block (the partial granule at the end included). */
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define HAVE_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) && !defined(HAVE_ASAN)
#define HAVE_ASAN 1
#endif
#ifdef HAVE_ASAN
#include <sanitizer/asan_interface.h>
#define POISON(p, n) ASAN_POISON_MEMORY_REGION((p), (n))
#define UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION((p), (n))
#else
#define POISON(p, n) ((void)(p), (void)(n))
#define UNPOISON(p, n) ((void)(p), (void)(n))
#endif

/* The pixel data repeated to fill n bytes, high bytes of 16-bit pixels
 * masked to the bit depth. The period is made a whole number of pixels, so
 * that the mask is applied once to the period and then the period is
 * doubled by memcpy. Not coverage-instrumented: a per-byte loop here took
 * 40 % of the run, with no branch of the core in it. */
#if defined(__clang__)
#define NO_COVERAGE __attribute__((no_sanitize("coverage")))
#else
#define NO_COVERAGE
#endif
NO_COVERAGE static void fill(uint8_t *img, size_t n, const uint8_t *src, size_t m, uint32_t bpp,
                             uint8_t hi_mask)
{
    size_t have = m < n ? m : n, k;
    memcpy(img, src, have);
    if (bpp == 2u && (have & 1u) && have < n) img[have++] = src[0];
    if (bpp == 2u)
        for (k = 1; k < have; k += 2) img[k] &= hi_mask;
    while (have < n) {
        size_t c = have < n - have ? have : n - have;
        memcpy(img + have, img, c);
        have += c;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static bc_workspace ws; /* harness-only state; the core itself has none */
    static bc_result res;
    static uint8_t buf[GUARD + FRAME_MAX + GUARD];
    bc_frame f;
    bc_params p;
    uint32_t w, h, bpp, i;
    size_t n;
    uint8_t *img;
    if (size < 13) return 0;
    w = 8u + ((uint32_t)data[0] | (uint32_t)data[1] << 8) % 1017u;
    h = 8u + ((uint32_t)data[2] | (uint32_t)data[3] << 8) % 769u;
    f.bits = (uint8_t)(data[4] & 1 ? 8 : 9 + data[4] % 8);
    bpp = f.bits > 8 ? 2u : 1u;
    n = (size_t)w * h * bpp;
    if (n > FRAME_MAX) abort(); /* the size draw above bounds it */
    img = buf + GUARD;
    fill(img, n, data + 12, size - 12, bpp, bpp == 2 ? (uint8_t)((1u << (f.bits - 8)) - 1u) : 0xFFu);
    POISON(buf, GUARD);
    POISON(img + n, sizeof buf - GUARD - n);
    f.data = img;
    f.width = w;
    f.height = h;
    f.stride = w * bpp;
    bc_params_default(&p);
    p.det.polarity = (uint8_t)(data[5] % 3);
    if (data[6] & 1) {
        p.det.roi[0] = (uint16_t)(data[7] % w);
        p.det.roi[1] = (uint16_t)(data[8] % h);
        p.det.roi[2] = (uint16_t)(p.det.roi[0] + 1 + data[9] % w);
        p.det.roi[3] = (uint16_t)(p.det.roi[1] + 1 + data[10] % h);
    }
    if (data[11] & 1) {
        p.has_camera = 1;
        p.correction = BC_CORR_EXACT;
        p.cam.fx = p.cam.fy = (bc_q16_t)((16 + data[11]) * 65536);
        p.cam.cx = (bc_q16_t)(w * 32768u);
        p.cam.cy = (bc_q16_t)(h * 32768u);
        p.cam.dist[0] = (bc_q28_t)(((int32_t)data[6] - 128) * (1 << 20));
        p.radius_mm = 10 * 65536;
    }
    if (bc_detect_spheres(&f, &p, &ws, &res) == BC_OK) {
        if (res.count > BC_MAX_SPHERES) abort();
        for (i = 0; i < res.count; i++)
            if (res.s[i].edge_points > res.s[i].rays || res.s[i].rays > BC_MAX_EDGE_POINTS) abort();
    }
    UNPOISON(buf, sizeof buf);
    return 0;
}
