/*
 * Board HAL: constant ops tables with a context pointer (littlefs/Zephyr
 * style). The firmware talks only to these: sensor, trigger, link, flash
 * and clock. Every op returns BC_OK (or a byte count) or a negative bc_err;
 * none may block longer than the timeout it is given. A board is one
 * bc_board value: data (names, geometry) plus these tables
 * (docs/architecture.md, "Boards").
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

/* Trigger lines: the stage's trigger input (edges with timestamps) and a
 * strobe output (the software trigger, wired to the camera's trigger).
 * wait() returns BC_OK with the edge's timestamp (the clock's microseconds)
 * or BC_ERR_TIMEOUT after timeout_ms with no edge. Edges that arrive while
 * nobody waits are queued by the driver (gpiod's kernel FIFO, the sim's
 * emulated line) and returned in order. lost() (may be NULL) returns how
 * many edges the driver itself dropped (a full queue). */
typedef struct bc_trigger_ops {
    int (*wait)(void *ctx, uint32_t timeout_ms, uint64_t *ts_us);
    int (*pulse)(void *ctx, uint32_t width_us);
    uint32_t (*lost)(void *ctx);
} bc_trigger_ops;

/* Byte link to the host (Unix socket on the sim, USB FunctionFS bulk
 * endpoints on a real board). read() returns the bytes read (1..cap), 0 on a
 * timeout, or a negative code (BC_ERR_IO: the peer is gone; the firmware
 * keeps serving and reads again). write() writes all n bytes or fails. */
typedef struct bc_link_ops {
    int (*read)(void *ctx, uint8_t *buf, uint32_t cap, uint32_t timeout_ms);
    int (*write)(void *ctx, const uint8_t *buf, uint32_t n, uint32_t timeout_ms);
} bc_link_ops;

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
    const bc_trigger_ops *trigger; /* NULL: software triggers only */
    void *trigger_ctx;
    const bc_link_ops *link; /* NULL: no host link (offline runs) */
    void *link_ctx;
    /* The frame format the board's sensor is run at. */
    uint32_t width, height;
    uint8_t bits;
} bc_board;

#endif
