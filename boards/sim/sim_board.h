/*
 * The sim board (docs/architecture.md, "Boards"): the sim sensor, run at its scene's frame format,
 * and a clock. The firmware process (sim_board.c), the tests and the fuzzers attach the flash,
 * trigger lines and link they use: sim_flash_dev(), sim_trigger_dev(), sim_link_dev() or their
 * own fakes.
 */
#ifndef BALLCAL_SIM_BOARD_H
#define BALLCAL_SIM_BOARD_H

#include <string.h>

#include "hal.h"
#include "sim_sensor.h"

#ifdef __cplusplus
extern "C" {
#endif

static inline bc_board sim_board(const char *name, sim_sensor *sen, bc_clock clock)
{
    bc_board b;
    memset(&b, 0, sizeof b);
    b.name = name;
    b.sensor = sim_sensor_dev(sen);
    b.clock = clock;
    b.width = sen->width;
    b.height = sen->height;
    b.bits = sen->bits;
    return b;
}

#ifdef __cplusplus
}
#endif

#endif
