/*
 * The board firmware (firmware/fw.c) on the sim board's parts: the command
 * handler through a link that drops, duplicates, corrupts, truncates and
 * reorders frames and inserts garbage (every command applied once, none
 * twice, every flash verified), the trigger rules (bounce, double trigger,
 * trigger while busy, missing trigger, driver FIFO overflow), sensor faults,
 * factory defaults, and version refusal.
 */
#include "bc_test.h"

#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_le.h"
#include "fw.h"
#include "sim_board.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_sensor.h"

/* ---- an in-memory link with fault injection ------------------------------------ */

#define QCAP (1u << 16)
typedef struct queue {
    uint8_t b[QCAP];
    uint32_t n;
} queue;

typedef struct chan {
    queue h2b, b2h;
    int fault_pct; /* per frame, each direction */
    uint8_t held[BC_LINK_MAX_FRAME + 8];
    uint32_t held_n; /* a frame held back to be delivered after the next (reorder) */
    int held_dir;
    uint32_t faults;
    uint64_t rng;
} chan;

static uint32_t rnd(chan *c)
{
    c->rng ^= c->rng << 13;
    c->rng ^= c->rng >> 7;
    c->rng ^= c->rng << 17;
    return (uint32_t)(c->rng >> 11);
}

static void q_put(queue *q, const uint8_t *b, uint32_t n)
{
    if (q->n + n > QCAP) n = QCAP - q->n; /* a full queue loses bytes, as a stalled pipe would */
    memcpy(q->b + q->n, b, n);
    q->n += n;
}

/* Sends one frame through the faulty channel in direction dir (0: to board). */
static void send_faulty(chan *c, int dir, const uint8_t *b, uint32_t n)
{
    queue *q = dir ? &c->b2h : &c->h2b;
    uint8_t tmp[BC_LINK_MAX_FRAME + 8];
    if (n > sizeof tmp) n = sizeof tmp;
    memcpy(tmp, b, n);
    if ((int)(rnd(c) % 100u) < c->fault_pct) {
        c->faults++;
        switch (rnd(c) % 6u) {
        case 0: /* drop */
            return;
        case 1: /* duplicate */
            q_put(q, tmp, n);
            break;
        case 2: /* bit flip */
            tmp[rnd(c) % n] ^= (uint8_t)(1u << (rnd(c) % 8u));
            break;
        case 3: /* truncate */
            n = 1u + rnd(c) % (n - 1u);
            break;
        case 4: { /* garbage first */
            uint8_t g[16];
            uint32_t i;
            for (i = 0; i < sizeof g; i++) g[i] = (uint8_t)rnd(c);
            q_put(q, g, sizeof g);
            break;
        }
        case 5: /* reorder: deliver after the next frame */
            if (!c->held_n) {
                memcpy(c->held, tmp, n);
                c->held_n = n;
                c->held_dir = dir;
                return;
            }
            break;
        }
    }
    q_put(q, tmp, n);
    if (c->held_n && c->held_dir == dir) {
        q_put(q, c->held, c->held_n);
        c->held_n = 0;
    }
}

static int l_read(void *ctx, uint8_t *buf, uint32_t cap, uint32_t timeout_ms)
{
    chan *c = ctx;
    uint32_t n = c->h2b.n < cap ? c->h2b.n : cap;
    (void)timeout_ms;
    memcpy(buf, c->h2b.b, n);
    memmove(c->h2b.b, c->h2b.b + n, c->h2b.n - n);
    c->h2b.n -= n;
    return (int)n;
}
static int l_write(void *ctx, const uint8_t *buf, uint32_t n, uint32_t timeout_ms)
{
    (void)timeout_ms;
    send_faulty(ctx, 1, buf, n);
    return (int)n;
}
static const bc_link_ops chan_ops = {l_read, l_write};

/* ---- the board under test -------------------------------------------------------- */

static uint64_t fake_now(void *ctx)
{
    uint64_t *t = ctx;
    *t += 50; /* time moves on with every look at the clock */
    return *t;
}
static const bc_clock_ops fake_clock = {fake_now};

