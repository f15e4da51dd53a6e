#include "app.h"

#include <string.h>

int bc_app_run(const bc_board *b, const bc_params *p, bc_workspace *ws, bc_result *res, uint32_t nframes,
               uint32_t period_us, bc_result_sink sink, void *sink_ctx, bc_app_stats *st)
{
    uint32_t n = 0, last_seq = 0;
    int have_seq = 0;
    memset(st, 0, sizeof *st);
    BC_TRY(bc_params_check(p));
    BC_TRY(b->sensor->open(b->sensor_ctx));
    BC_TRY(b->sensor->start(b->sensor_ctx));
    while (nframes == 0 || n < nframes) {
        bc_frame f;
        uint32_t seq = 0;
        uint64_t ts = 0, t0, t1;
        int err = b->sensor->dequeue(b->sensor_ctx, &f, &seq, &ts, 1000);
        if (err == BC_ERR_TIMEOUT) {
            st->timeouts++;
            continue;
        }
        if (err == BC_ERR_NOT_FOUND) break; /* sensor has no more frames */
        if (err) {
            (void)b->sensor->stop(b->sensor_ctx);
            return err;
        }
        if (have_seq && seq != last_seq + 1u) st->seq_gaps += seq - last_seq - 1u;
        last_seq = seq;
        have_seq = 1;
        t0 = b->clock->now_us(b->clock_ctx);
        err = bc_detect_spheres(&f, p, ws, res);
        t1 = b->clock->now_us(b->clock_ctx);
        if (err)
            st->errors++;
        else
            st->frames++;
        if (t1 - t0 > st->worst_us) st->worst_us = t1 - t0;
        st->total_us += t1 - t0;
        if (period_us && t1 - t0 > period_us) st->overruns++;
        if (sink) sink(sink_ctx, seq, ts, err, err ? NULL : res, t1 - t0);
        BC_TRY(b->sensor->requeue(b->sensor_ctx, &f));
        n++;
    }
    return b->sensor->stop(b->sensor_ctx);
}
