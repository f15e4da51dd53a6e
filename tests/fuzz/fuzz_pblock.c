/* libFuzzer harness: the flash parameter block decoder; whatever it accepts
 * must re-encode to the same bytes. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "ballcal/bc_pblock.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    bc_params p;
    uint32_t seq;
    uint8_t again[BC_PBLOCK_SIZE];
    if (bc_pblock_decode(data, size, &p, &seq) != BC_OK) return 0;
    if (bc_pblock_encode(&p, seq, again, sizeof again) != BC_OK) abort();
    if (memcmp(again, data, BC_PBLOCK_SIZE) != 0) abort();
    return 0;
}
