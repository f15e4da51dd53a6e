# The aarch64 board (boards/cm4): cross-build the firmware and run the core's,
# the firmware's and the board drivers' unit tests under qemu-aarch64 user
# mode, against Debian's arm64 multiarch libraries (cmocka, libgpiod, cJSON).
# Invoked by `make cross` and `make test`.
# The toolchain, flags, libraries and pin defaults are the board's: boards/cm4/board.mk.
# The sim board's drivers (sim_DRIVERS: the firmware's suites run on them) and then the CM4's settings and
# sources (BOARD_DRIVERS, BOARD_MAIN), both from their board.mk.
include boards/sim/board.mk
include boards/cm4/board.mk
XCC    := $(BOARD_CC)
# libgpiod's API: 2.x where the arm64 system has it (pkg-config), else 1.6 (Debian 12 ships 1.6.3).
# `make cross GPIOD_V2=1` forces the v2 backend (boards/cm4/cm4_gpio.c); its tests are then the ones
# that do not use the v1 fakes.
GPIOD_V2 ?= $(shell PKG_CONFIG_LIBDIR=/usr/lib/aarch64-linux-gnu/pkgconfig pkg-config --atleast-version=2 libgpiod 2>/dev/null && echo 1)
GPIOD_DEF := $(if $(filter 1,$(GPIOD_V2)),-DBC_GPIOD_V2)
XB     := build/cm4
XWARN  := -std=c99 -Wall -Wextra -Wpedantic -Werror -Wconversion -Wshadow -Wstrict-prototypes
XFLAGS := $(BOARD_CFLAGS) -MMD -MP
XINC   := -Icommon/include -Isim -Ifirmware $(BOARD_INC) $(sim_INC) -Itests
# -L /: the arm64 multiarch libc (libc6:arm64); the cross toolchain's own copy under
# /usr/aarch64-linux-gnu hangs in pthread_create under qemu-user 7.2.
QEMU   := qemu-aarch64 -L /

CORE := $(patsubst common/src/%.c,$(XB)/core/%.o,$(wildcard common/src/*.c))
FW   := $(patsubst firmware/%.c,$(XB)/fw/%.o,$(wildcard firmware/*.c))
CM4  := $(patsubst boards/cm4/%.c,$(XB)/cm4/%.o,$(BOARD_DRIVERS))
MAIN := $(patsubst boards/cm4/%.c,$(XB)/cm4/%.o,$(BOARD_MAIN))
SIM  := $(patsubst boards/sim/%.c,$(XB)/sim/%.o,$(sim_DRIVERS)) $(patsubst sim/%.c,$(XB)/simlib/%.o,$(wildcard sim/*.c))
XTESTS := test_qmath test_fit test_link test_store test_fw test_hal test_cm4

all: $(XB)/ballcal-fw $(addprefix $(XB)/,$(XTESTS))

# make lint's check of the board's sources, with the board's settings defined as its build defines them
lint:
	cppcheck --quiet --error-exitcode=1 --std=c99 --enable=warning,performance,portability \
	    --inline-suppr --suppress=missingIncludeSystem -Icommon/include -Ifirmware -Iboards/cm4 -D_GNU_SOURCE \
	    $(BOARD_DEFS) boards/cm4

$(XB)/core/%.o: common/src/%.c
	@mkdir -p $(@D)
	$(XCC) $(XWARN) $(XFLAGS) -ffreestanding $(XINC) -c $< -o $@
$(XB)/fw/%.o: firmware/%.c
	@mkdir -p $(@D)
	$(XCC) $(XWARN) $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/cm4/%.o: boards/cm4/%.c
	@mkdir -p $(@D)
	$(XCC) $(XWARN) $(XFLAGS) -D_GNU_SOURCE $(BOARD_DEFS) $(GPIOD_DEF) $(XINC) -c $< -o $@
$(XB)/sim/%.o: boards/sim/%.c
	@mkdir -p $(@D)
	$(XCC) $(XWARN) $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/simlib/%.o: sim/%.c
	@mkdir -p $(@D)
	$(XCC) $(XWARN) $(XFLAGS) -Isim -c $< -o $@
$(XB)/t/%.o: tests/core/%.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/t/%.o: tests/firmware/%.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) -D_POSIX_C_SOURCE=200809L $(XINC) -c $< -o $@
$(XB)/t/test_cm4.o: tests/cm4/test_cm4.c
	@mkdir -p $(@D)
	$(XCC) -std=c99 -Wall -Wextra -Wpedantic -Werror $(XFLAGS) -D_GNU_SOURCE $(GPIOD_DEF) $(XINC) -c $< -o $@

$(XB)/ballcal-fw: $(MAIN) $(CM4) $(FW) $(CORE)
	$(XCC) -o $@ $^ $(BOARD_LIBS)
	@echo "  cross   $@ ($$($(BOARD_SIZE) $@ | awk 'NR==2 {print $$1}') B text)"
$(XB)/test_%: $(XB)/t/test_%.o $(CM4) $(FW) $(SIM) $(CORE)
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
-include $(wildcard $(XB)/*/*.d)
