# The core on a Cortex-M7, run, not assumed (issue 38): build/cortex-m7/core_run.elf is the core's
# per-frame job (boards/cortex-m7/run/core_run.c) linked bare metal for the MPS2 AN500 board, which
# qemu-system-arm -M mps2-an500 emulates; build/cortex-m7/core_run_x86 is the same source built for this
# machine with the same bounds, under ASan and UBSan. tools/core_mcu_run.sh runs both on frames and compares
# every field of every result. Invoked by `make core-mcu`, `make test` (tools/core_mcu_check.sh) and
# `make bench`.
include boards/cortex-m7/board.mk
BOARD := cortex-m7
FW_SAY ?= @:
include tools/firmware.mk
RUN     := boards/cortex-m7/run
# the bounds the board builds the core with (BOARD_CFLAGS's -D), for the x86 build too
MCU_DEFS := $(filter -D%,$(BOARD_CFLAGS))
X86_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

all: $(FWB)/core_run.elf $(FWB)/core_run_x86

$(FWB)/run/%.o: $(RUN)/%.c $(RUN)/core_run_plat.h
	@mkdir -p $(@D)
	$(FW_SAY) "  CC      $<"
	$(Q)$(BOARD_CC) $(FW_WARN) $(BOARD_CFLAGS) -ffreestanding -Icommon/include -c $< -o $@
# newlib's libc for memcpy, memset, memmove, strlen, strchr, strcmp only (no start files, no syscalls)
$(FWB)/core_run.elf: $(FWB)/run/core_run.o $(FWB)/run/mps2_an500.o $(FWB)/libballcal_core.a $(RUN)/mps2_an500.ld
	$(FW_SAY) "  LINK    $@"
	$(Q)$(BOARD_CC) -mcpu=cortex-m7 -mthumb -nostartfiles -Wl,--gc-sections -T $(RUN)/mps2_an500.ld -o $@ \
	    $(filter %.o %.a,$^) -lc -lgcc

X86_OBJ := $(patsubst common/src/%.c,$(FWB)/x86/%.o,$(wildcard common/src/*.c)) \
           $(FWB)/x86/core_run.o $(FWB)/x86/host.o
$(FWB)/x86/%.o: common/src/%.c
	@mkdir -p $(@D)
	$(Q)gcc $(FW_WARN) -O2 -g1 $(X86_SAN) $(MCU_DEFS) -ffreestanding -MMD -MP -Icommon/include -c $< -o $@
$(FWB)/x86/%.o: $(RUN)/%.c $(RUN)/core_run_plat.h
	@mkdir -p $(@D)
	$(Q)gcc $(FW_WARN) -O2 -g1 $(X86_SAN) $(MCU_DEFS) -D_POSIX_C_SOURCE=200809L -Icommon/include -c $< -o $@
$(FWB)/core_run_x86: $(X86_OBJ)
	$(Q)gcc $(X86_SAN) -o $@ $^

-include $(wildcard $(FWB)/x86/*.d)
.PHONY: all
