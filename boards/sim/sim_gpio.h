/*
 * Emulated GPIO of the sim board (Zephyr gpio_emul style): the stage's
 * trigger input line and the strobe output. Tests and the simulated stage
 * drive the input with sim_gpio_edge(); the board's trigger ops read edges
 * from a bounded FIFO (as gpiod's kernel event queue), and an edge that
 * finds the FIFO full is counted in `overflow`. With rate_hz set, the stage
 * itself raises an edge every 1/rate s on the board clock.
 */
#ifndef BALLCAL_SIM_GPIO_H
#define BALLCAL_SIM_GPIO_H

#include <stdint.h>

#include "hal.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_GPIO_FIFO 64

typedef struct sim_gpio {
    uint64_t fifo[SIM_GPIO_FIFO];
    uint32_t head, count, overflow;
    double rate_hz;   /* free-running stage trigger (0 = off) */
    uint64_t next_us; /* its next edge */
    uint32_t pulses;  /* strobe pulses seen on the output */
    uint64_t last_pulse_us;
    bc_clock clock; /* ops NULL: time stands still at 0 */
    int realtime;   /* 1: wait() sleeps until the timeout (a process); 0: returns at once (tests) */
} sim_gpio;

extern const bc_trigger_ops sim_trigger_ops;
static inline bc_trigger sim_trigger_dev(sim_gpio *g)
{
    bc_trigger d = {&sim_trigger_ops, g};
    return d;
}

void sim_gpio_init(sim_gpio *g, bc_clock clock, double rate_hz, int realtime);
/* An edge on the trigger input at ts_us (test and stage side). */
void sim_gpio_edge(sim_gpio *g, uint64_t ts_us);

#ifdef __cplusplus
}
#endif

#endif
