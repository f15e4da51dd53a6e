/*
 * Little-endian field access for the wire and flash formats, with a cursor.
 * The caller checks the bounds before a run of puts or gets (each format's
 * length is fixed or checked first); these do no checking of their own.
 */
#ifndef BALLCAL_BC_LE_H
#define BALLCAL_BC_LE_H

#include <stddef.h>
#include <stdint.h>

static inline void bc_le_put16(uint8_t *b, size_t *o, uint32_t v)
{
    b[*o] = (uint8_t)v;
    b[*o + 1] = (uint8_t)(v >> 8);
    *o += 2;
}
static inline void bc_le_put32(uint8_t *b, size_t *o, uint32_t v)
{
    bc_le_put16(b, o, v & 0xFFFFu);
    bc_le_put16(b, o, v >> 16);
}
static inline void bc_le_put64(uint8_t *b, size_t *o, uint64_t v)
{
    bc_le_put32(b, o, (uint32_t)(v & 0xFFFFFFFFu));
    bc_le_put32(b, o, (uint32_t)(v >> 32));
}
static inline uint32_t bc_le_get16(const uint8_t *b, size_t *o)
{
    uint32_t v = (uint32_t)b[*o] | (uint32_t)b[*o + 1] << 8;
    *o += 2;
    return v;
}
static inline uint32_t bc_le_get32(const uint8_t *b, size_t *o)
{
    uint32_t lo = bc_le_get16(b, o);
    return lo | bc_le_get16(b, o) << 16;
}
static inline uint64_t bc_le_get64(const uint8_t *b, size_t *o)
{
    uint64_t lo = bc_le_get32(b, o);
    return lo | (uint64_t)bc_le_get32(b, o) << 32;
}
/* Two's-complement reinterpretation without implementation-defined casts. */
static inline int32_t bc_le_s32(uint32_t v)
{
    return v <= 0x7FFFFFFFu ? (int32_t)v : -(int32_t)(0xFFFFFFFFu - v) - 1;
}
static inline int32_t bc_le_s16(uint32_t v)
{
    return v <= 0x7FFFu ? (int32_t)v : (int32_t)v - 65536;
}

#endif
