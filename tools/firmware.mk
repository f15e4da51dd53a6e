# One build path for every board (issue 37): the core, the firmware and the board's own sources, compiled by
# the board's compiler with its flags into build/$(BOARD)/, from what its boards/$(BOARD)/board.mk says:
#   BOARD_CC, BOARD_AR, BOARD_CFLAGS   the compiler, the archiver and the flags for everything below
#   BOARD_PIC                          added for the core and the renderer (the sim's: they go into the host's
#                                      shared library and the Python module too)
#   BOARD_SRC_DEFS, BOARD_DEFS         the board's sources' feature macros, and its settings as macros
#                                      (the firmware's --help defaults)
#   BOARD_INC                          its include directory
#   BOARD_DRIVERS, BOARD_MAIN          its HAL drivers and its main (options, board assembly, service loop);
#                                      no main: the core library alone (an MCU without firmware yet)
#   BOARD_RENDER                       renderer sources its sensor draws with (the sim's), from sim/
#   BOARD_LDFLAGS, BOARD_LIBS          the firmware's link
# Targets: $(FWB)/libballcal_core.a always, and $(BOARD_FW_BIN) (default $(FWB)/ballcal-fw) with a main.
# Included by the Makefile (make BOARD=sim | cm4 | cortex-m7) and by tools/cross.mk (the CM4's suites under
# qemu, which link these objects). Set BOARD and include its board.mk first; FW_DEPS, when set, is an
# order-only prerequisite of every object (the Makefile's `deps`: the packages before the first compile).
FWB       := build/$(BOARD)
FW_WARN   := -std=c99 -Wall -Wextra -Wpedantic -Werror -Wconversion -Wshadow -Wstrict-prototypes
FW_INCS   := -Icommon/include -Isim -Ifirmware $(BOARD_INC)
Q         ?= @
# what each step says ("  CC      file"); tools/cross.mk, run inside make test, keeps quiet
FW_SAY    ?= @echo

BOARD_CORE_OBJ   := $(patsubst common/src/%.c,$(FWB)/core/%.o,$(wildcard common/src/*.c))
BOARD_RENDER_OBJ := $(patsubst sim/%.c,$(FWB)/simlib/%.o,$(BOARD_RENDER))
BOARD_FW_OBJ     := $(if $(BOARD_MAIN),$(patsubst firmware/%.c,$(FWB)/fw/%.o,$(wildcard firmware/*.c)))
BOARD_DRV_OBJ    := $(patsubst boards/$(BOARD)/%.c,$(FWB)/board/%.o,$(BOARD_DRIVERS))
BOARD_MAIN_OBJ   := $(patsubst boards/$(BOARD)/%.c,$(FWB)/board/%.o,$(BOARD_MAIN))
BOARD_FW_BIN     ?= $(FWB)/ballcal-fw

$(FWB)/core/%.o: common/src/%.c | $(FW_DEPS)
	@mkdir -p $(@D)
	$(FW_SAY) "  CC      $<"
	$(Q)$(BOARD_CC) $(FW_WARN) $(BOARD_CFLAGS) $(BOARD_PIC) -ffreestanding -MMD -MP -Icommon/include -c $< -o $@
$(FWB)/simlib/%.o: sim/%.c | $(FW_DEPS)
	@mkdir -p $(@D)
	$(FW_SAY) "  CC      $<"
	$(Q)$(BOARD_CC) $(FW_WARN) $(BOARD_CFLAGS) $(BOARD_PIC) -MMD -MP -Isim -c $< -o $@
$(FWB)/fw/%.o: firmware/%.c | $(FW_DEPS)
	@mkdir -p $(@D)
	$(FW_SAY) "  CC      $<"
	$(Q)$(BOARD_CC) $(FW_WARN) $(BOARD_CFLAGS) -D_POSIX_C_SOURCE=200809L -MMD -MP $(FW_INCS) -c $< -o $@
$(FWB)/board/%.o: boards/$(BOARD)/%.c | $(FW_DEPS)
	@mkdir -p $(@D)
	$(FW_SAY) "  CC      $<"
	$(Q)$(BOARD_CC) $(FW_WARN) $(BOARD_CFLAGS) $(BOARD_SRC_DEFS) $(BOARD_DEFS) -MMD -MP $(FW_INCS) -c $< -o $@

$(FWB)/libballcal_core.a: $(BOARD_CORE_OBJ)
	$(FW_SAY) "  AR      $@"
	$(Q)rm -f $@ && $(BOARD_AR) rcs $@ $^

$(BOARD_FW_BIN): $(BOARD_MAIN_OBJ) $(BOARD_DRV_OBJ) $(BOARD_FW_OBJ) $(BOARD_RENDER_OBJ) $(FWB)/libballcal_core.a
	@mkdir -p $(@D)
	$(FW_SAY) "  LINK    $@"
	$(Q)$(BOARD_CC) $(BOARD_LDFLAGS) -o $@ $^ $(BOARD_LIBS)
	$(FW_SAY) "  size    $@: $$($(BOARD_SIZE) $@ | awk 'NR==2 {print $$1}') B text"

-include $(wildcard $(FWB)/*/*.d)