#define FLASH_SIZE (64u * 1024u)
typedef struct rig {
    sim_scene scene;
    sim_sensor sen;
    sim_gpio gpio;
    sim_flash sf;
    uint8_t mem[FLASH_SIZE];
    bc_flash flash;
    chan ch;
    uint64_t now;
    bc_board b;
    bc_workspace ws;
    bc_result res;
    bc_fw fw;
    /* host side */
    bc_link_decoder hd;
    uint16_t seq;
    uint32_t results, logs;
    uint8_t reply[BC_LINK_MAX_PAYLOAD];
    uint32_t reply_len;
    int nak_code;
} rig;

static rig *rig_new(int fault_pct)
{
    rig *r = calloc(1, sizeof *r);
    bcr_scene *b;
    assert_non_null(r);
    memset(&r->scene, 0, sizeof r->scene);
    bcr_scene_default(&r->scene.base);
    b = &r->scene.base;
    b->cam.width = 160;
    b->cam.height = 120;
    b->cam.fx = b->cam.fy = 600;
    b->cam.cx = 79.5;
    b->cam.cy = 59.5;
    b->ss = 4;
    b->s[0].c[0] = 5;
    b->s[0].c[1] = -3;
    b->s[0].c[2] = 300;
    b->s[0].r = 15;
    b->nspheres = 1;
    r->scene.R[0] = r->scene.R[4] = r->scene.R[8] = 1;
    r->scene.npos = 1;
    sim_sensor_init(&r->sen, &r->scene);
    sim_gpio_init(&r->gpio, (bc_clock){&fake_clock, &r->now}, 0, 0);
    r->gpio.wire = sim_sensor_expose; /* the line triggers the camera too */
    r->gpio.wire_ctx = &r->sen;
    memset(r->mem, 0xFF, sizeof r->mem);
    sim_flash_init(&r->sf, r->mem, FLASH_SIZE, 4096, 256);
    r->flash = sim_flash_dev(&r->sf);
    r->ch.fault_pct = fault_pct;
    r->ch.rng = 0x9E3779B97F4A7C15ull;
    r->b = sim_board("test", &r->sen, (bc_clock){&fake_clock, &r->now});
    r->b.flash = &r->flash;
    r->b.trigger = sim_trigger_dev(&r->gpio);
    r->b.link = (bc_link){&chan_ops, &r->ch};
    assert_ok(bc_fw_init(&r->fw, &r->b, &r->ws, &r->res));
    bc_link_decoder_init(&r->hd);
    r->seq = 40000; /* crosses the 16-bit wrap in the long tests */
    return r;
}

static void rig_free(rig *r)
{
    bc_fw_shutdown(&r->fw);
    sim_sensor_free(&r->sen);
    free(r);
}

/* Host: drains the board-to-host queue; returns 1 when the answer to seq came. */
static int host_drain(rig *r, uint8_t type, uint16_t seq, int idle)
{
    bc_link_frame f;
    int got = 0, k;
    uint32_t i, n = r->ch.b2h.n;
    for (i = 0; i <= n; i++) {
        int rv = i < n ? bc_link_feed(&r->hd, r->ch.b2h.b[i], &f) : idle ? bc_link_idle(&r->hd, &f) : 0;
        while (rv != 0) {
            if (rv > 0) {
                if (f.type == BC_MSG_RESULT) r->results++;
                if (f.type == BC_MSG_LOG) r->logs++;
                if ((f.type == BC_MSG_ACK || f.type == BC_MSG_NAK) && f.seq == seq && f.len >= 1 &&
                    f.payload[0] == type && !got) {
                    got = 1;
                    r->nak_code = 0;
                    if (f.type == BC_MSG_NAK) {
                        size_t o = 1;
                        r->nak_code = f.len >= 3 ? bc_le_s16(bc_le_get16(f.payload, &o)) : -1;
                    }
                    r->reply_len = f.len - 1u;
                    for (k = 0; k < (int)r->reply_len; k++) r->reply[k] = f.payload[k + 1];
                }
            }
            rv = bc_link_poll(&r->hd, &f);
        }
    }
    r->ch.b2h.n = 0;
    return got;
}

