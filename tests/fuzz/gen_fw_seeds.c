/* Writes the seed corpus of fuzz_fw: scripts in the event format that
 * tests/fuzz/fuzz_fw.c describes (byte 0 the link read size, then events).
 *
 *   cc -std=c99 -Icommon/include tests/fuzz/gen_fw_seeds.c common/src/bc_*.c \
 *      -o build/gen_fw_seeds && build/gen_fw_seeds tests/fuzz/corpus/fw
 *
 * session:        PING "SESS", INFO, STATS, READ_PARAMS, an unknown type,
 *                 a duplicate, a bit-flipped frame, garbage, an idle read.
 * commit_reset:   upload and commit the defaults (slot 0), reset, upload
 *                 and commit a patched set (slot 1), reset, INFO, READ.
 * commit_capture: upload a whole payload with a camera and the exact
 *                 correction, commit, then a software trigger.
 * triggers:       STREAM_START (period 5 ms, debounce 1 ms), edges on
 *                 time, a bounce, a missing trigger, sensor faults (timeout,
 *                 half height, wrong format, short buffer), a cut link.
 * powercut:       commit the defaults, then a power cut at the second write
 *                 of the next commit (the program), a restart, a reset and
 *                 a third commit.
 */
#include <stdio.h>
#include <string.h>

#include "ballcal/bc_core.h"
#include "ballcal/bc_le.h"
#include "ballcal/bc_link.h"
#include "ballcal/bc_pblock.h"
#include "fw_script.h"

typedef struct seed {
    uint8_t b[4096];
    size_t n;
} seed;

static void put(seed *s, uint8_t v)
{
    if (s->n < sizeof s->b) s->b[s->n++] = v;
}

static void frame(seed *s, uint8_t tag_bits, uint8_t type, const void *pl, uint32_t len)
{
    uint32_t k;
    put(s, (uint8_t)(FRAME | tag_bits));
    put(s, type);
    put(s, (uint8_t)len);
    put(s, (uint8_t)(len >> 8));
    for (k = 0; k < len; k++) put(s, ((const uint8_t *)pl)[k]);
}

static int save(const char *dir, const char *name, const seed *s)
{
    char path[512];
    FILE *f;
    snprintf(path, sizeof path, "%s/%s", dir, name);
    f = fopen(path, "wb");
    if (!f || s->n >= sizeof s->b || fwrite(s->b, 1, s->n, f) != s->n || fclose(f) != 0) {
        fprintf(stderr, "gen_fw_seeds: cannot write %s\n", path);
        return 1;
    }
    printf("%s: %zu bytes\n", path, s->n);
    return 0;
}

