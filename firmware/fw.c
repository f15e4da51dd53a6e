#include "fw.h"

#include <string.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_le.h"

static void fw_release(bc_fw *fw, uint32_t k);

#define BC_FW_DRAIN (2u * BC_FW_HOLD + 4u) /* frames taken per poll at most */

/* ---- boot -------------------------------------------------------------- */

static void fw_reset_state(bc_fw *fw)
{
    bc_link_decoder_init(&fw->dec);
    memset(&fw->dd, 0, sizeof fw->dd);
    fw->has_last = 0;
    memset(fw->staged_have, 0, sizeof fw->staged_have);
    fw->streaming = 0;
    fw->period_us = 0;
    fw->debounce_us = fw->b && fw->b->debounce_us ? fw->b->debounce_us : BC_FW_DEBOUNCE_US;
    fw->frame_timeout_ms = BC_FW_FRAME_TIMEOUT_MS;
    fw->trigger_delay_us = fw->b ? fw->b->trigger_delay_us : 0u;
    fw->match_window_us = fw->b && fw->b->match_window_us ? fw->b->match_window_us : BC_FW_MATCH_WINDOW_US;
    fw->nheld = fw->npend = 0;
    fw->paired = 0;
    fw->have_edge = 0;
    fw->have_sensor_seq = 0;
    fw->busy_until_us = 0;
    memset(fw->stat, 0, sizeof fw->stat);
    fw->total_us = fw->worst_us = 0;
    fw->reset_requested = 0;
}

static int fw_boot_params(bc_fw *fw)
{
    if (fw->b->flash) return bc_store_boot(fw->b->flash, &fw->store);
    memset(&fw->store, 0, sizeof fw->store);
    bc_params_default(&fw->store.params);
    fw->store.slot = -1;
    fw->store.factory = 1;
    return BC_OK;
}

int bc_fw_init(bc_fw *fw, const bc_board *b, bc_workspace *ws, bc_result *res)
{
    bc_fw_sink sink = fw->sink;
    void *sink_ctx = fw->sink_ctx;
    uint16_t tx_seq = fw->tx_seq;
    if (!b || !b->sensor.ops || !b->clock.ops || !ws || !res) return BC_ERR_ARG;
    memset(fw, 0, sizeof *fw);
    fw->b = b;
    fw->ws = ws;
    fw->res = res;
    fw->sink = sink;
    fw->sink_ctx = sink_ctx;
    fw->tx_seq = tx_seq;
    fw_reset_state(fw);
    BC_TRY(fw_boot_params(fw));
    BC_TRY(bc_sensor_open(&b->sensor));
    if (b->width) BC_TRY(bc_sensor_set_format(&b->sensor, b->width, b->height, b->bits));
    BC_TRY(bc_sensor_start(&b->sensor));
    fw->sensor_on = 1;
    return BC_OK;
}

int bc_fw_shutdown(bc_fw *fw)
{
    if (!fw->sensor_on) return BC_OK;
    while (fw->nheld) fw_release(fw, fw->nheld - 1u);
    fw->npend = 0;
    fw->sensor_on = 0;
    return bc_sensor_stop(&fw->b->sensor);
}

/* ---- sending ------------------------------------------------------------- */

static int fw_write(bc_fw *fw, const uint8_t *buf, uint32_t n)
{
    int err;
    if (!bc_link_present(&fw->b->link)) return BC_OK;
    err = bc_link_write(&fw->b->link, buf, n, 200);
    if (err < 0) fw->stat[BC_STAT_LINK_WRITE_ERRS]++;
    return err < 0 ? err : BC_OK;
}

/* Sends a board-originated frame (RESULT, LOG); link errors are counted, not fatal. */
static void fw_send(bc_fw *fw, uint8_t type, const uint8_t *payload, uint32_t len)
{
    int n = bc_link_encode(type, fw->tx_seq++, payload, len, fw->tx, sizeof fw->tx);
    if (n > 0 && fw_write(fw, fw->tx, (uint32_t)n) == BC_OK && type == BC_MSG_RESULT)
        fw->stat[BC_STAT_RESULTS_SENT]++;
}