/* Stop-and-wait with retries; returns 0 on ACK, the NAK code, or BC_ERR_TIMEOUT. */
static int cmd(rig *r, uint8_t type, const uint8_t *p, uint32_t len)
{
    uint8_t fr[BC_LINK_MAX_FRAME];
    uint16_t seq = ++r->seq;
    int n = bc_link_encode(type, seq, p, len, fr, sizeof fr), attempt;
    assert_true(n > 0);
    for (attempt = 0; attempt < 10; attempt++) {
        int step;
        send_faulty(&r->ch, 0, fr, (uint32_t)n);
        for (step = 0; step < 3; step++) {
            assert_ok(bc_fw_poll_link(&r->fw, 0)); /* reads what is there; 0 bytes = idle */
            if (host_drain(r, type, seq, step == 2)) return r->nak_code;
        }
    }
    return BC_ERR_TIMEOUT;
}

static int flash_block(rig *r, const bc_params *p)
{
    uint8_t blk[BC_PBLOCK_SIZE], m[4 + 64], crc[4];
    uint32_t off;
    size_t o;
    int err;
    assert_ok(bc_pblock_encode(p, 0, blk, sizeof blk));
    for (off = 0; off < BC_PBLOCK_SIZE; off += 64) {
        uint32_t n = BC_PBLOCK_SIZE - off < 64 ? BC_PBLOCK_SIZE - off : 64;
        o = 0;
        bc_le_put16(m, &o, off);
        bc_le_put16(m, &o, BC_PBLOCK_SIZE);
        memcpy(m + 4, blk + off, n);
        err = cmd(r, BC_MSG_WRITE_PARAMS, m, 4 + n);
        if (err) return err;
    }
    o = 0;
    bc_le_put32(crc, &o, bc_crc32(0, blk, sizeof blk));
    err = cmd(r, BC_MSG_COMMIT, crc, 4);
    if (err) return err;
    /* read back and compare, as the host tool does */
    err = cmd(r, BC_MSG_READ_PARAMS, NULL, 0);
    if (err) return err;
    {
        bc_params back;
        uint32_t s;
        uint8_t a[BC_PBLOCK_SIZE], b[BC_PBLOCK_SIZE];
        assert_ok(bc_pblock_decode(r->reply, r->reply_len, &back, &s));
        assert_ok(bc_pblock_encode(p, 1, a, sizeof a));
        assert_ok(bc_pblock_encode(&back, 1, b, sizeof b));
        assert_memory_equal(a, b, sizeof a);
    }
    return 0;
}

/* ---- tests ------------------------------------------------------------------------- */

static void test_boot_factory_flagged(void **state)
{
    rig *r = rig_new(0);
    (void)state;
    assert_int_equal(cmd(r, BC_MSG_INFO, NULL, 0), 0);
    assert_int_equal(r->reply[9], 1);    /* factory flag */
    assert_int_equal(r->reply[8], 0xFF); /* no slot */
    assert_int_equal(cmd(r, BC_MSG_STATS, NULL, 0), 0);
    {
        size_t o = 2 + 4u * BC_STAT_FACTORY;
        assert_int_equal(bc_le_get32(r->reply, &o), 1);
    }
    rig_free(r);
}

static void test_commands_once_under_faults(void **state)
{
    rig *r = rig_new(10);
    bc_params p;
    int k, triggers = 0;
    (void)state;
    /* 40 parameter sets, each uploaded in 3 chunks, committed and read back */
    for (k = 0; k < 40; k++) {
        bc_params_default(&p);
        p.det.min_contrast = (uint16_t)(10 + k);
        assert_int_equal(flash_block(r, &p), 0);
        assert_int_equal(r->fw.store.seq, (uint32_t)k + 1u); /* applied once: one commit, one seq */
        assert_int_equal(r->fw.store.params.det.min_contrast, 10 + k);
    }
    /* 300 software triggers: each captures exactly one frame (2 ms apart: the camera re-arms in 1 ms) */
    for (k = 0; k < 300; k++) {
        r->now += 2000;
        assert_int_equal(cmd(r, BC_MSG_TRIGGER, NULL, 0), 0);
        triggers++;
    }
    assert_int_equal(r->fw.stat[BC_STAT_TRIGGERS], triggers);
    assert_int_equal(r->fw.stat[BC_STAT_FRAMES], triggers);
    print_message("      link faults injected: %u; board duplicates acknowledged: %u; CRC rejects: %u\n",
                  r->ch.faults, r->fw.stat[BC_STAT_DUPLICATES], r->fw.dec.crc_errors);
    assert_true(r->ch.faults > 100);
    assert_true(r->fw.stat[BC_STAT_DUPLICATES] > 0);
    rig_free(r);
}

