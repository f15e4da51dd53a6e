/* libFuzzer harness: the link decoder on arbitrary bytes (with idle
 * timeouts where a byte is 0xFF 0xFF), the dedupe window on the frames, and
 * the RESULT decoder (bc_record.h) on every frame's payload. */
#include <stdint.h>
#include <stdlib.h>

#include "ballcal/bc_link.h"
#include "ballcal/bc_record.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static bc_link_decoder d; /* harness state; the decoder itself is caller-owned */
    bc_link_dedupe w = {0, 0, 0};
    size_t i;
    bc_link_decoder_init(&d);
    for (i = 0; i < size; i++) {
        bc_link_frame f;
        int r = (i + 1 < size && data[i] == 0xFF && data[i + 1] == 0xFF) ? bc_link_idle(&d, &f)
                                                                         : bc_link_feed(&d, data[i], &f);
        while (r != 0) {
            if (r == 1) {
                if (f.len > BC_LINK_MAX_PAYLOAD) abort();
                (void)bc_link_dedupe_accept(&w, f.seq);
                {
                    bc_result_head h;
                    bc_result_rec q;
                    uint32_t k;
                    if (bc_result_decode_head(f.payload, f.len, &h) == 0)
                        for (k = 0; k < h.n; k++)
                            if (bc_result_decode_rec(f.payload, f.len, k, &q) != 0) abort();
                }
            }
            r = bc_link_poll(&d, &f);
        }
        if (d.have > BC_LINK_MAX_FRAME) abort();
    }
    return 0;
}