/* A LOG record: level, then text and an optional decimal number. Repeated
 * events are logged at their 1st, 2nd, 4th, 8th, ... occurrence (count). */
static void fw_log(bc_fw *fw, uint8_t level, const char *text, const char *detail, int with_num, uint32_t num,
                   uint32_t count)
{
    uint8_t p[1 + 160];
    size_t o = 1, n;
    char d[10];
    int k = 0;
    if (count & (count - 1u)) return; /* not a power of two: rate-limited */
    p[0] = level;
    for (n = 0; o < 120u && text[n]; n++) p[o++] = (uint8_t)text[n];
    if (with_num) {
        do d[k++] = (char)('0' + num % 10u);
        while ((num /= 10u) != 0u && k < 10);
        while (k > 0) p[o++] = (uint8_t)d[--k];
    }
    if (detail) {
        p[o++] = ':';
        p[o++] = ' ';
        for (n = 0; o < sizeof p && detail[n]; n++) p[o++] = (uint8_t)detail[n];
    }
    fw_send(fw, BC_MSG_LOG, p, (uint32_t)o);
}

/* Answers command `seq` (ACK or NAK) and keeps the answer for retries. */
static void fw_answer(bc_fw *fw, uint8_t type, uint16_t seq, const uint8_t *payload, uint32_t len)
{
    int n = bc_link_encode(type, seq, payload, len, fw->last_resp, sizeof fw->last_resp);
    if (n <= 0) return;
    fw->last_resp_len = (uint32_t)n;
    fw->last_cmd_seq = seq;
    fw->has_last = 1;
    (void)fw_write(fw, fw->last_resp, (uint32_t)n);
}

static void fw_nak(bc_fw *fw, uint8_t cmd, uint16_t seq, int err, const char *reason)
{
    uint8_t p[4 + 200];
    size_t o = 0, n = 0;
    p[o++] = cmd;
    bc_le_put16(p, &o, (uint32_t)(err & 0xFFFF));
    /* reason is a NUL-terminated literal; the loop stops at its NUL or at 200 */
    /* cppcheck-suppress arrayIndexOutOfBoundsCond */
    while (n < 200 && reason[n]) n++;
    memcpy(p + o, reason, n);
    fw->stat[BC_STAT_NAKS]++;
    fw_answer(fw, BC_MSG_NAK, seq, p, (uint32_t)(o + n));
}

/* ---- results ------------------------------------------------------------- */

static void fw_emit(bc_fw *fw, uint32_t seq, uint64_t ts, int status, const bc_result *r, uint32_t proc_us,
                    int always)
{
    uint8_t p[BC_LINK_MAX_PAYLOAD];
    uint32_t part = 0;
    int n;
    if (fw->sink) fw->sink(fw->sink_ctx, seq, ts, status, status ? NULL : r, proc_us);
    if (!bc_link_present(&fw->b->link) || !(fw->streaming || always)) return;
    while ((n = bc_result_encode(p, sizeof p, seq, ts, proc_us, status, fw->store.seq, r, part)) > 0) {
        fw_send(fw, BC_MSG_RESULT, p, (uint32_t)n);
        part++;
    }
}

/* ---- triggers and frames (docs/timing.md) --------------------------------- */

/* Takes held frame k out of the hold (the caller now owns it). */
static bc_fw_held fw_unhold(bc_fw *fw, uint32_t k)
{
    const bc_fw_held h = fw->held[k];
    memmove(&fw->held[k], &fw->held[k + 1u], (fw->nheld - k - 1u) * sizeof fw->held[0]);
    fw->nheld--;
    return h;
}

/* Gives held frame k back to the driver. */
static void fw_release(bc_fw *fw, uint32_t k)
{
    const bc_fw_held h = fw_unhold(fw, k);
    if (bc_sensor_requeue(&fw->b->sensor, &h.f)) fw->stat[BC_STAT_SENSOR_ERRORS]++;
}