static void test_commit_refusals_keep_old_set(void **state)
{
    rig *r = rig_new(0);
    uint8_t blk[BC_PBLOCK_SIZE], m[4 + BC_PBLOCK_SIZE], crc[4];
    bc_params p;
    size_t o = 0;
    (void)state;
    bc_params_default(&p);
    p.det.min_contrast = 33;
    assert_int_equal(flash_block(r, &p), 0);
    /* incomplete upload */
    bc_le_put16(m, &o, 0);
    bc_le_put16(m, &o, BC_PBLOCK_SIZE);
    memset(m + 4, 0, 10);
    assert_int_equal(cmd(r, BC_MSG_WRITE_PARAMS, m, 14), 0);
    o = 0;
    bc_le_put32(crc, &o, 0);
    assert_err(cmd(r, BC_MSG_COMMIT, crc, 4), BC_ERR_TOO_FEW);
    /* a valid CRC over an out-of-range value */
    {
        bc_params q;
        bc_params_default(&q);
        assert_ok(bc_pblock_encode(&q, 0, blk, sizeof blk));
        blk[BC_PBLOCK_HEADER] = 0x7F; /* polarity: no such value */
        {
            uint32_t c = bc_crc32(0, blk, BC_PBLOCK_SIZE - 4u);
            size_t q2 = BC_PBLOCK_SIZE - 4u;
            bc_le_put32(blk, &q2, c);
        }
    }
    o = 0;
    bc_le_put16(m, &o, 0);
    bc_le_put16(m, &o, BC_PBLOCK_SIZE);
    memcpy(m + 4, blk, BC_PBLOCK_SIZE);
    assert_int_equal(cmd(r, BC_MSG_WRITE_PARAMS, m, 4 + BC_PBLOCK_SIZE), 0);
    o = 0;
    bc_le_put32(crc, &o, bc_crc32(0, blk, BC_PBLOCK_SIZE));
    assert_true(cmd(r, BC_MSG_COMMIT, crc, 4) < 0);
    /* a chunk past the block, and a wrong block size */
    o = 0;
    bc_le_put16(m, &o, 130);
    bc_le_put16(m, &o, BC_PBLOCK_SIZE);
    assert_err(cmd(r, BC_MSG_WRITE_PARAMS, m, 4 + 10), BC_ERR_BOUNDS);
    o = 0;
    bc_le_put16(m, &o, 0);
    bc_le_put16(m, &o, 200);
    assert_err(cmd(r, BC_MSG_WRITE_PARAMS, m, 4 + 10), BC_ERR_VERSION);
    assert_int_equal(r->fw.store.seq, 1);
    assert_int_equal(r->fw.store.params.det.min_contrast, 33);
    /* a power cut during the commit: NAK, the old set stays in force and on flash */
    bc_params_default(&p);
    p.det.min_contrast = 44;
    r->sf.budget = 1;
    assert_err(flash_block(r, &p), BC_ERR_IO);
    assert_int_equal(r->fw.store.params.det.min_contrast, 33);
    sim_flash_power_on(&r->sf);
    assert_int_equal(cmd(r, BC_MSG_RESET, NULL, 0), 0);
    assert_ok(bc_fw_step(&r->fw, 0, 0)); /* the reset happens in the loop */
    assert_int_equal(r->fw.store.params.det.min_contrast, 33);
    assert_int_equal(r->fw.store.factory, 0);
    rig_free(r);
}

