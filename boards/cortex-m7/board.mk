# Board: cortex-m7 — core-only build for Cortex-M7 MCUs (no firmware yet).
# `make core-mcu` builds build/cortex-m7/libballcal_core.a with soft float
# disabled in practice: the core uses no floating point at all, and the
# build checks that no soft-float helper is referenced.
BOARD_DESC    := Cortex-M7 core library (arm-none-eabi)
BOARD_CC      := arm-none-eabi-gcc
BOARD_AR      := arm-none-eabi-ar
BOARD_SIZE    := arm-none-eabi-size
BOARD_PIC     :=
# -fstack-usage and -fcallgraph-info: the worst stack depth of each entry point (tools/core_mcu_report.sh)
BOARD_CFLAGS  := -mcpu=cortex-m7 -mthumb -mfloat-abi=soft -ffreestanding -Os -fstack-usage -fcallgraph-info=su \
                 -ffunction-sections -fdata-sections -DBC_MAX_LABELS=2048u -DBC_MAX_EDGE_POINTS=512u
BOARD_HOSTED  := 0
# The board's sources: none yet (the core alone; no firmware, no drivers).
BOARD_DRIVERS :=
BOARD_MAIN    :=
BOARD_INC     :=
BOARD_RENDER  :=
