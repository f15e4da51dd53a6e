/* libFuzzer harness: the board's link decoder and command handler
 * (firmware/fw.c) with the sim board's sensor, flash and trigger line.
 *
 * Mutated bytes alone almost never carry a valid frame CRC, let alone a
 * parameter block with its own CRC and a COMMIT naming it, so a harness fed
 * raw bytes tests the decoder and little of the handler. This one reads its
 * input as a script of events, and encodes what needs encoding:
 *
 *   byte 0          link read size, 1 + b % 64
 *   then events, tag byte t, op t % 8:
 *   0 RAW      n, n bytes sent verbatim (garbage, torn or forged frames)
 *   1 FRAME    type, len16, payload: one frame with a valid CRC; t & 8 reuses
 *              the last sequence number (a duplicate), t & 16 flips bit
 *              (next byte) of it
 *   2 UPLOAD   k, k x (offset, value) patched into the payload of the
 *              default parameter block (t & 8: the whole payload, 118 bytes),
 *              its CRC fixed; then chunk size, WRITE_PARAMS frames of that
 *              size, and a COMMIT naming the block's CRC
 *   3 EDGE     dt: a trigger edge dt x 50 us after the last one (bounces,
 *              double and missing triggers)
 *   4 FAULT    kind, count: the sensor's next `count` dequeues fail so,
 *              or (kind & 0x80) the flash loses power after count % 8
 *              writes (from now on, across events), and the board
 *              restarts when it is back
 *   5 CUT      the link read fails once (cable pulled)
 *   6 IDLE     the link read returns no bytes (a partial frame is dropped)
 *   7 PAUSE    one pass of the board loop with nothing on the link
 *
 * After every event: the parameters in force pass their range check and are
 * what the flash would boot (nothing stored is lost, never a mix), and they
 * change only with the sequence number, which never goes back; after an
 * UPLOAD on a link with nothing pending they are the old set or the
 * uploaded one, whole. The board's own frames must always decode. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_le.h"
#include "ballcal/bc_pblock.h"
#include "fw.h"
#include "fw_script.h"
#include "param_store.h"
#include "sim_board.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_sensor.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

typedef struct io {
    uint8_t out[4 * BC_LINK_MAX_FRAME]; /* bytes of the current event, to the board */
    size_t n, pos, chunk;
    int cut;              /* the next read fails */
    bc_link_decoder host; /* decodes what the board answers */
} io;

static int l_read(void *ctx, uint8_t *buf, uint32_t cap, uint32_t t)
{
    io *x = ctx;
    size_t n = x->n - x->pos;
    (void)t;
    if (x->cut) {
        x->cut = 0;
        return BC_ERR_IO;
    }
    if (n > x->chunk) n = x->chunk;
    if (n > cap) n = cap;
    memcpy(buf, x->out + x->pos, n);
    x->pos += n;
    return (int)n;
}
static int l_write(void *ctx, const uint8_t *buf, uint32_t n, uint32_t t)
{
    io *x = ctx;
    uint32_t i;
    bc_link_frame f;
    (void)t;
    for (i = 0; i < n; i++) {
        int r = bc_link_feed(&x->host, buf[i], &f);
        if (r < 0) abort(); /* the board's own frames always decode */
        while (r > 0) r = bc_link_poll(&x->host, &f);
    }
    return (int)n;
}
static const bc_link_ops ops = {l_read, l_write};