static void test_unknown_version_refused(void **state)
{
    rig *r = rig_new(0);
    uint8_t fr[64];
    int n = bc_link_encode(BC_MSG_PING, 7, NULL, 0, fr, sizeof fr);
    (void)state;
    fr[2] = 9; /* version 9 */
    {
        uint32_t c = bc_crc32(0, fr + 2, (size_t)n - 6u);
        size_t o = (size_t)n - 4u;
        bc_le_put32(fr, &o, c);
    }
    q_put(&r->ch.h2b, fr, (uint32_t)n);
    assert_ok(bc_fw_poll_link(&r->fw, 0));
    assert_true(host_drain(r, BC_MSG_PING, 7, 0));
    assert_err(r->nak_code, BC_ERR_VERSION);
    assert_int_equal(r->fw.stat[BC_STAT_NAKS], 1);
    /* one byte over the maximum frame: rejected at the header, the next frame served */
    {
        uint8_t big[8] = {BC_LINK_SYNC0, BC_LINK_SYNC1, BC_LINK_VERSION, BC_MSG_PING, 1, 0, 0, 0};
        size_t o = 6;
        bc_le_put16(big, &o, BC_LINK_MAX_PAYLOAD + 1u);
        q_put(&r->ch.h2b, big, sizeof big);
    }
    assert_int_equal(cmd(r, BC_MSG_PING, (const uint8_t *)"hi", 2), 0);
    assert_int_equal(r->reply_len, 2);
    assert_true(r->fw.dec.oversize >= 1);
    rig_free(r);
}

typedef struct seen {
    uint32_t seq[64];
    int err[64];
    uint32_t count[64];
    int n;
} seen;
static void sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *res, uint32_t proc)
{
    seen *s = ctx;
    (void)ts;
    (void)res;
    (void)proc;
    if (s->n < 64) {
        s->count[s->n] = res ? res->count : 0u;
        s->seq[s->n] = seq;
        s->err[s->n++] = err;
    }
}

static void test_trigger_rules(void **state)
{
    rig *r = rig_new(0);
    seen s;
    uint64_t t;
    (void)state;
    memset(&s, 0, sizeof s);
    r->fw.sink = sink;
    r->fw.sink_ctx = &s;
    r->fw.period_us = 66667;
    t = r->now + 1000000;
    sim_gpio_edge(&r->gpio, t);          /* frame 0 */
    sim_gpio_edge(&r->gpio, t + 150);    /* bounce */
    sim_gpio_edge(&r->gpio, t + 900);    /* bounce */
    sim_gpio_edge(&r->gpio, t + 66667);  /* frame 1 */
    sim_gpio_edge(&r->gpio, t + 200000); /* frame 3: the trigger at +133 ms never came */
    while (r->gpio.count) assert_ok(bc_fw_poll_trigger(&r->fw, 0));
    assert_int_equal(r->fw.stat[BC_STAT_BOUNCES], 2);
    assert_int_equal(r->fw.stat[BC_STAT_MISSED_TRIGGERS], 1);
    assert_int_equal(s.n, 3);
    assert_int_equal(s.seq[0], 0);
    assert_int_equal(s.seq[1], 1);
    assert_int_equal(s.seq[2], 3); /* the gap is visible to the host */
    /* a double trigger 5 ms apart (outside the debounce), the second while the
     * first frame was still in processing */
    t = r->fw.last_edge_us + 66667;
    r->fw.busy_until_us = t + 10000; /* the previous frame ends 10 ms after this edge */
    sim_gpio_edge(&r->gpio, t);
    while (r->gpio.count) assert_ok(bc_fw_poll_trigger(&r->fw, 0));
    assert_int_equal(r->fw.stat[BC_STAT_BUSY_TRIGGERS], 1);
    assert_int_equal(s.n, 4); /* processed late, not dropped */
    /* the driver FIFO overflows: counted by the driver */
    {
        int k;
        for (k = 0; k < SIM_GPIO_FIFO + 5; k++)
            sim_gpio_edge(&r->gpio, r->now + 5000000u + (uint64_t)k * 100000u);
        assert_int_equal(r->gpio.overflow, 5);
        while (r->gpio.count) assert_ok(bc_fw_poll_trigger(&r->fw, 0));
    }
    rig_free(r);
}

