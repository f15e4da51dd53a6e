#include "ballcal/bc_link.h"

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_q.h"

void bc_link_decoder_init(bc_link_decoder *d)
{
    bc_memset(d, 0, sizeof *d);
}

int bc_link_encode(uint8_t type, uint16_t seq, const void *payload, uint32_t len, uint8_t *out, size_t cap)
{
    uint32_t crc, n = BC_LINK_HEADER + len + 4u;
    if (len > BC_LINK_MAX_PAYLOAD) return BC_ERR_BOUNDS;
    if (!out || (len && !payload)) return BC_ERR_ARG;
    if (cap < n) return BC_ERR_WORKSPACE;
    out[0] = BC_LINK_SYNC0;
    out[1] = BC_LINK_SYNC1;
    out[2] = BC_LINK_VERSION;
    out[3] = type;
    out[4] = (uint8_t)seq;
    out[5] = (uint8_t)(seq >> 8);
    out[6] = (uint8_t)len;
    out[7] = (uint8_t)(len >> 8);
    if (len) bc_memcpy(out + BC_LINK_HEADER, payload, len);
    crc = bc_crc32(0, out + 2, BC_LINK_HEADER - 2u + len);
    out[BC_LINK_HEADER + len] = (uint8_t)crc;
    out[BC_LINK_HEADER + len + 1] = (uint8_t)(crc >> 8);
    out[BC_LINK_HEADER + len + 2] = (uint8_t)(crc >> 16);
    out[BC_LINK_HEADER + len + 3] = (uint8_t)(crc >> 24);
    return (int)n;
}

/* Drops the first byte of the candidate and moves the rest up to the next
 * sync byte to the front, so that a frame starting inside rejected bytes is
 * not lost. Bounded by the candidate's length. */
static void resync(bc_link_decoder *d)
{
    uint32_t i, k;
    d->resyncs++;
    for (i = 1; i < d->have; i++)
        if (d->buf[i] == BC_LINK_SYNC0) break;
    for (k = 0; i + k < d->have; k++) d->buf[k] = d->buf[i + k];
    d->have = k;
    d->need = 0;
}

/* One step of the state machine over the buffered bytes. Returns 1 (frame),
 * a negative code (rejected candidate), 0 with *progress set when the
 * buffer changed, or 0 when more bytes are needed. */
static int step(bc_link_decoder *d, bc_link_frame *f, int *progress)
{
    *progress = 0;
    if (d->have == 0) return 0;
    if (d->buf[0] != BC_LINK_SYNC0 || (d->have >= 2 && d->buf[1] != BC_LINK_SYNC1)) {
        resync(d);
        *progress = 1;
        return 0;
    }
    if (d->need == 0 && d->have >= BC_LINK_HEADER) {
        uint32_t len = (uint32_t)d->buf[6] | (uint32_t)d->buf[7] << 8;
        if (len > BC_LINK_MAX_PAYLOAD) {
            d->oversize++;
            resync(d);
            return BC_ERR_BOUNDS;
        }
        d->need = BC_LINK_HEADER + len + 4u;
        *progress = 1;
        return 0;
    }
    if (d->need && d->have >= d->need) {
        uint32_t len = d->need - BC_LINK_HEADER - 4u, crc, k;
        const uint8_t *c = d->buf + BC_LINK_HEADER + len;
        crc = (uint32_t)c[0] | (uint32_t)c[1] << 8 | (uint32_t)c[2] << 16 | (uint32_t)c[3] << 24;
        if (crc != bc_crc32(0, d->buf + 2, BC_LINK_HEADER - 2u + len)) {
            d->crc_errors++;
            resync(d);
            return BC_ERR_CRC;
        }
        f->version = d->buf[2];
        f->type = d->buf[3];
        f->seq = (uint16_t)(d->buf[4] | d->buf[5] << 8);
        f->len = (uint16_t)len;
        if (len) bc_memcpy(d->payload, d->buf + BC_LINK_HEADER, len);
        f->payload = d->payload;
        for (k = 0; d->need + k < d->have; k++) d->buf[k] = d->buf[d->need + k];
        d->have = k;
        d->need = 0;
        if (f->version != BC_LINK_VERSION) {
            d->bad_version++;
            return BC_ERR_VERSION;
        }
        d->frames++;
        return 1;
    }
    return 0;
}

int bc_link_poll(bc_link_decoder *d, bc_link_frame *f)
{
    int r, progress;
    uint32_t guard;
    /* each step either returns or consumes/advances: at most 2 steps per byte */
    for (guard = 0; guard < 2u * BC_LINK_MAX_FRAME + 4u; guard++) {
        r = step(d, f, &progress);
        if (r != 0 || !progress) return r;
    }
    return 0;
}

int bc_link_idle(bc_link_decoder *d, bc_link_frame *f)
{
    /* The line went quiet with a partial candidate: it will not complete (a
     * corrupted length, a truncated frame). Give it up and rescan what is
     * buffered after it. */
    if (d->have == 0) return 0;
    resync(d);
    return bc_link_poll(d, f);
}

int bc_link_feed(bc_link_decoder *d, uint8_t byte, bc_link_frame *f)
{
    if (d->have >= BC_LINK_MAX_FRAME) resync(d); /* unreachable: need <= max */
    d->buf[d->have++] = byte;
    return bc_link_poll(d, f);
}

int bc_link_dedupe_accept(bc_link_dedupe *w, uint16_t seq)
{
    uint16_t d;
    if (!w->valid) {
        w->valid = 1;
        w->latest = seq;
        w->seen = 1;
        return 1;
    }
    d = (uint16_t)(seq - w->latest);
    if (d != 0 && d < 0x8000u) { /* newer */
        w->seen = d >= 64u ? 0 : w->seen << d;
        w->seen |= 1;
        w->latest = seq;
        return 1;
    }
    d = (uint16_t)(w->latest - seq); /* how much older (0 = the latest) */
    if (d >= 64u) return 0;          /* beyond the window: refuse as a duplicate */
    if (w->seen & ((uint64_t)1 << d)) return 0;
    w->seen |= (uint64_t)1 << d;
    return 1;
}
