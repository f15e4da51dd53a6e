# Board: sim — the x86-64 simulation board (default).
# The firmware runs as a Linux process; the sensor renders frames with
# sim/bc_render.c, the clock is CLOCK_MONOTONIC.
BOARD_DESC    := x86-64 simulation board (Linux process)
BOARD_CC      := gcc
BOARD_AR      := ar
BOARD_SIZE    := size
BOARD_CFLAGS  := -O2 -g
# The core and renderer also go into libballcal and the Python module (position-independent).
BOARD_PIC     := -fPIC
BOARD_LDFLAGS :=
BOARD_LIBS    := -lcjson -lm
BOARD_HOSTED  := 1
# The board's sources: its drivers (the HAL's ops, which the tests link too), its main (the firmware
# process: options, board assembly) and its include directory. Also under the board's own name
# (sim_DRIVERS), for the builds that link the sim's drivers beside another board's (tools/cross.mk).
sim_DRIVERS   := boards/sim/sim_flash.c boards/sim/sim_sensor.c boards/sim/sim_gpio.c boards/sim/sim_link.c
sim_MAIN      := boards/sim/sim_board.c
BOARD_DRIVERS := $(sim_DRIVERS)
BOARD_MAIN    := $(sim_MAIN)
sim_INC       := -Iboards/sim
BOARD_INC     := $(sim_INC)
BOARD_SRC_DEFS := -D_POSIX_C_SOURCE=200809L
BOARD_DEFS    :=
# The renderer its sensor draws frames with (sim/, also the host's: libballcal, the Python module).
BOARD_RENDER  := $(wildcard sim/*.c)
# Simulated pin names (trigger input, strobe output) used by later issues.
BOARD_PIN_TRIGGER_IN  := SIM_GPIO0
BOARD_PIN_STROBE_OUT  := SIM_GPIO1
