/*
 * Link protocol framing (docs/SPEC-link.md): a bounded, byte-at-a-time
 * decoder that resynchronises after garbage, and the encoder. Both sides
 * (firmware and host) use this code.
 */
#ifndef BALLCAL_BC_LINK_H
#define BALLCAL_BC_LINK_H

#include <stddef.h>
#include <stdint.h>

#include "ballcal/bc_error.h"

#ifdef __cplusplus
extern "C" {
#endif

#define BC_LINK_SYNC0 0xBCu
#define BC_LINK_SYNC1 0x5Au
#define BC_LINK_VERSION 2u /* 2: RESULT records of 36 bytes (the centre's 1 sigma, the sphere's polarity) */
#define BC_LINK_HEADER 8u
#define BC_LINK_MAX_PAYLOAD 1024u
#define BC_LINK_MAX_FRAME (BC_LINK_HEADER + BC_LINK_MAX_PAYLOAD + 4u)

enum bc_link_type {
    BC_MSG_PING = 0x01,
    BC_MSG_INFO = 0x02,
    BC_MSG_READ_PARAMS = 0x03,
    BC_MSG_WRITE_PARAMS = 0x04,
    BC_MSG_COMMIT = 0x05,
    BC_MSG_STREAM_START = 0x06,
    BC_MSG_STREAM_STOP = 0x07,
    BC_MSG_TRIGGER = 0x08,
    BC_MSG_STATS = 0x09,
    BC_MSG_RESET = 0x0A,
    BC_MSG_ACK = 0x80,
    BC_MSG_NAK = 0x81,
    BC_MSG_RESULT = 0x90,
    BC_MSG_LOG = 0x91
};

typedef struct bc_link_frame {
    uint8_t version, type;
    uint16_t seq;
    uint16_t len;
    const uint8_t *payload; /* the decoder's copy, valid until the next frame */
} bc_link_frame;

typedef struct bc_link_decoder {
    uint8_t buf[BC_LINK_MAX_FRAME];
    uint8_t payload[BC_LINK_MAX_PAYLOAD]; /* the last frame's payload */
    uint32_t have;                        /* bytes of the current candidate frame */
    uint32_t need;                        /* total bytes of the candidate, once the header is in */
    uint32_t frames, crc_errors, oversize, bad_version, resyncs; /* counters */
} bc_link_decoder;

void bc_link_decoder_init(bc_link_decoder *d);

/* Feeds one byte. Returns 1 with *f set when a valid frame completes, 0 when
 * more bytes are needed, or a negative code for a rejected candidate
 * (BC_ERR_CRC, BC_ERR_BOUNDS for a length over the maximum, BC_ERR_VERSION
 * with f->seq and f->type set so the receiver can refuse by name). After a
 * rejection the decoder resynchronises on the bytes it has already seen;
 * when feed returns non-zero, call bc_link_poll until it returns 0 to drain
 * frames that were already buffered. */
int bc_link_feed(bc_link_decoder *d, uint8_t byte, bc_link_frame *f);
int bc_link_poll(bc_link_decoder *d, bc_link_frame *f);
/* Call when a read times out (the line is idle): a partial candidate that
 * will never complete (corrupted length, truncated frame) is dropped and the
 * bytes buffered after it rescanned. Returns like bc_link_poll. */
int bc_link_idle(bc_link_decoder *d, bc_link_frame *f);

/* Encodes a frame into out; returns its length, or BC_ERR_BOUNDS /
 * BC_ERR_WORKSPACE. */
int bc_link_encode(uint8_t type, uint16_t seq, const void *payload, uint32_t len, uint8_t *out, size_t cap);

#ifdef __cplusplus
}
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Receiver-side duplicate detection over a 64-deep window of sequence
 * numbers (16-bit serial arithmetic): a command is applied only when
 * bc_link_dedupe_accept returns 1; a duplicate (0) is acknowledged again
 * without being applied; anything older than the window is treated as one. */
typedef struct bc_link_dedupe {
    uint16_t latest;
    uint64_t seen; /* bit i: latest - i was accepted */
    uint8_t valid;
} bc_link_dedupe;
int bc_link_dedupe_accept(bc_link_dedupe *w, uint16_t seq);
#ifdef __cplusplus
}
#endif

#endif
