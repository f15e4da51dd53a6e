/*
 * Parameter storage: two slots (A, B) of the flash region, each holding one
 * bc_pblock. A commit writes the inactive slot (erase, program, sync, read
 * back); boot takes the valid slot with the higher sequence number, or the
 * factory defaults, flagged, when neither is valid. A power cut at any point
 * of a commit leaves the old set or the new one, never a mix
 * (docs/SPEC-flash.md).
 */
#ifndef BALLCAL_PARAM_STORE_H
#define BALLCAL_PARAM_STORE_H

#include "hal.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct bc_store {
    bc_params params; /* in force */
    uint32_t seq;     /* its sequence number (0 = factory) */
    int slot;         /* 0, 1, or -1 for factory defaults */
    int factory;      /* 1 when both slots were invalid at boot */
    int slot_err[2];  /* why each slot was rejected at boot (0 = valid) */
} bc_store;

/* Bytes per slot for this flash: the block rounded up to erase blocks. */
uint32_t bc_store_slot_size(const bc_flash *f);
/* Reads both slots and chooses; never fails on bad contents, only on I/O. */
int bc_store_boot(const bc_flash *f, bc_store *st);
/* Writes p to the inactive slot with seq + 1; st changes only on success. */
int bc_store_commit(const bc_flash *f, bc_store *st, const bc_params *p);

#ifdef __cplusplus
}
#endif

#endif
