/*
 * The board's RESULT records and STATS counters, as they travel on the link
 * (docs/SPEC-link.md, "RESULT" and "STATS"). Both directions live here, as
 * bc_pblock keeps both directions of the parameter block: the firmware
 * encodes, the host decodes, and neither needs the other's headers.
 * Pure, bounded functions over caller buffers; no state.
 */
#ifndef BALLCAL_BC_RECORD_H
#define BALLCAL_BC_RECORD_H

#include <stddef.h>
#include <stdint.h>

#include "ballcal/bc_core.h"
#include "ballcal/bc_link.h"

#ifdef __cplusplus
extern "C" {
#endif

/* RESULT payload layout: a 28-byte header, then n records of 36 bytes (link
 * version 2: version 1's 28 bytes and the centre's 1 sigma, its correlation
 * and the sphere's polarity). */
#define BC_RESULT_HEADER 28u
#define BC_RESULT_RECORD 36u
#define BC_RESULT_PER_FRAME ((BC_LINK_MAX_PAYLOAD - BC_RESULT_HEADER) / BC_RESULT_RECORD) /* 27 */

/* STATS counters, in wire order. */
enum bc_stat {
    BC_STAT_FRAMES,           /* frames measured                                    */
    BC_STAT_FRAME_ERRORS,     /* frames the core refused (format, bounds)           */
    BC_STAT_OVERRUNS,         /* frames whose processing exceeded the period        */
    BC_STAT_TRIGGERS,         /* accepted triggers (input edges + software)         */
    BC_STAT_BOUNCES,          /* edges inside the debounce window                   */
    BC_STAT_BUSY_TRIGGERS,    /* triggers that came while a frame was in processing */
    BC_STAT_MISSED_TRIGGERS,  /* expected triggers that never came (period known)   */
    BC_STAT_SENSOR_TIMEOUTS,  /* accepted triggers whose frame never arrived        */
    BC_STAT_SENSOR_ERRORS,    /* other sensor failures                              */
    BC_STAT_SEQ_GAPS,         /* sensor frame numbers skipped                       */
    BC_STAT_LINK_FRAMES,      /* valid frames received                              */
    BC_STAT_CRC_ERRORS,       /* received candidates with a bad CRC                 */
    BC_STAT_OVERSIZE,         /* received candidates over the maximum length        */
    BC_STAT_BAD_VERSION,      /* frames of an unknown protocol version (refused)    */
    BC_STAT_RESYNCS,          /* partial candidates dropped on an idle line         */
    BC_STAT_COMMANDS,         /* commands applied                                   */
    BC_STAT_DUPLICATES,       /* repeated commands acknowledged, not applied        */
    BC_STAT_NAKS,             /* commands refused                                   */
    BC_STAT_RESULTS_SENT,     /* RESULT frames written                              */
    BC_STAT_LINK_WRITE_ERRS,  /* frames the link could not write                    */
    BC_STAT_WORST_US,         /* longest processing time, us                        */
    BC_STAT_MEAN_US,          /* mean processing time, us                           */
    BC_STAT_FACTORY,          /* 1: running on factory defaults (both slots bad)    */
    BC_STAT_PARAM_SEQ,        /* sequence number of the parameter set in force      */
    BC_STAT_TRIGGER_OVERFLOW, /* edges the trigger driver itself lost               */
    BC_STAT_EARLY_FRAMES,     /* frames that started before every trigger's window  */
    BC_STAT_LATE_FRAMES,      /* triggers whose window passed with no frame in it   */
    BC_STAT_COUNT
};

/* A RESULT payload's header, decoded. */
typedef struct bc_result_head {
    uint32_t frame_seq, proc_us, param_seq;
    uint64_t ts_us;
    int32_t status;     /* 0 or a bc_err, sign-extended from 16 bits          */
    uint8_t correction; /* the first record's correction (0 when n = 0)      */
    uint8_t part, nparts, n;
    uint16_t total; /* spheres in the frame over all parts                */
} bc_result_head;

/* One sphere's record, decoded (fixed point as sent). */
typedef struct bc_result_rec {
    bc_q16_t u, v, ecx, ecy; /* centre and ellipse centre, Q16 px          */
    uint32_t flags;
    uint16_t fit_rms_q16; /* Q16 px, saturated at 0xFFFF (1 px)         */
    uint16_t edge_points, arc_deg, contrast;
    uint16_t sigma_u_q16, sigma_v_q16; /* the centre's 1 sigma, Q16 px; 0xFFFF: 1 px or more, or unknown */
    int16_t rho_q15;                   /* correlation of u and v, Q15          */
    uint8_t polarity;                  /* the sphere's: enum bc_polarity        */
} bc_result_rec;

/* Encodes part `part` of a frame's RESULT payload into out[0..cap); returns
 * its length, BC_ERR_ARG for a part past the last, BC_ERR_WORKSPACE when cap
 * is short. A frame of status != 0 (or r == NULL) is one part, no records. */
int bc_result_encode(uint8_t *out, size_t cap, uint32_t frame_seq, uint64_t ts_us, uint32_t proc_us,
                     int status, uint32_t param_seq, const bc_result *r, uint32_t part);

/* Decodes the header of an n-byte payload: BC_ERR_FORMAT when n is shorter
 * than the header, or shorter than the h->n records it announces (h is then
 * filled, so a caller can say how many bytes were expected). */
int bc_result_decode_head(const uint8_t *p, size_t n, bc_result_head *h);

/* Decodes record k (< h->n) of a payload that bc_result_decode_head
 * accepted: BC_ERR_ARG for k out of range or a short payload. */
int bc_result_decode_rec(const uint8_t *p, size_t n, uint32_t k, bc_result_rec *s);

#ifdef __cplusplus
}
#endif

#endif