/* The script: bytes are taken from the front, 0 once it is used up. */
typedef struct script {
    const uint8_t *p;
    size_t n;
    uint16_t seq; /* the host's last link sequence number */
} script;
static uint8_t take(script *s)
{
    if (s->n == 0) return 0;
    s->n--;
    return *s->p++;
}
static void put_frame(io *x, uint8_t type, uint16_t seq, const uint8_t *pl, uint32_t len)
{
    int n = bc_link_encode(type, seq, pl, len, x->out + x->n, sizeof x->out - x->n);
    if (n < 0) abort(); /* the script never asks for more than one event's room */
    x->n += (size_t)n;
}
static void encode(const bc_params *p, uint8_t blk[BC_PBLOCK_SIZE])
{
    if (bc_pblock_encode(p, 0, blk, BC_PBLOCK_SIZE) != BC_OK) abort();
}
/* Two parameter sets are the same when their blocks are (no padding compared). */
static int same_params(const bc_params *a, const bc_params *b)
{
    uint8_t x[BC_PBLOCK_SIZE], y[BC_PBLOCK_SIZE];
    encode(a, x);
    encode(b, y);
    return memcmp(x, y, sizeof x) == 0;
}
static uint64_t now_fn(void *ctx)
{
    return (*(uint64_t *)ctx) += 10;
}
static const bc_clock_ops clk = {now_fn};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static sim_scene scene;
    static sim_sensor sen;
    static sim_gpio gpio;
    static sim_flash sf;
    static uint8_t mem[64 * 1024];
    static bc_workspace ws;
    static bc_result res;
    static bc_fw fw;
    static uint64_t now;
    static int ready;
    static io x;
    static bc_store boot;
    static uint8_t cur[BC_PBLOCK_SIZE];
    bc_board b;
    bc_flash fl;
    script in;
    uint64_t edge_us;
    if (size < 1) return 0;
    if (!ready) { /* the scene and its render are kept across inputs */
        memset(&scene, 0, sizeof scene);
        bcr_scene_default(&scene.base);
        scene.base.cam.width = 64;
        scene.base.cam.height = 48;
        scene.base.cam.fx = scene.base.cam.fy = 300;
        scene.base.cam.cx = 31.5;
        scene.base.cam.cy = 23.5;
        scene.base.ss = 2;
        scene.base.s[0].c[2] = 300;
        scene.base.s[0].r = 12;
        scene.base.nspheres = 1;
        scene.npos = 1;
        sim_sensor_init(&sen, &scene);
        ready = 1;
    }
    /* every input starts from the same state: erased flash, clock 0, no
     * sensor fault, the same noise */
    sim_sensor_fault(&sen, SIM_FAULT_NONE, 0);
    sen.noise_ctr = 0;
    now = edge_us = 0;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, sizeof mem, 4096, 256);
    fl = sim_flash_dev(&sf);
    sim_gpio_init(&gpio, (bc_clock){&clk, &now}, 0, 0);
    /* the first byte's top bit: a free-running camera at 200 fps, else one triggered by the line */
    sim_sensor_free_run(&sen, data[0] & 0x80u ? 5000u : 0u, 300u, &gpio, (bc_clock){&clk, &now}, 0, data[0]);
    if (!(data[0] & 0x80u)) {
        gpio.wire = sim_sensor_expose;
        gpio.wire_ctx = &sen;
    }
    b = sim_board("fuzz", &sen, (bc_clock){&clk, &now});
    if (data[0] & 0x80u) sim_free_run_window(5000u, 300u, &b);
    b.flash = &fl;
    b.trigger = sim_trigger_dev(&gpio);
    b.link = (bc_link){&ops, &x};
    memset(&x, 0, sizeof x);
    x.chunk = 1u + data[0] % 64u;
    bc_link_decoder_init(&x.host);
    memset(&fw, 0, sizeof fw);
    if (bc_fw_init(&fw, &b, &ws, &res) != BC_OK) abort();
    encode(&fw.store.params, cur); /* the set in force, encoded, as of the last event */
    in.p = data + 1;
    in.n = size - 1;
    in.seq = 1;
    while (in.n > 0) {
        uint8_t t = take(&in), old[BC_PBLOCK_SIZE], up[BC_PBLOCK_SIZE], now_blk[BC_PBLOCK_SIZE],
                boot_blk[BC_PBLOCK_SIZE];
        uint32_t old_seq = fw.store.seq;
        int uploaded = 0, clean = fw.dec.have == 0; /* no frame of an earlier event pending */
        x.n = x.pos = 0;
        memcpy(old, cur, sizeof old);
        switch (t % 8u) {
        case RAW: {
            size_t n = take(&in);
            while (n-- > 0 && in.n > 0) x.out[x.n++] = take(&in);
            break;
        }
        case FRAME: {
            uint8_t type = take(&in), pl[BC_LINK_MAX_PAYLOAD];
            uint32_t len = (take(&in) | (uint32_t)take(&in) << 8) % (BC_LINK_MAX_PAYLOAD + 1u), k;
            for (k = 0; k < len && in.n > 0; k++) pl[k] = take(&in);
            if (!(t & 8u)) in.seq++;
            put_frame(&x, type, in.seq, pl, k);
            if (t & 16u) x.out[take(&in) % x.n] ^= (uint8_t)(1u << (t >> 5));
            break;
        }
        case UPLOAD: {
            bc_params p;
            uint32_t k = t & 8u ? 0u : take(&in) % 9u, off, len, chunk;
            size_t o = BC_PBLOCK_SIZE - 4u;
            uint8_t m[4 + 128], crc[4];
            bc_params_default(&p);
            encode(&p, up);
            if (t & 8u)
                for (off = 0; off < BC_PBLOCK_PAYLOAD_V1; off++) up[BC_PBLOCK_HEADER + off] = take(&in);
            else
                while (k-- > 0) {
                    off = BC_PBLOCK_HEADER + take(&in) % BC_PBLOCK_PAYLOAD_V1;
                    up[off] = take(&in);
                }
            bc_le_put32(up, &o, bc_crc32(0, up, BC_PBLOCK_SIZE - 4u));
            chunk = 1u + take(&in) % 128u;
            for (off = 0; off < BC_PBLOCK_SIZE; off += len) {
                len = BC_PBLOCK_SIZE - off < chunk ? BC_PBLOCK_SIZE - off : chunk;
                o = 0;
                bc_le_put16(m, &o, (uint16_t)off);
                bc_le_put16(m, &o, BC_PBLOCK_SIZE);
                memcpy(m + 4, up + off, len);
                put_frame(&x, BC_MSG_WRITE_PARAMS, ++in.seq, m, 4 + len);
            }
            o = 0;
            bc_le_put32(crc, &o, bc_crc32(0, up, BC_PBLOCK_SIZE));
            put_frame(&x, BC_MSG_COMMIT, ++in.seq, crc, 4);
            uploaded = 1;
            break;
        }
        case EDGE:
            edge_us += 50u * (1u + take(&in));
            if (now < edge_us) now = edge_us;
            sim_gpio_edge(&gpio, edge_us);
            break;
        case FAULT: {
            uint8_t kind = take(&in), count = take(&in);
            if (kind & 0x80u)
                sf.budget = count % 8u; /* the flash loses power after this many writes */
            else
                sim_sensor_fault(&sen, kind % 8, 1 + count % 4);
            break;
        }
        case CUT:
            x.cut = 1;
            break;
        default:
            break;
        }
        if (x.n == 0) {
            if (bc_fw_step(&fw, 0, 0) != BC_OK) abort(); /* an idle, cut or pause pass */
        }
        while (x.pos < x.n)
            if (bc_fw_step(&fw, 0, 0) != BC_OK) abort();
        if (!sf.powered) {
            /* The power came back: the flash boots the set in force or, if
             * the cut fell after the new block was whole, the next one. Then
             * the board restarts, as a real one would. */
            sim_flash_power_on(&sf);
            memset(&boot, 0, sizeof boot);
            if (bc_store_boot(&fl, &boot) != BC_OK) abort();
            if (bc_params_check(&boot.params) != BC_OK) abort();
            if (!(boot.seq == fw.store.seq && same_params(&boot.params, &fw.store.params)) &&
                boot.seq != fw.store.seq + 1u)
                abort();
            bc_fw_shutdown(&fw);
            memset(&fw, 0, sizeof fw);
            if (bc_fw_init(&fw, &b, &ws, &res) != BC_OK) abort();
            bc_link_decoder_init(&x.host);
        }
        /* what is in force passes its range check (encode aborts otherwise)
         * and is what the flash boots */
        memset(&boot, 0, sizeof boot);
        if (bc_store_boot(&fl, &boot) != BC_OK) abort();
        encode(&fw.store.params, now_blk);
        encode(&boot.params, boot_blk);
        if (boot.seq != fw.store.seq || memcmp(boot_blk, now_blk, sizeof now_blk) != 0) abort();
        memcpy(cur, now_blk, sizeof cur);
        if (fw.store.seq < old_seq) abort(); /* the sequence never goes back */
        if (uploaded && clean && fw.store.seq != old_seq) {
            /* a new set on a link with nothing pending: one sequence number
             * on, and exactly the uploaded block's values. (Bytes an earlier
             * event left in the decoder, such as a header whose length was
             * flipped upwards, can hold that event's frames back until these
             * arrive; then its commit lands here, rightly.) */
            bc_params want;
            uint32_t s2;
            if (fw.store.seq != old_seq + 1u) abort();
            if (bc_pblock_decode(up, BC_PBLOCK_SIZE, &want, &s2) != BC_OK) abort();
            if (!same_params(&want, &fw.store.params)) abort();
        } else if (memcmp(old, now_blk, sizeof old) != 0 && fw.store.seq == old_seq) {
            abort(); /* the set changed without a commit */
        }
    }
    (void)bc_fw_step(&fw, 0, 0); /* an idle read: partial frames dropped */
    bc_fw_shutdown(&fw);
    return 0;
}