static void test_sensor_faults_reported(void **state)
{
    rig *r = rig_new(0);
    seen s;
    static const int faults[] = {SIM_FAULT_TIMEOUT, SIM_FAULT_BLANK,     SIM_FAULT_SATURATED, SIM_FAULT_HALF,
                                 SIM_FAULT_FORMAT,  SIM_FAULT_SHORT_BUF, SIM_FAULT_SEQ_SKIP};
    size_t k;
    (void)state;
    memset(&s, 0, sizeof s);
    r->fw.sink = sink;
    r->fw.sink_ctx = &s;
    assert_int_equal(cmd(r, BC_MSG_STREAM_START, NULL, 0), 0);
    for (k = 0; k < sizeof faults / sizeof faults[0]; k++) {
        sim_sensor_fault(&r->sen, faults[k], 1);
        r->now += 2000;
        assert_int_equal(cmd(r, BC_MSG_TRIGGER, NULL, 0), 0);
    }
    r->now += 2000;
    assert_int_equal(cmd(r, BC_MSG_TRIGGER, NULL, 0), 0); /* and a good frame after them */
    assert_int_equal(s.n, 8);
    assert_err(s.err[0], BC_ERR_TIMEOUT);
    /* blank and saturated: measured, nothing found (or refused), never a centre */
    assert_true(s.err[1] < 0 || s.count[1] == 0);
    assert_true(s.err[2] < 0 || s.count[2] == 0);
    assert_err(s.err[3], BC_ERR_FORMAT);
    assert_err(s.err[4], BC_ERR_FORMAT);
    assert_err(s.err[5], BC_ERR_FORMAT);
    assert_ok(s.err[6]);
    assert_ok(s.err[7]);
    /* the lost frame: its trigger's window passed with no frame in it, answered when the next frame came */
    assert_int_equal(r->fw.stat[BC_STAT_LATE_FRAMES], 1);
    assert_int_equal(r->fw.stat[BC_STAT_SENSOR_TIMEOUTS], 0);
    assert_int_equal(r->fw.stat[BC_STAT_SEQ_GAPS],
                     2); /* the short buffer's and the skipped number (the lost frame was the first) */
    assert_int_equal(s.count[6], 1);
    assert_int_equal(s.count[7], 1);
    assert_int_equal(r->results, 8); /* every frame's record reached the host, failed ones too */
    /* LOG records: factory defaults at STREAM_START, the sensor timeout, the short buffer */
    assert_int_equal(r->logs, 3);
    rig_free(r);
}

/* A free-running camera and a stage that triggers on its own (docs/timing.md): each trigger must
 * get the frame that started after it, never an older one still in the driver's buffers. */
typedef struct pairing {
    rig *r;
    uint32_t results, paired, mispaired, unpaired;
} pairing;

static void pairing_sink(void *ctx, uint32_t seq, uint64_t ts, int err, const bc_result *res, uint32_t proc)
{
    pairing *p = ctx;
    (void)seq;
    (void)res;
    (void)proc;
    p->results++;
    if (!p->r->fw.paired) {
        assert_true(err < 0); /* an unpaired trigger is answered as failed, never measured */
        p->unpaired++;
        return;
    }
    p->paired++;
    /* the stage position at the trigger, against the position the paired frame really showed */
    if (sim_gpio_stage_at(&p->r->gpio, ts) != sim_sensor_shown(&p->r->sen, p->r->fw.paired_seq))
        p->mispaired++;
}