/* Takes the oldest waiting trigger off the queue. */
static bc_fw_edge fw_pop_edge(bc_fw *fw)
{
    const bc_fw_edge e = fw->pend[0];
    memmove(&fw->pend[0], &fw->pend[1], (fw->npend - 1u) * sizeof fw->pend[0]);
    fw->npend--;
    return e;
}

/* Dequeues one frame into the hold; when the hold is full its oldest frame is released unpaired. */
static int fw_take(bc_fw *fw, uint32_t timeout_ms)
{
    bc_fw_held h;
    int err = bc_sensor_dequeue(&fw->b->sensor, &h.f, &h.seq, &h.sof_us, timeout_ms);
    if (err) return err;
    if (fw->have_sensor_seq && h.seq != fw->sensor_seq + 1u)
        fw->stat[BC_STAT_SEQ_GAPS] += h.seq - fw->sensor_seq - 1u;
    fw->sensor_seq = h.seq;
    fw->have_sensor_seq = 1;
    if (fw->nheld == BC_FW_HOLD) {
        fw->stat[BC_STAT_EARLY_FRAMES]++;
        fw_release(fw, 0);
    }
    fw->held[fw->nheld++] = h;
    return BC_OK;
}

/* Measures frame h for trigger e, streams the result and gives the frame back. */
static void fw_measure(bc_fw *fw, const bc_fw_edge *e, const bc_fw_held *h)
{
    const bc_board *b = fw->b;
    uint64_t t0, t1;
    uint32_t proc;
    int err;
    t0 = bc_clock_now_us(&b->clock);
    if (b->width && (h->f.width != b->width || h->f.height != b->height || h->f.bits != b->bits))
        err = BC_ERR_FORMAT; /* the driver delivered another format than was set */
    else
        err = bc_detect_spheres(&h->f, &fw->store.params, fw->ws, fw->res);
    t1 = bc_clock_now_us(&b->clock);
    proc = (uint32_t)(t1 - t0 > 0xFFFFFFFFu ? 0xFFFFFFFFu : t1 - t0);
    fw->busy_until_us = t1;
    fw->stat[err ? BC_STAT_FRAME_ERRORS : BC_STAT_FRAMES]++;
    fw->total_us += proc;
    if (proc > fw->worst_us) fw->worst_us = proc;
    if (fw->period_us && proc > fw->period_us) {
        fw->stat[BC_STAT_OVERRUNS]++;
        fw_log(fw, 1, "overrun: processing exceeded the trigger period on frame ", NULL, 1, e->seq,
               fw->stat[BC_STAT_OVERRUNS]);
    }
    fw->paired = 1;
    fw->paired_seq = h->seq;
    fw->paired_sof_us = h->sof_us;
    fw_emit(fw, e->seq, e->ts_us, err, fw->res, proc, e->always);
    fw->paired = 0;
    if (bc_sensor_requeue(&b->sensor, &h->f)) fw->stat[BC_STAT_SENSOR_ERRORS]++;
}

/* Answers the oldest waiting trigger with err, unpaired; counts it under stat k and logs why. */
static void fw_unpaired(bc_fw *fw, int err, enum bc_stat k, const char *why)
{
    const bc_fw_edge e = fw_pop_edge(fw);
    fw->stat[k]++;
    fw_log(fw, 1, why, bc_strerror(err), 1, e.seq, fw->stat[k]);
    fw_emit(fw, e.seq, e.ts_us, err, NULL, 0, e.always);
}

/* Pairs the waiting triggers, oldest first, with the held frames: a trigger at e takes the first
 * frame that started in [e + delay, e + delay + window]; frames before it are released as early; a
 * first frame after it means the trigger's frame never came (late); no frame by the frame timeout,
 * a timeout. A trigger still inside its time stays waiting. */