int main(int argc, char **argv)
{
    static seed s;
    bc_params p;
    uint8_t blk[BC_PBLOCK_SIZE], pl[8];
    size_t o;
    int k;
    if (argc != 2) {
        fprintf(stderr, "usage: gen_fw_seeds DIR\n");
        return 2;
    }

    memset(&s, 0, sizeof s);
    put(&s, 63); /* reads of 64 bytes */
    frame(&s, 0, BC_MSG_PING, "SESS", 4);
    frame(&s, 0, BC_MSG_INFO, NULL, 0);
    frame(&s, 0, BC_MSG_STATS, NULL, 0);
    frame(&s, 0, BC_MSG_READ_PARAMS, NULL, 0);
    frame(&s, 0, 0x33, NULL, 0);                  /* unknown command type */
    frame(&s, 8, BC_MSG_INFO, NULL, 0);           /* the same sequence number again */
    frame(&s, 16 | 3 << 5, BC_MSG_INFO, NULL, 0); /* bit 3 of ... */
    put(&s, 9);                                   /* ... byte 9 flipped (the CRC) */
    put(&s, RAW);
    put(&s, 5);
    for (k = 0; k < 5; k++) put(&s, (uint8_t)(0xBC + k));
    put(&s, IDLE);
    frame(&s, 0, BC_MSG_PING, "x", 1);
    if (save(argv[1], "session", &s)) return 1;

    memset(&s, 0, sizeof s);
    put(&s, 31); /* reads of 32 bytes */
    put(&s, UPLOAD);
    put(&s, 0);  /* no patches: the defaults */
    put(&s, 63); /* WRITE_PARAMS of 64 bytes */
    frame(&s, 0, BC_MSG_RESET, NULL, 0);
    put(&s, PAUSE);
    put(&s, UPLOAD);
    put(&s, 1); /* one patch: the low byte of min_contrast (payload offset 4) */
    put(&s, 4);
    put(&s, 33);
    put(&s, 16); /* WRITE_PARAMS of 17 bytes */
    frame(&s, 0, BC_MSG_RESET, NULL, 0);
    put(&s, PAUSE);
    frame(&s, 0, BC_MSG_INFO, NULL, 0);
    frame(&s, 0, BC_MSG_READ_PARAMS, NULL, 0);
    if (save(argv[1], "commit_reset", &s)) return 1;

    memset(&s, 0, sizeof s);
    put(&s, 16); /* reads of 17 bytes */
    bc_params_default(&p);
    p.has_camera = 1;
    p.correction = BC_CORR_EXACT;
    p.cam.fx = p.cam.fy = 300 * 65536;
    p.cam.cx = (bc_q16_t)(31.5 * 65536);
    p.cam.cy = (bc_q16_t)(23.5 * 65536);
    p.radius_mm = 12 * 65536; /* the harness scene: r 12 at z 300 */
    if (bc_pblock_encode(&p, 0, blk, sizeof blk) != BC_OK) return 1;
    put(&s, UPLOAD | 8);
    for (k = 0; k < (int)BC_PBLOCK_PAYLOAD_V1; k++) put(&s, blk[BC_PBLOCK_HEADER + k]);
    put(&s, 127); /* WRITE_PARAMS of 128 bytes */
    frame(&s, 0, BC_MSG_TRIGGER, NULL, 0);
    frame(&s, 0, BC_MSG_STATS, NULL, 0);
    if (save(argv[1], "commit_capture", &s)) return 1;

    memset(&s, 0, sizeof s);
    put(&s, 7); /* reads of 8 bytes */
    o = 0;
    bc_le_put32(pl, &o, 5000); /* period, us */
    bc_le_put32(pl, &o, 1000); /* debounce, us */
    frame(&s, 0, BC_MSG_STREAM_START, pl, 8);
    put(&s, EDGE);
    put(&s, 99); /* 5 ms */
    put(&s, EDGE);
    put(&s, 99);
    put(&s, EDGE);
    put(&s, 3); /* 200 us: a bounce */
    put(&s, EDGE);
    put(&s, 255); /* 12.8 ms: two missing triggers */
    put(&s, FAULT);
    put(&s, 1); /* dequeue timeout */
    put(&s, 0);
    put(&s, EDGE);
    put(&s, 99);
    for (k = 4; k <= 6; k++) { /* half height, wrong format, short buffer */
        put(&s, FAULT);
        put(&s, (uint8_t)k);
        put(&s, 0);
        put(&s, EDGE);
        put(&s, 99);
    }
    put(&s, CUT);
    frame(&s, 0, BC_MSG_STATS, NULL, 0);
    frame(&s, 0, BC_MSG_STREAM_STOP, NULL, 0);
    if (save(argv[1], "triggers", &s)) return 1;

    memset(&s, 0, sizeof s);
    put(&s, 31);
    put(&s, UPLOAD);
    put(&s, 0);
    put(&s, 63);
    put(&s, FAULT);
    put(&s, 0x80); /* the flash ... */
    put(&s, 1);    /* ... loses power after one write: the erase lands, the program is torn */
    put(&s, UPLOAD);
    put(&s, 1);
    put(&s, 4);
    put(&s, 40);
    put(&s, 127);
    frame(&s, 0, BC_MSG_RESET, NULL, 0);
    put(&s, PAUSE);
    put(&s, UPLOAD);
    put(&s, 0);
    put(&s, 0); /* WRITE_PARAMS of 1 byte */
    frame(&s, 0, BC_MSG_READ_PARAMS, NULL, 0);
    if (save(argv[1], "powercut", &s)) return 1;
    return 0;
}