static void test_free_running_pairing(void **state)
{
    const uint32_t triggers = 10000u, period = 66667u, jitter = 300u; /* 15 fps, +-0.3 ms stamps */
    rig *r = rig_new(0);
    pairing p;
    uint32_t step = 0;
    (void)state;
    memset(&p, 0, sizeof p);
    p.r = r;
    bc_fw_shutdown(&r->fw);
    r->gpio.wire = NULL; /* the camera runs free; the stage's line goes to the board only */
    r->gpio.rate_hz = 7.0;
    sim_gpio_stage_jitter(&r->gpio, 2000u, 7u); /* its period varies by +-2 ms */
    sim_sensor_free_run(&r->sen, period, jitter, &r->gpio, r->b.clock, 0, 11u);
    sim_free_run_window(period, jitter, &r->b);
    assert_ok(bc_fw_init(&r->fw, &r->b, &r->ws, &r->res));
    r->fw.sink = pairing_sink;
    r->fw.sink_ctx = &p;
    r->fw.period_us = 142857u;
    while (r->fw.stat[BC_STAT_TRIGGERS] < triggers) {
        r->now += 4000u; /* the loop runs every 4 ms */
        if (++step % 5000u == 0u)
            sim_sensor_fault(&r->sen, SIM_FAULT_TIMEOUT, 1); /* now and then a lost frame */
        assert_ok(bc_fw_step(&r->fw, 0, 0));
    }
    r->now += 1000000u;
    assert_ok(bc_fw_step(&r->fw, 0, 0)); /* the last trigger's frame */
    print_message(
        "      %u triggers: %u paired, %u mispaired, %u unpaired (late %u, timeouts %u); early frames %u\n",
        r->fw.stat[BC_STAT_TRIGGERS], p.paired, p.mispaired, p.unpaired, r->fw.stat[BC_STAT_LATE_FRAMES],
        r->fw.stat[BC_STAT_SENSOR_TIMEOUTS], r->fw.stat[BC_STAT_EARLY_FRAMES]);
    assert_int_equal(p.results, r->fw.stat[BC_STAT_TRIGGERS]); /* every trigger answered once */
    assert_int_equal(p.mispaired, 0);
    assert_int_equal(p.unpaired, r->fw.stat[BC_STAT_LATE_FRAMES] + r->fw.stat[BC_STAT_SENSOR_TIMEOUTS]);
    assert_true(r->fw.stat[BC_STAT_LATE_FRAMES] > 0); /* the lost frames were seen as such */
    assert_true(p.paired >= triggers - triggers / 100u);
    assert_int_equal(r->fw.stat[BC_STAT_MISSED_TRIGGERS], 0);
    rig_free(r);
}

static void test_result_records_split(void **state)
{
    static bc_result res;
    uint8_t p[BC_LINK_MAX_PAYLOAD];
    uint32_t k;
    size_t o;
    (void)state;
    memset(&res, 0, sizeof res);
    res.count = BC_MAX_SPHERES;
    for (k = 0; k < res.count; k++) res.s[k].u = (bc_q16_t)(k * 65536u);
    /* 64 spheres of 27 a part: parts of 27, 27 and 10 */
    assert_int_equal(BC_RESULT_PER_FRAME, 27);
    assert_int_equal(bc_result_encode(p, sizeof p, 5, 6, 7, 0, 1, &res, 0),
                     BC_RESULT_HEADER + BC_RESULT_PER_FRAME * BC_RESULT_RECORD);
    assert_int_equal(bc_result_encode(p, sizeof p, 5, 6, 7, 0, 1, &res, 1),
                     BC_RESULT_HEADER + BC_RESULT_PER_FRAME * BC_RESULT_RECORD);
    o = BC_RESULT_HEADER;
    assert_int_equal(bc_le_get32(p, &o), BC_RESULT_PER_FRAME * 65536u);
    assert_int_equal(bc_result_encode(p, sizeof p, 5, 6, 7, 0, 1, &res, 2),
                     BC_RESULT_HEADER + (BC_MAX_SPHERES - 2 * BC_RESULT_PER_FRAME) * BC_RESULT_RECORD);
    assert_int_equal(p[20], 3); /* nparts */
    o = BC_RESULT_HEADER;
    assert_int_equal(bc_le_get32(p, &o), 2 * BC_RESULT_PER_FRAME * 65536u);
    assert_err(bc_result_encode(p, sizeof p, 5, 6, 7, 0, 1, &res, 3), BC_ERR_ARG);
    assert_true(BC_RESULT_HEADER + BC_RESULT_PER_FRAME * BC_RESULT_RECORD <= BC_LINK_MAX_PAYLOAD);
}