static void fw_resolve(bc_fw *fw)
{
    while (fw->npend) {
        const bc_fw_edge e = fw->pend[0];
        const uint64_t lo = e.ts_us + fw->trigger_delay_us, hi = lo + fw->match_window_us;
        while (fw->nheld && fw->held[0].sof_us < lo) {
            fw->stat[BC_STAT_EARLY_FRAMES]++;
            fw_release(fw, 0);
        }
        if (!fw->nheld) {
            const int err = fw_take(fw, 0);
            if (err == BC_OK) continue;
            if (err != BC_ERR_TIMEOUT && err != BC_ERR_BUSY) /* busy: the driver keeps its last buffers */
                fw_unpaired(fw, err, BC_STAT_SENSOR_ERRORS, "sensor failed on frame ");
            else if (bc_clock_now_us(&fw->b->clock) - e.ts_us >= (uint64_t)fw->frame_timeout_ms * 1000u)
                fw_unpaired(fw, BC_ERR_TIMEOUT, BC_STAT_SENSOR_TIMEOUTS, "no frame came for trigger ");
            else
                return; /* its frame may still come */
            continue;
        }
        if (fw->held[0].sof_us <= hi) {
            const bc_fw_held h = fw_unhold(fw, 0);
            (void)fw_pop_edge(fw);
            fw_measure(fw, &e, &h);
        } else
            fw_unpaired(fw, BC_ERR_TIMEOUT, BC_STAT_LATE_FRAMES,
                        "no frame started in the window of trigger ");
    }
}

/* An accepted trigger at ts: counted, numbered, and queued for its frame. */
static void fw_trigger(bc_fw *fw, uint64_t ts, int always)
{
    bc_fw_edge e;
    /* Triggers the stage should have sent but did not: the gap is visible. */
    if (fw->period_us && fw->have_edge && ts > fw->last_edge_us) {
        uint64_t gap = ts - fw->last_edge_us;
        if (gap > (uint64_t)fw->period_us * 3u / 2u) {
            uint32_t missed = (uint32_t)((gap + fw->period_us / 2u) / fw->period_us) - 1u;
            fw->stat[BC_STAT_MISSED_TRIGGERS] += missed;
            fw->frame_seq += missed;
        }
    }
    fw->last_edge_us = ts;
    fw->have_edge = 1;
    fw->stat[BC_STAT_TRIGGERS]++;
    if (ts < fw->busy_until_us) fw->stat[BC_STAT_BUSY_TRIGGERS]++;
    e.ts_us = ts;
    e.seq = fw->frame_seq++;
    e.always = (uint8_t)always;
    if (!fw->sensor_on) {
        fw_emit(fw, e.seq, ts, BC_ERR_IO, NULL, 0, always);
        return;
    }
    if (fw->npend == BC_FW_PENDING)
        fw_unpaired(fw, BC_ERR_TIMEOUT, BC_STAT_SENSOR_TIMEOUTS,
                    "too many triggers waiting; no frame for trigger ");
    fw->pend[fw->npend++] = e;
    fw_resolve(fw);
}

int bc_fw_poll_sensor(bc_fw *fw, uint32_t timeout_ms)
{
    uint32_t k;
    int err = BC_OK;
    if (!fw->sensor_on) return BC_OK;
    /* Every ready buffer is taken (bounded: a driver has few), so it always has free ones for the newest. */
    for (k = 0; k < BC_FW_DRAIN; k++) {
        err = fw_take(fw, k ? 0 : timeout_ms);
        if (err) break;
    }
    if (err && err != BC_ERR_TIMEOUT && err != BC_ERR_BUSY) {
        if (fw->npend)
            fw_unpaired(fw, err, BC_STAT_SENSOR_ERRORS, "sensor failed on frame ");
        else {
            fw->stat[BC_STAT_SENSOR_ERRORS]++;
            fw_log(fw, 1, "sensor failed between triggers", bc_strerror(err), 0, 0,
                   fw->stat[BC_STAT_SENSOR_ERRORS]);
        }
    }
    fw_resolve(fw);
    return BC_OK;
}

