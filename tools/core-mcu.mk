# make core-mcu: the core for Cortex-M7 (boards/cortex-m7/board.mk).
# Builds build/cortex-m7/libballcal_core.a, then checks that its undefined
# symbols are only mem* and libgcc integer helpers (no soft float), that
# .data + .bss stay under 256 bytes, and prints code size and the worst
# stack depth per public entry point from -fstack-usage and the call graph.
include boards/cortex-m7/board.mk
OUT  := build/cortex-m7
SRC  := $(wildcard common/src/*.c)
OBJ  := $(patsubst common/src/%.c,$(OUT)/%.o,$(SRC))
WARN := -std=c99 -Wall -Wextra -Wpedantic -Werror -Wconversion -Wshadow -Wstrict-prototypes

all: $(OUT)/libballcal_core.a
	@sh tools/core_mcu_report.sh $(OUT)

$(OUT)/%.o: common/src/%.c | $(OUT)
	@echo "  CC(M7)  $<"
	@$(BOARD_CC) $(WARN) $(BOARD_CFLAGS) -fcallgraph-info=su -MMD -MP -Icommon/include -c $< -o $@

$(OUT)/libballcal_core.a: $(OBJ)
	@$(BOARD_AR) rcs $@ $^

$(OUT):
	@mkdir -p $@

# header dependencies (-MMD), so a changed header rebuilds what includes it
-include $(wildcard $(OUT)/*.d)
