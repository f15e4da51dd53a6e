/*
 * What every Linux-hosted board (sim, cm4) shares: the CLOCK_MONOTONIC clock
 * (the clock of V4L2 and gpiod timestamps) and a SIGTERM/SIGINT stop flag for
 * the main loop.
 */
#ifndef BALLCAL_FW_LINUX_H
#define BALLCAL_FW_LINUX_H

#include "hal.h"

extern const bc_clock_ops bc_linux_clock_ops;
/* The clock device every Linux board runs on (no context). */
#define bc_linux_clock ((bc_clock){&bc_linux_clock_ops, NULL})
uint64_t bc_linux_now_us(void);
/* Installs the handlers (and ignores SIGPIPE); bc_linux_stop_requested() turns 1 on a signal. */
void bc_linux_catch_stop_signals(void);
int bc_linux_stop_requested(void);

#endif