int bc_fw_on_edge(bc_fw *fw, uint64_t ts_us)
{
    if (fw->have_edge && ts_us >= fw->last_edge_us && ts_us - fw->last_edge_us < fw->debounce_us) {
        fw->stat[BC_STAT_BOUNCES]++;
        return BC_OK;
    }
    fw_trigger(fw, ts_us, 0);
    return BC_OK;
}

int bc_fw_poll_trigger(bc_fw *fw, uint32_t timeout_ms)
{
    uint64_t ts = 0;
    int err;
    if (!bc_trigger_present(&fw->b->trigger)) return BC_OK;
    err = bc_trigger_wait(&fw->b->trigger, timeout_ms, &ts);
    if (err == BC_ERR_TIMEOUT) return BC_OK;
    if (err) return err;
    return bc_fw_on_edge(fw, ts);
}

/* ---- commands ------------------------------------------------------------ */

static void fw_stats_payload(bc_fw *fw, uint8_t *p, size_t *o)
{
    uint32_t k;
    fw->stat[BC_STAT_LINK_FRAMES] = fw->dec.frames;
    fw->stat[BC_STAT_CRC_ERRORS] = fw->dec.crc_errors;
    fw->stat[BC_STAT_OVERSIZE] = fw->dec.oversize;
    fw->stat[BC_STAT_BAD_VERSION] = fw->dec.bad_version;
    fw->stat[BC_STAT_RESYNCS] = fw->dec.resyncs;
    fw->stat[BC_STAT_WORST_US] = (uint32_t)(fw->worst_us > 0xFFFFFFFFu ? 0xFFFFFFFFu : fw->worst_us);
    {
        uint32_t nf = fw->stat[BC_STAT_FRAMES] + fw->stat[BC_STAT_FRAME_ERRORS];
        fw->stat[BC_STAT_MEAN_US] = nf ? (uint32_t)(fw->total_us / nf) : 0u;
    }
    fw->stat[BC_STAT_FACTORY] = (uint32_t)fw->store.factory;
    fw->stat[BC_STAT_PARAM_SEQ] = fw->store.seq;
    fw->stat[BC_STAT_TRIGGER_OVERFLOW] = bc_trigger_lost(&fw->b->trigger); /* 0 without the op */
    bc_le_put16(p, o, BC_STAT_COUNT);
    for (k = 0; k < BC_STAT_COUNT; k++) bc_le_put32(p, o, fw->stat[k]);
}

static void fw_info_payload(const bc_fw *fw, uint8_t *p, size_t *o)
{
    const char *name = fw->b->name ? fw->b->name : "";
    size_t n = 0;
    p[(*o)++] = BC_LINK_VERSION;
    p[(*o)++] = BC_FW_VERSION_MAJOR;
    p[(*o)++] = BC_FW_VERSION_MINOR;
    p[(*o)++] = BC_FW_VERSION_PATCH;
    bc_le_put32(p, o, fw->store.seq);
    p[(*o)++] = (uint8_t)(fw->store.slot < 0 ? 0xFFu : (uint32_t)fw->store.slot);
    p[(*o)++] = (uint8_t)fw->store.factory;
    bc_le_put16(p, o, (uint32_t)(fw->store.slot_err[0] & 0xFFFF));
    bc_le_put16(p, o, (uint32_t)(fw->store.slot_err[1] & 0xFFFF));
    p[(*o)++] = BC_PBLOCK_VERSION;
    bc_le_put16(p, o, fw->b->width);
    bc_le_put16(p, o, fw->b->height);
    p[(*o)++] = fw->b->bits;
    p[(*o)++] = fw->streaming;
    while (n < 32 && name[n]) n++;
    p[(*o)++] = (uint8_t)n;
    memcpy(p + *o, name, n);
    *o += n;
}

static int staged_complete(const bc_fw *fw)
{
    uint32_t i;
    for (i = 0; i < BC_PBLOCK_SIZE; i++)
        if (!(fw->staged_have[i / 8u] & (1u << (i % 8u)))) return 0;
    return 1;
}

/* The command handlers (docs/SPEC-link.md, commands). Each fills the ACK payload p from *o on (the command
 * byte is already there) and returns what fw_command does next: ACK it, nothing (the handler has NAKed), or
 * ACK and then capture one frame (TRIGGER). */
