/*
 * The HAL's contract (firmware/hal.h) as checks any driver can be run through: one suite for every board,
 * as Zephyr's tests/drivers/flash/common runs one on each. Each check returns NULL when the driver keeps
 * the contract, or a sentence naming the op, the arguments and what it did instead. Plain C99 on the HAL
 * alone, so that the sim board's drivers (tests/firmware/test_hal.c, x86 under the sanitizers) and the
 * CM4's on their fakes (tests/cm4/test_cm4.c, aarch64 under qemu) are held to the same checks.
 *
 * Flash (hal.h: "erase() takes erase_size-aligned ranges and leaves them reading 0xFF; prog() takes
 * prog_size-aligned ranges of erased bytes; sync() returns once everything programmed is durable"):
 *   - the geometry: a size that is a whole number of erase blocks, an erase block of whole program units;
 *   - erase leaves 0xFF, in the first and the last block, and nothing beside the range changes;
 *   - what is programmed reads back, one program unit at a time and a block at once, and sync succeeds;
 *   - a range past the end, or an erase or program off its alignment, is refused with a negative code and
 *     changes nothing.
 * Clock: microseconds that never go back, and advance with time (checked over a 2 ms sleep when the
 * clock is a real one).
 * Sensor: open, set_format at its own format (a size it cannot give refused with BC_ERR_FORMAT, without
 * harm), start; each frame `expose` makes (NULL: a free-running sensor) is dequeued at the format asked,
 * sequence numbers increasing, start-of-exposure times that never go back; BC_FW_HOLD + 1 frames held at
 * once (or BC_ERR_BUSY, "none now"), each requeued once; a dequeue with no frame coming returns
 * BC_ERR_TIMEOUT within its timeout; stop, and stop again, succeed.
 * Trigger: with no edge, wait returns BC_ERR_TIMEOUT within its timeout; each edge `edge` raises is
 * returned by the next wait with its timestamp; a strobe pulse succeeds; `lost` (when the driver has one)
 * counts nothing when nothing was dropped.
 * Link: with nothing sent, read returns 0 within its timeout; what the peer sends (`send`) is read back,
 * byte for byte, over as many reads as the driver splits it into; write takes all n bytes (returns n) and
 * the peer receives them (`recv`, which returns the bytes it got within its own wait).
 */
#ifndef BALLCAL_HAL_CONTRACT_H
#define BALLCAL_HAL_CONTRACT_H

#include <stdio.h>
#include <string.h>
#include <time.h>

#include "fw.h"
#include "hal.h"

#define HAL_CONTRACT_MAX_BLOCK 131072u /* the largest erase block these checks take (a NAND's 128 KiB) */

typedef struct hal_contract_buf {
    uint8_t a[HAL_CONTRACT_MAX_BLOCK], b[HAL_CONTRACT_MAX_BLOCK];
    char why[256];
} hal_contract_buf;

static const char *hal_fail(hal_contract_buf *w, const char *fmt, long x, long y)
{
    snprintf(w->why, sizeof w->why, fmt, x, y);
    return w->why;
}

/* The erase block at byte `off` reads `v` in every byte (using w->a). */
static int hal_block_is(const bc_flash *f, uint32_t off, uint8_t v, hal_contract_buf *w)
{
    uint32_t i;
    if (bc_flash_read(f, off, w->a, f->erase_size) != BC_OK) return 0;
    for (i = 0; i < f->erase_size; i++)
        if (w->a[i] != v) return 0;
    return 1;
}

/* A pattern that differs per byte and per block, never 0xFF (so a lost program shows). */
static uint8_t hal_pattern(uint32_t off, uint32_t i)
{
    return (uint8_t)(((off >> 8) * 31u + i * 7u + 1u) % 255u);
}

