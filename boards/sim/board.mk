# Board: sim — the x86-64 simulation board (default).
# The firmware runs as a Linux process; the sensor renders frames with
# sim/bc_render.c, the clock is CLOCK_MONOTONIC.
BOARD_DESC    := x86-64 simulation board (Linux process)
BOARD_CC      := gcc
BOARD_CFLAGS  := -O2 -g
# The core and renderer also go into libballcal and the Python module (position-independent).
BOARD_PIC     := -fPIC
BOARD_LDFLAGS :=
BOARD_LIBS    := -lcjson -lm
BOARD_HOSTED  := 1
# Simulated pin names (trigger input, strobe output) used by later issues.
BOARD_PIN_TRIGGER_IN  := SIM_GPIO0
BOARD_PIN_STROBE_OUT  := SIM_GPIO1