enum { FW_ACK = 0, FW_NAKED = 1, FW_ACK_THEN_CAPTURE = 2 };
typedef int (*fw_handler)(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o);

static int cmd_ping(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    if (f->len > BC_LINK_MAX_PAYLOAD - 1u) {
        fw_nak(fw, f->type, f->seq, BC_ERR_BOUNDS, "ping payload too long");
        return FW_NAKED;
    }
    memcpy(p + *o, f->payload, f->len); /* echo */
    *o += f->len;
    return FW_ACK;
}

static int cmd_info(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    (void)f;
    fw_info_payload(fw, p, o);
    return FW_ACK;
}

static int cmd_read_params(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    const int err = bc_pblock_encode(&fw->store.params, fw->store.seq, p + *o, BC_LINK_MAX_PAYLOAD - *o);
    if (err) {
        fw_nak(fw, f->type, f->seq, err, "parameters in force do not encode");
        return FW_NAKED;
    }
    *o += BC_PBLOCK_SIZE;
    return FW_ACK;
}

static int cmd_write_params(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    const uint8_t *in = f->payload;
    size_t i = 0;
    uint32_t off, total, n;
    if (f->len < 4u) {
        fw_nak(fw, f->type, f->seq, BC_ERR_FORMAT, "WRITE_PARAMS needs offset and total");
        return FW_NAKED;
    }
    off = bc_le_get16(in, &i);
    total = bc_le_get16(in, &i);
    n = f->len - 4u;
    if (total != BC_PBLOCK_SIZE) {
        fw_nak(fw, f->type, f->seq, BC_ERR_VERSION, "block size is not the v1 parameter block's");
        return FW_NAKED;
    }
    if (off > total || n > total - off) {
        fw_nak(fw, f->type, f->seq, BC_ERR_BOUNDS, "chunk runs past the block");
        return FW_NAKED;
    }
    if (off == 0) memset(fw->staged_have, 0, sizeof fw->staged_have); /* a new upload */
    memcpy(fw->staged + off, in + 4, n);
    for (i = off; i < off + n; i++) fw->staged_have[i / 8u] |= (uint8_t)(1u << (i % 8u));
    bc_le_put16(p, o, off + n);
    return FW_ACK;
}

static int cmd_commit(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    bc_params np;
    uint32_t bseq, want;
    size_t i = 0;
    int err;
    if (f->len < 4u) {
        fw_nak(fw, f->type, f->seq, BC_ERR_FORMAT, "COMMIT needs the CRC of the staged block");
        return FW_NAKED;
    }
    want = bc_le_get32(f->payload, &i);
    if (!staged_complete(fw)) {
        fw_nak(fw, f->type, f->seq, BC_ERR_TOO_FEW, "staged block is incomplete");
        return FW_NAKED;
    }
    if (bc_crc32(0, fw->staged, BC_PBLOCK_SIZE) != want) {
        fw_nak(fw, f->type, f->seq, BC_ERR_CRC, "staged block differs from what the host sent");
        return FW_NAKED;
    }
    err = bc_pblock_decode(fw->staged, BC_PBLOCK_SIZE, &np, &bseq);
    if (err) {
        fw_nak(fw, f->type, f->seq, err,
               err == BC_ERR_CRC       ? "parameter block CRC is wrong"
               : err == BC_ERR_VERSION ? "unknown parameter block version"
               : err == BC_ERR_FORMAT  ? "not a parameter block (magic or length)"
                                       : "parameter values out of range");
        return FW_NAKED;
    }
    if (!fw->b->flash) {
        fw_nak(fw, f->type, f->seq, BC_ERR_IO, "board has no parameter flash");
        return FW_NAKED;
    }
    err = bc_store_commit(fw->b->flash, &fw->store, &np);
    if (err) {
        /* The old set stays in force (the store changes only on success). */
        fw_log(fw, 2, "parameter commit failed, previous set kept", bc_strerror(err), 0, 0, 1);
        fw_nak(fw, f->type, f->seq, err, "flash write failed; previous parameters kept");
        return FW_NAKED;
    }
    memset(fw->staged_have, 0, sizeof fw->staged_have);
    bc_le_put32(p, o, fw->store.seq);
    p[(*o)++] = (uint8_t)fw->store.slot;
    return FW_ACK;
}

