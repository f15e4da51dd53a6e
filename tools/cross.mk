# The aarch64 board (boards/cm4): its firmware, and the core's, the firmware's and the board drivers' unit
# tests cross-built and run under qemu-aarch64 user mode, against Debian's arm64 multiarch libraries (cmocka,
# libgpiod, cJSON). Invoked by `make cross` and `make test`.
# The firmware's objects come from the one build path every board takes (tools/firmware.mk, with the CM4's
# compiler, flags, libraries and pin defaults from boards/cm4/board.mk): `make BOARD=cm4` builds the same
# files. The suites add the sim board's drivers (sim_DRIVERS: the firmware's suites run on them) and the
# renderer, cross-compiled here.
include boards/sim/board.mk
include boards/cm4/board.mk
BOARD := cm4
FW_SAY := @:
include tools/firmware.mk
XB     := $(FWB)
XCC    := $(BOARD_CC)
XFLAGS := $(BOARD_CFLAGS) -MMD -MP
XINC   := $(FW_INCS) $(sim_INC) -Itests
# -L /: the arm64 multiarch libc (libc6:arm64); the cross toolchain's own copy under
# /usr/aarch64-linux-gnu hangs in pthread_create under qemu-user 7.2.
QEMU   := qemu-aarch64 -L /

SIM  := $(patsubst boards/sim/%.c,$(XB)/simdrv/%.o,$(sim_DRIVERS)) $(patsubst sim/%.c,$(XB)/simlib/%.o,$(wildcard sim/*.c))
XTESTS := test_qmath test_fit test_link test_store test_fw test_hal test_cm4

all: $(BOARD_FW_BIN) $(addprefix $(XB)/,$(XTESTS))

# make lint's check of the board's sources, with the board's settings defined as its build defines them
lint:
	cppcheck --quiet --error-exitcode=1 --std=c99 --enable=warning,performance,portability \
	    --inline-suppr --suppress=missingIncludeSystem -Icommon/include -Ifirmware -Iboards/cm4 -D_GNU_SOURCE \
	    $(BOARD_DEFS) boards/cm4

$(XB)/simdrv/%.o: boards/sim/%.c
	@mkdir -p $(@D)
	$(XCC) $(FW_WARN) $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/t/%.o: tests/core/%.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/t/%.o: tests/firmware/%.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/t/test_cm4.o: tests/cm4/test_cm4.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) $(BOARD_SRC_DEFS) $(XINC) -c $< -o $@

$(XB)/test_%: $(XB)/t/test_%.o $(BOARD_DRV_OBJ) $(BOARD_FW_OBJ) $(SIM) $(BOARD_CORE_OBJ)
	$(XCC) -o $@ $^ -lcmocka -lcjson $(BOARD_LIBS) -lm

## run the cross-built tests under qemu-aarch64
check: all
	@for t in $(XTESTS); do \
	    timeout 600 $(QEMU) $(XB)/$$t > $(XB)/$$t.log 2>&1; rc=$$?; \
	    sed -n 's/^\[  \(PASSED\|FAILED\) .*/qemu-aarch64 '"$$t"': &/p' $(XB)/$$t.log; \
	    if [ $$rc -ne 0 ]; then cat $(XB)/$$t.log; exit 1; fi; \
	done
	@# the firmware's command line: --help, and numbers refused by name (exit 2), not read as 0
	@$(QEMU) $(XB)/ballcal-fw --help > /dev/null || { echo "cm4 ballcal-fw --help failed"; exit 1; }
	@for o in "--width abc" "--bits 20" "--trigger-line -1" "--flash-type nand" "--trigger-edge up" "--strobe-active 0" \
	         "--strobe-us 0" "--match-window-us 0" "--debounce-us 2e3" "--strobe-pwm 0-0" "--pwm-hz 15" \
	         "--pwm-hz 20000 --strobe-pwm 0:0"; do \
	    out=$$($(QEMU) $(XB)/ballcal-fw $$o 2>&1); rc=$$?; \
	    if [ $$rc -ne 2 ] || ! echo "$$out" | grep -q -- "$${o%% *}"; then \
	        echo "cm4 ballcal-fw $$o: exit $$rc (expected 2, naming the option): $$out"; exit 1; fi; \
	done
	@echo "qemu-aarch64 ballcal-fw: [  PASSED  ] 13 test(s)."

.PHONY: all check lint

# header dependencies (-MMD), so a changed header rebuilds what includes it
-include $(wildcard $(XB)/t/*.d $(XB)/simdrv/*.d)