static const char *hal_flash_contract(const bc_flash *f, hal_contract_buf *w)
{
    const uint32_t E = f->erase_size, P = f->prog_size;
    uint32_t last, i;
    if (!f->ops || !f->ops->read || !f->ops->prog || !f->ops->erase || !f->ops->sync)
        return "flash: an op of the table is NULL";
    if (E == 0 || P == 0 || f->size < 2 * E || f->size % E || E % P)
        return hal_fail(
            w, "flash: geometry %ld-byte erase blocks of %ld-byte program units does not tile the region",
            (long)E, (long)P);
    if (E > HAL_CONTRACT_MAX_BLOCK)
        return hal_fail(w, "flash: erase block %ld over the checks' %ld", (long)E,
                        (long)HAL_CONTRACT_MAX_BLOCK);
    last = f->size - E;
    /* erase leaves 0xFF: the first and the last block */
    if (bc_flash_erase(f, 0, E) != BC_OK || bc_flash_erase(f, last, E) != BC_OK)
        return "flash: erase of the first or the last block failed";
    if (!hal_block_is(f, 0, 0xFF, w) || !hal_block_is(f, last, 0xFF, w))
        return "flash: an erased block does not read 0xFF";
    /* programmed one unit at a time, read back whole; then the last block at once */
    for (i = 0; i < E; i += P) {
        uint32_t k;
        for (k = 0; k < P; k++) w->b[k] = hal_pattern(0, i + k);
        if (bc_flash_prog(f, i, w->b, P) != BC_OK)
            return hal_fail(w, "flash: prog of %ld bytes at %ld failed", (long)P, (long)i);
    }
    for (i = 0; i < E; i++) w->b[i] = hal_pattern(last, i);
    if (bc_flash_prog(f, last, w->b, E) != BC_OK)
        return "flash: prog of a whole block at the region's end failed";
    if (bc_flash_sync(f) != BC_OK) return "flash: sync failed";
    if (bc_flash_read(f, 0, w->a, E) != BC_OK) return "flash: read of the first block failed";
    for (i = 0; i < E; i++)
        if (w->a[i] != hal_pattern(0, i))
            return hal_fail(w, "flash: byte %ld of the first block reads %ld, not what was programmed",
                            (long)i, (long)w->a[i]);
    if (bc_flash_read(f, last, w->a, E) != BC_OK || memcmp(w->a, w->b, E) != 0)
        return "flash: the last block does not read back what was programmed";
    /* a read of a few bytes at an odd offset (the store reads headers so) */
    if (bc_flash_read(f, 3, w->a, 5) != BC_OK) return "flash: read of 5 bytes at offset 3 failed";
    for (i = 0; i < 5; i++)
        if (w->a[i] != hal_pattern(0, 3 + i)) return "flash: a read at an odd offset returns other bytes";
    /* refusals change nothing */
    if (bc_flash_read(f, f->size - 4, w->a, 8) >= 0)
        return "flash: a read past the region's end was not refused";
    if (bc_flash_erase(f, f->size, E) >= 0) return "flash: an erase past the region's end was not refused";
    if (E > 1 && bc_flash_erase(f, E / 2, E) >= 0)
        return "flash: an erase off the erase-block alignment was not refused";
    if (bc_flash_prog(f, f->size, w->b, P) >= 0) return "flash: a prog past the region's end was not refused";
    if (P > 1 && bc_flash_prog(f, E + 1, w->b, P) >= 0)
        return "flash: a prog off the program-unit alignment was not refused";
    if (bc_flash_read(f, 0, w->a, E) != BC_OK) return "flash: read of the first block failed";
    for (i = 0; i < E; i++)
        if (w->a[i] != hal_pattern(0, i)) return "flash: a refused op changed the first block";
    /* erasing one block leaves its neighbour */
    if (bc_flash_erase(f, last, E) != BC_OK || !hal_block_is(f, last, 0xFF, w))
        return "flash: the last block, erased again, does not read 0xFF";
    if (bc_flash_read(f, 0, w->a, E) != BC_OK || w->a[0] != hal_pattern(0, 0) ||
        w->a[E - 1] != hal_pattern(0, E - 1))
        return "flash: erasing the last block changed the first";
    return NULL;
}

