/*
 * Board HAL: constant ops tables with a context pointer (littlefs/Zephyr
 * style). The firmware talks only to these. This revision carries the
 * sensor and clock; trigger, link and flash join with the board issue.
 */
#ifndef BALLCAL_HAL_H
#define BALLCAL_HAL_H

#include <stdint.h>

#include "ballcal/bc_core.h"

typedef struct bc_sensor_ops {
    int (*open)(void *ctx);
    int (*set_format)(void *ctx, uint32_t width, uint32_t height, uint8_t bits);
    int (*start)(void *ctx);
    /* Waits up to timeout_ms for the next frame; BC_ERR_TIMEOUT if none. */
    int (*dequeue)(void *ctx, bc_frame *f, uint32_t *seq, uint64_t *ts_us, uint32_t timeout_ms);
    int (*requeue)(void *ctx, const bc_frame *f);
    int (*stop)(void *ctx);
} bc_sensor_ops;

typedef struct bc_clock_ops {
    uint64_t (*now_us)(void *ctx);
} bc_clock_ops;

typedef struct bc_board {
    const char *name;
    const bc_sensor_ops *sensor;
    void *sensor_ctx;
    const bc_clock_ops *clock;
    void *clock_ctx;
} bc_board;

#endif
