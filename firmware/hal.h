/*
 * Board HAL: constant ops tables with a context pointer (littlefs/Zephyr
 * style). The firmware talks only to these. This revision carries the
 * sensor, the clock and the flash; trigger and link join with the board issue.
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

/* Flash region (NOR or eMMC partition) behind the parameter store. Offsets
 * are relative to the region. erase() takes erase_size-aligned ranges and
 * leaves them reading 0xFF; prog() takes prog_size-aligned ranges of erased
 * bytes; sync() returns once everything programmed is durable. */
typedef struct bc_flash_ops {
    int (*read)(void *ctx, uint32_t off, void *buf, uint32_t n);
    int (*prog)(void *ctx, uint32_t off, const void *buf, uint32_t n);
    int (*erase)(void *ctx, uint32_t off, uint32_t n);
    int (*sync)(void *ctx);
} bc_flash_ops;

typedef struct bc_flash {
    const bc_flash_ops *ops;
    void *ctx;
    uint32_t size;       /* bytes in the region */
    uint32_t erase_size; /* bytes per erase block */
    uint32_t prog_size;  /* bytes per program unit */
} bc_flash;

typedef struct bc_board {
    const char *name;
    const bc_sensor_ops *sensor;
    void *sensor_ctx;
    const bc_clock_ops *clock;
    void *clock_ctx;
    const bc_flash *flash;
} bc_board;

#endif