static const char *hal_clock_contract(const bc_clock *c, int real, hal_contract_buf *w)
{
    uint64_t t0, prev, t;
    int i;
    if (!c->ops || !c->ops->now_us) return "clock: now_us is NULL";
    t0 = prev = bc_clock_now_us(c);
    for (i = 0; i < 100000; i++) {
        t = bc_clock_now_us(c);
        if (t < prev)
            return hal_fail(w, "clock: went back %ld us after %ld reads", (long)(prev - t), (long)i);
        prev = t;
    }
    if (real) {
        const struct timespec d = {0, 2000000};
        nanosleep(&d, NULL);
        t = bc_clock_now_us(c);
        if (t < t0 + 2000 || t > t0 + 2000000)
            return hal_fail(w, "clock: a 2 ms sleep moved it %ld us (after %ld reads)", (long)(t - t0),
                            100000L);
    }
    return NULL;
}

static double hal_now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec / 1e6;
}

/* `refused_width`: a width (at height, bits) the sensor cannot give, whose set_format must be refused. */
static const char *hal_sensor_contract(const bc_sensor *s, uint32_t width, uint32_t height, uint8_t bits,
                                       uint32_t refused_width, void (*expose)(void *ctx), void *ctx,
                                       hal_contract_buf *w)
{
    bc_frame held[BC_FW_HOLD + 1];
    uint32_t seq = 0, last_seq = 0;
    uint64_t ts = 0, last_ts = 0;
    unsigned k, n = 0, round;
    int rc;
    double t0;
    if (!s->ops || !s->ops->open || !s->ops->set_format || !s->ops->start || !s->ops->dequeue ||
        !s->ops->requeue || !s->ops->stop)
        return "sensor: an op of the table is NULL";
    if (bc_sensor_open(s) != BC_OK) return "sensor: open failed";
    if (bc_sensor_set_format(s, refused_width, height, bits) != BC_ERR_FORMAT)
        return hal_fail(
            w, "sensor: set_format %ld x %ld, a size it cannot give, was not refused with BC_ERR_FORMAT",
            (long)refused_width, (long)height);
    if (bc_sensor_set_format(s, width, height, bits) != BC_OK)
        return "sensor: set_format at its own format failed";
    if (bc_sensor_start(s) != BC_OK) return "sensor: start failed";
    for (round = 0; round < 2; round++) {
        /* BC_FW_HOLD + 1 frames dequeued before any is given back */
        for (k = 0; k < BC_FW_HOLD + 1; k++) {
            if (expose) expose(ctx);
            rc = bc_sensor_dequeue(s, &held[k], &seq, &ts, 2000);
            if (rc == BC_ERR_BUSY) break;
            if (rc != BC_OK)
                return hal_fail(w, "sensor: dequeue %ld of a round returned %ld", (long)k, (long)rc);
            if (held[k].width != width || held[k].height != height || held[k].bits != bits || !held[k].data ||
                held[k].stride < width * (bits > 8 ? 2u : 1u))
                return hal_fail(w, "sensor: a frame came at %ld x %ld, not the format set",
                                (long)held[k].width, (long)held[k].height);
            if (n > 0 && (seq <= last_seq || ts < last_ts))
                return hal_fail(w, "sensor: frame sequence %ld after %ld, or its time went back", (long)seq,
                                (long)last_seq);
            last_seq = seq;
            last_ts = ts;
            n++;
        }
        if (k == 0) return "sensor: no frame could be held (BC_ERR_BUSY at once)";
        while (k-- > 0)
            if (bc_sensor_requeue(s, &held[k]) != BC_OK) return "sensor: requeue of a held frame failed";
    }
    /* nothing exposed: the timeout, and within it */
    t0 = hal_now_ms();
    rc = bc_sensor_dequeue(s, &held[0], &seq, &ts, 50);
    if (expose && rc != BC_ERR_TIMEOUT)
        return hal_fail(w, "sensor: a dequeue with no frame coming returned %ld, not BC_ERR_TIMEOUT",
                        (long)rc, 0);
    if (rc == BC_OK) bc_sensor_requeue(s, &held[0]);
    if (hal_now_ms() - t0 > 50 + 500)
        return hal_fail(w, "sensor: a dequeue with a 50 ms timeout took %ld ms", (long)(hal_now_ms() - t0),
                        0);
    if (bc_sensor_stop(s) != BC_OK || bc_sensor_stop(s) != BC_OK)
        return "sensor: stop, or a second stop, failed";
    return NULL;
}