static void test_result_records_round_trip(void **state)
{
    /* what the firmware encodes, the host's decoder reads back, field by field; short payloads refused */
    static bc_result res;
    uint8_t p[BC_LINK_MAX_PAYLOAD];
    bc_result_head h;
    bc_result_rec q;
    int n;
    (void)state;
    memset(&res, 0, sizeof res);
    res.count = 2;
    res.s[1].u = -(bc_q16_t)65536 * 3 - 5;
    res.s[1].v = (bc_q16_t)0x7FFFFFFF;
    res.s[1].ellipse.cx = 123456;
    res.s[1].ellipse.cy = -1;
    res.s[1].flags = 0x80000401u;
    res.s[1].fit_rms_px = 0x12345; /* over 1 px: saturates */
    res.s[1].edge_points = 700;
    res.s[1].arc_deg = 359;
    res.s[1].contrast = 65535;
    res.s[1].center_sigma[0] = 655;       /* 0.01 px */
    res.s[1].center_sigma[1] = INT32_MAX; /* unknown: saturates */
    res.s[1].center_rho = -(1 << 29);     /* -0.5 */
    res.s[1].polarity = BC_POL_DARK;
    res.s[0].center_rho = 1 << 30;        /* 1.0: clamped to 32767 */
    res.s[0].correction = 2;
    n = bc_result_encode(p, sizeof p, 0xDEADBEEFu, 0x0123456789ABCDEFull, 4321, 0, 77, &res, 0);
    assert_int_equal(n, BC_RESULT_HEADER + 2 * BC_RESULT_RECORD);
    assert_int_equal(bc_result_decode_head(p, (size_t)n, &h), BC_OK);
    assert_int_equal(h.frame_seq, 0xDEADBEEFu);
    assert_true(h.ts_us == 0x0123456789ABCDEFull);
    assert_int_equal(h.proc_us, 4321);
    assert_int_equal(h.status, 0);
    assert_int_equal(h.correction, 2);
    assert_int_equal(h.part, 0);
    assert_int_equal(h.nparts, 1);
    assert_int_equal(h.n, 2);
    assert_int_equal(h.total, 2);
    assert_int_equal(h.param_seq, 77);
    assert_int_equal(bc_result_decode_rec(p, (size_t)n, 1, &q), BC_OK);
    assert_int_equal(q.u, res.s[1].u);
    assert_int_equal(q.v, res.s[1].v);
    assert_int_equal(q.ecx, 123456);
    assert_int_equal(q.ecy, -1);
    assert_int_equal(q.flags, 0x80000401u);
    assert_int_equal(q.fit_rms_q16, 0xFFFF);
    assert_int_equal(q.edge_points, 700);
    assert_int_equal(q.arc_deg, 359);
    assert_int_equal(q.contrast, 65535);
    assert_int_equal(q.sigma_u_q16, 655);
    assert_int_equal(q.sigma_v_q16, 0xFFFF);
    assert_int_equal(q.rho_q15, -16384);
    assert_int_equal(q.polarity, BC_POL_DARK);
    assert_int_equal(bc_result_decode_rec(p, (size_t)n, 0, &q), BC_OK);
    assert_int_equal(q.rho_q15, 32767);
    assert_err(bc_result_decode_rec(p, (size_t)n, 2, &q), BC_ERR_ARG);      /* past n */
    assert_err(bc_result_decode_head(p, (size_t)n - 1, &h), BC_ERR_FORMAT); /* a record cut short */
    assert_err(bc_result_decode_head(p, BC_RESULT_HEADER - 1, &h), BC_ERR_FORMAT);
    /* a failed frame: one part, no records, the status sign-extended */
    n = bc_result_encode(p, sizeof p, 1, 2, 3, BC_ERR_TIMEOUT, 4, &res, 0);
    assert_int_equal(n, BC_RESULT_HEADER);
    assert_int_equal(bc_result_decode_head(p, (size_t)n, &h), BC_OK);
    assert_int_equal(h.status, BC_ERR_TIMEOUT);
    assert_int_equal(h.n, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_factory_flagged),
        cmocka_unit_test(test_commands_once_under_faults),
        cmocka_unit_test(test_commit_refusals_keep_old_set),
        cmocka_unit_test(test_unknown_version_refused),
        cmocka_unit_test(test_trigger_rules),
        cmocka_unit_test(test_sensor_faults_reported),
        cmocka_unit_test(test_free_running_pairing),
        cmocka_unit_test(test_result_records_split),
        cmocka_unit_test(test_result_records_round_trip),
    };
    return cmocka_run_group_tests_name("firmware", tests, NULL, NULL);
}
