/*
 * The board parameter block: the flash form of bc_params (docs/SPEC-flash.md).
 * Encoding and decoding are pure, bounded functions over caller buffers.
 */
#ifndef BALLCAL_BC_PBLOCK_H
#define BALLCAL_BC_PBLOCK_H

#include <stddef.h>
#include <stdint.h>

#include "ballcal/bc_core.h"

#ifdef __cplusplus
extern "C" {
#endif

#define BC_PBLOCK_MAGIC 0x42504342u /* "BCPB" little-endian */
#define BC_PBLOCK_VERSION 1u
#define BC_PBLOCK_HEADER 12u
#define BC_PBLOCK_PAYLOAD_V1 118u
#define BC_PBLOCK_SIZE (BC_PBLOCK_HEADER + BC_PBLOCK_PAYLOAD_V1 + 4u) /* 134 bytes */

/* Writes the block for `p` with sequence number `seq` into out[0..BC_PBLOCK_SIZE).
 * The parameters must pass bc_params_check. */
int bc_pblock_encode(const bc_params *p, uint32_t seq, uint8_t *out, size_t cap);

/* Decodes n bytes: BC_ERR_FORMAT (magic, length), BC_ERR_VERSION (unknown
 * version), BC_ERR_CRC, or the bc_params_check error for a block whose CRC
 * holds over out-of-range values. Reads nothing past n. */
int bc_pblock_decode(const uint8_t *in, size_t n, bc_params *p, uint32_t *seq);

#ifdef __cplusplus
}
#endif
#endif
