/*
 * CRC-32 (IEEE 802.3: reflected, polynomial 0xEDB88320, init and xorout 0xFFFFFFFF), the one checksum of
 * the flash block (SPEC-flash.md) and the link frames (SPEC-link.md). Bitwise, no table: 134-byte blocks and
 * link frames of at most a few kB, so the 1 kB a table costs is not worth it on the MCU.
 */
#ifndef BALLCAL_BC_CRC32_H
#define BALLCAL_BC_CRC32_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The CRC of data[0..n) continued from `crc` (0 to start): bc_crc32(bc_crc32(0, a, n), b, m) is the CRC of
 * a then b. "123456789" gives 0xCBF43926. */
uint32_t bc_crc32(uint32_t crc, const void *data, size_t n);

#ifdef __cplusplus
}
#endif

#endif /* BALLCAL_BC_CRC32_H */