static const char *hal_trigger_contract(const bc_trigger *t, void (*edge)(void *ctx, uint64_t ts_us),
                                        void *ctx, hal_contract_buf *w)
{
    uint64_t ts = 0;
    double t0;
    int k, rc;
    if (!t->ops || !t->ops->wait || !t->ops->pulse) return "trigger: wait or pulse is NULL";
    t0 = hal_now_ms();
    rc = bc_trigger_wait(t, 20, &ts);
    if (rc != BC_ERR_TIMEOUT)
        return hal_fail(w, "trigger: a wait with no edge returned %ld, not BC_ERR_TIMEOUT", (long)rc, 0);
    if (hal_now_ms() - t0 > 20 + 500)
        return hal_fail(w, "trigger: a wait with a 20 ms timeout took %ld ms", (long)(hal_now_ms() - t0), 0);
    for (k = 0; k < 3; k++) {
        const uint64_t at = 1000000u + (uint64_t)k * 33333u;
        edge(ctx, at);
        rc = bc_trigger_wait(t, 100, &ts);
        if (rc != BC_OK)
            return hal_fail(w, "trigger: the wait after edge %ld returned %ld", (long)k, (long)rc);
        if (ts != at) return hal_fail(w, "trigger: edge %ld came back stamped %ld us", (long)k, (long)ts);
    }
    if (bc_trigger_pulse(t, 100) != BC_OK) return "trigger: a 100 us strobe pulse failed";
    if (bc_trigger_lost(t) != 0)
        return hal_fail(w, "trigger: %ld edges counted lost where none was", (long)bc_trigger_lost(t), 0);
    return NULL;
}

static const char *hal_link_contract(const bc_link *l, void (*send)(void *ctx, const uint8_t *b, uint32_t n),
                                     uint32_t (*recv)(void *ctx, uint8_t *b, uint32_t cap), void *ctx,
                                     hal_contract_buf *w)
{
    static const uint8_t msg[] = "contract: bytes from the host";
    static const uint8_t out[] = "contract: bytes to the host";
    uint32_t got = 0, n;
    double t0;
    int k, rc;
    if (!l->ops || !l->ops->read || !l->ops->write) return "link: read or write is NULL";
    t0 = hal_now_ms();
    rc = bc_link_read(l, w->a, 64, 20);
    if (rc != 0) return hal_fail(w, "link: a read with nothing sent returned %ld, not 0", (long)rc, 0);
    if (hal_now_ms() - t0 > 20 + 500)
        return hal_fail(w, "link: a read with a 20 ms timeout took %ld ms", (long)(hal_now_ms() - t0), 0);
    send(ctx, msg, sizeof msg);
    for (k = 0; k < 200 && got < sizeof msg; k++) {
        rc = bc_link_read(l, w->a + got, (uint32_t)(sizeof msg - got), 20);
        if (rc < 0) return hal_fail(w, "link: read returned %ld after %ld bytes", (long)rc, (long)got);
        got += (uint32_t)rc;
    }
    if (got != sizeof msg || memcmp(w->a, msg, sizeof msg) != 0)
        return hal_fail(w, "link: %ld of the peer's %ld bytes read back", (long)got, (long)sizeof msg);
    rc = bc_link_write(l, out, sizeof out, 1000);
    if (rc != (int)sizeof out)
        return hal_fail(w, "link: write of %ld bytes returned %ld", (long)sizeof out, (long)rc);
    n = recv(ctx, w->b, sizeof out);
    if (n != sizeof out || memcmp(w->b, out, sizeof out) != 0)
        return hal_fail(w, "link: the peer received %ld of the %ld bytes written", (long)n, (long)sizeof out);
    return NULL;
}

#endif
