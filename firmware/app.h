/* The board application's per-frame loop: dequeue, measure, emit, requeue. */
#ifndef BALLCAL_APP_H
#define BALLCAL_APP_H

#include "hal.h"

typedef struct bc_app_stats {
    uint32_t frames;   /* frames measured                                  */
    uint32_t overruns; /* frames whose processing exceeded the period       */
    uint32_t seq_gaps; /* sensor sequence numbers skipped                   */
    uint32_t timeouts; /* dequeue timeouts                                  */
    uint32_t errors;   /* frames the core refused (bad format, bounds)      */
    uint64_t worst_us; /* longest processing time                           */
    uint64_t total_us; /* sum of processing times                           */
} bc_app_stats;

/* Called once per measured frame (also for refused frames, with err set). */
typedef void (*bc_result_sink)(void *ctx, uint32_t seq, uint64_t ts_us, int err, const bc_result *r,
                               uint64_t proc_us);

/* Runs nframes frames (0 = until the sensor stops with BC_ERR_NOT_FOUND).
 * period_us: frame period for overrun accounting (0 = none). */
int bc_app_run(const bc_board *b, const bc_params *p, bc_workspace *ws, bc_result *res, uint32_t nframes,
               uint32_t period_us, bc_result_sink sink, void *sink_ctx, bc_app_stats *st);

#endif