static int cmd_stream_start(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    size_t i = 0;
    (void)p;
    (void)o;
    if (f->len >= 4u) fw->period_us = bc_le_get32(f->payload, &i);
    if (f->len >= 8u) fw->debounce_us = bc_le_get32(f->payload, &i);
    if (f->len >= 16u) {
        const uint32_t delay = bc_le_get32(f->payload, &i), window = bc_le_get32(f->payload, &i);
        if (delay != 0xFFFFFFFFu) fw->trigger_delay_us = delay; /* all ones, or window 0: the board's */
        if (window) fw->match_window_us = window;
    }
    fw->streaming = 1;
    if (fw->store.factory)
        fw_log(fw, 1, "running on factory defaults: no valid parameter slot", NULL, 0, 0, 1);
    return FW_ACK;
}

static int cmd_stream_stop(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    (void)f;
    (void)p;
    (void)o;
    fw->streaming = 0;
    return FW_ACK;
}

static int cmd_trigger(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    (void)f;
    bc_le_put32(p, o, fw->frame_seq);
    return FW_ACK_THEN_CAPTURE;
}

static int cmd_stats(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    (void)f;
    fw_stats_payload(fw, p, o);
    return FW_ACK;
}

static int cmd_reset(bc_fw *fw, const bc_link_frame *f, uint8_t *p, size_t *o)
{
    (void)f;
    (void)p;
    (void)o;
    fw->reset_requested = 1;
    return FW_ACK;
}

/* One row per board-bound command type. */
static const struct {
    uint8_t type;
    fw_handler fn;
} fw_commands[] = {
    {BC_MSG_PING, cmd_ping},
    {BC_MSG_INFO, cmd_info},
    {BC_MSG_READ_PARAMS, cmd_read_params},
    {BC_MSG_WRITE_PARAMS, cmd_write_params},
    {BC_MSG_COMMIT, cmd_commit},
    {BC_MSG_STREAM_START, cmd_stream_start},
    {BC_MSG_STREAM_STOP, cmd_stream_stop},
    {BC_MSG_TRIGGER, cmd_trigger},
    {BC_MSG_STATS, cmd_stats},
    {BC_MSG_RESET, cmd_reset},
};

/* Applies a new command through its row of fw_commands: ACKs with the payload the handler filled (after the
 * command byte), or leaves the handler's NAK; an unknown type is NAKed here. */
static void fw_command(bc_fw *fw, const bc_link_frame *f)
{
    uint8_t p[BC_LINK_MAX_PAYLOAD];
    size_t o = 0, k;
    int next = -1;
    p[o++] = f->type;
    for (k = 0; k < sizeof fw_commands / sizeof fw_commands[0]; k++)
        if (fw_commands[k].type == f->type) {
            next = fw_commands[k].fn(fw, f, p, &o);
            break;
        }
    if (next < 0) {
        fw_nak(fw, f->type, f->seq, BC_ERR_FORMAT, "unknown command type");
        return;
    }
    if (next == FW_NAKED) return;
    fw->stat[BC_STAT_COMMANDS]++;
    fw_answer(fw, BC_MSG_ACK, f->seq, p, (uint32_t)o);
    if (next == FW_ACK_THEN_CAPTURE) {
        uint64_t now = bc_clock_now_us(&fw->b->clock);
        if (bc_trigger_present(&fw->b->trigger))
            (void)bc_trigger_pulse(&fw->b->trigger, fw->b->strobe_us ? fw->b->strobe_us : BC_FW_STROBE_US);
        fw_trigger(fw, now, 1);
    }
}

int bc_fw_handle(bc_fw *fw, int err, const bc_link_frame *f)
{
    if (err == BC_ERR_VERSION) {
        /* Refused by name, and not entered in the duplicate window. */
        fw_nak(fw, f->type, f->seq, BC_ERR_VERSION, "unknown protocol version");
        fw->has_last = 0;
        return BC_OK;
    }
    if (err < 0) return BC_OK;               /* CRC or length: the sender retries */
    if (f->type >= BC_MSG_ACK) return BC_OK; /* board-bound frames only */
    if (f->type == BC_MSG_PING && f->len >= 4u && !memcmp(f->payload, "SESS", 4)) {
        /* A host starts a session (its sequence numbers start anywhere):
         * the duplicate window is re-anchored at this PING, unless it is a
         * retry of the PING that anchored it. */
        if (!(fw->dd.valid && fw->dd.latest == f->seq)) {
            memset(&fw->dd, 0, sizeof fw->dd);
            fw->has_last = 0;
        }
    }
    if (!bc_link_dedupe_accept(&fw->dd, f->seq)) {
        fw->stat[BC_STAT_DUPLICATES]++;
        if (fw->has_last && fw->last_cmd_seq == f->seq)
            (void)fw_write(fw, fw->last_resp, fw->last_resp_len);
        else {
            uint8_t p[2] = {f->type, 1u}; /* an old copy: acknowledged, marked duplicate */
            int n = bc_link_encode(BC_MSG_ACK, f->seq, p, 2, fw->tx, sizeof fw->tx);
            if (n > 0) (void)fw_write(fw, fw->tx, (uint32_t)n);
        }
        return BC_OK;
    }
    fw_command(fw, f);
    return BC_OK;
}

/* ---- the loop -------------------------------------------------------------- */

int bc_fw_poll_link(bc_fw *fw, uint32_t timeout_ms)
{
    uint8_t buf[512];
    bc_link_frame f;
    int n, i, r;
    if (!bc_link_present(&fw->b->link)) return BC_OK;
    n = bc_link_read(&fw->b->link, buf, sizeof buf, timeout_ms);
    if (n < 0) {
        /* The peer went away (cable, host exit): a new host starts afresh. */
        bc_link_decoder_init(&fw->dec);
        memset(&fw->dd, 0, sizeof fw->dd);
        fw->has_last = 0;
        fw->streaming = 0;
        return BC_OK;
    }
    if (n == 0) {
        while ((r = bc_link_idle(&fw->dec, &f)) != 0) BC_TRY(bc_fw_handle(fw, r < 0 ? r : 0, &f));
        return BC_OK;
    }
    for (i = 0; i < n; i++) {
        r = bc_link_feed(&fw->dec, buf[i], &f);
        while (r != 0) {
            BC_TRY(bc_fw_handle(fw, r < 0 ? r : 0, &f));
            r = bc_link_poll(&fw->dec, &f);
        }
    }
    return BC_OK;
}

int bc_fw_step(bc_fw *fw, uint32_t link_ms, uint32_t trig_ms)
{
    BC_TRY(bc_fw_poll_link(fw, link_ms));
    if (fw->reset_requested) {
        /* A soft reset: parameters re-read from flash, counters and sensor
         * restarted. The duplicate window survives it, so a retried RESET
         * (its ACK lost) is acknowledged again, not applied twice. */
        bc_link_dedupe dd = fw->dd;
        uint32_t n = fw->last_resp_len;
        uint16_t seq = fw->last_cmd_seq;
        uint8_t resp[BC_LINK_MAX_FRAME];
        memcpy(resp, fw->last_resp, n);
        BC_TRY(bc_fw_shutdown(fw));
        BC_TRY(bc_fw_init(fw, fw->b, fw->ws, fw->res));
        fw->dd = dd;
        memcpy(fw->last_resp, resp, n);
        fw->last_resp_len = n;
        fw->last_cmd_seq = seq;
        fw->has_last = 1;
        return BC_OK;
    }
    BC_TRY(bc_fw_poll_trigger(fw, trig_ms));
    return bc_fw_poll_sensor(fw, 0);
}
