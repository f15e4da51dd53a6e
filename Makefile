# ballcal — top-level build. `make help` lists the targets.
#
# Out-of-tree: objects in build/<board>/, user binaries in build/bin/.
# BOARD selects boards/<board>/board.mk (default: sim).

BOARD ?= sim
V ?= 0
# Parallel by default (both cores here); `make -jN` overrides. `deps` is an
# order-only prerequisite of every build directory, so packages are in place
# before the first compile starts.
ifeq ($(filter -j%,$(MAKEFLAGS)),)
MAKEFLAGS += -j$(shell nproc 2>/dev/null || echo 2)
endif
ifeq ($(V),1)
Q :=
else
Q := @
endif

# The sim board's sources are read whatever BOARD is (every suite runs on the sim board), then BOARD's own
# settings on top.
include boards/sim/board.mk
ifneq ($(BOARD),sim)
include boards/$(BOARD)/board.mk
endif

BUILD    := build/$(BOARD)
BIN      := build/bin
TBUILD   := build/test
CC_HOST  := gcc
CXX      := g++

WARN_C   := -std=c99 -Wall -Wextra -Wpedantic -Werror -Wconversion -Wshadow -Wstrict-prototypes
WARN_CXX := -std=c++17 -Wall -Wextra -Wpedantic -Werror -Wshadow -Wno-deprecated-enum-enum-conversion
SAN      := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
# The host's C++ under test keeps every ASan and UBSan check but use-after-scope:
# Ceres's Jets and Eigen's fixed-size temporaries are poisoned and unpoisoned at
# every operator, which doubled the photometric and camera suites' run time
# (343 s -> 175 s). The C core and firmware keep the full set.
SAN_CXX  := -fno-sanitize-address-use-after-scope
# Line tables only: the sanitizers' reports name file and line, and the suites
# compile in three quarters of the time that full debug information takes.
TDBG     := -g1
# Include paths by layer, so that every arrow points down: the core sees only
# itself; the renderer library (sim/) only itself; the firmware and a board
# the core, the renderer and their own headers; the host the core, the
# renderer and its own tree (host/, included as "domain/file.h"). Tests see
# everything. tools/check_layers.sh (run by make test) checks the includes.
CORE_INC := -Icommon/include
SIM_INC  := -Isim
FW_INC   := -Icommon/include -Isim -Ifirmware $(sim_INC)
HOST_INC := -Icommon/include -Isim -Ihost
TEST_INC := -Icommon/include -Isim -Ifirmware -Iboards/sim -Ihost -Itests

CORE_SRC := $(wildcard common/src/*.c)
SIML_SRC := $(wildcard sim/*.c)
SIMB_SRC := $(sim_DRIVERS)
FW_SRC   := $(wildcard firmware/*.c) $(sim_MAIN)
HOST_SRC := $(filter-out host/python/%,$(wildcard host/*/*.cpp))
HOST_PKGS := opencv4 libpng eigen3 libusb-1.0 aravis-0.8
# OpenCV's image codecs are dlopen()ed at first use (host/common/cv_codecs.cpp: they bring 120 libraries and
# 0.1 s to every start), by the SONAME of the library pkg-config names
IMGCODECS_SONAME = $(shell objdump -p $$(pkg-config --variable=libdir opencv4)/libopencv_imgcodecs.so 2>/dev/null | \
                       awk '/SONAME/ {print $$2}')
HOST_CFLAGS = $(patsubst -I%,-isystem %,$(shell pkg-config --cflags $(HOST_PKGS))) \
              $(if $(IMGCODECS_SONAME),-DBALLCAL_IMGCODECS_SONAME='"$(IMGCODECS_SONAME)"')
# --as-needed: only the libraries a binary uses are loaded (opencv4 lists every module: highgui, videoio and
# their GUI and codec stacks, 383 libraries, 0.6 s of every sanitized process start)
HOST_LIBS   = -Wl,--as-needed $(shell pkg-config --libs $(HOST_PKGS)) -lceres -lglog -lcjson -lm

CORE_TESTS := $(patsubst tests/core/%.c,%,$(wildcard tests/core/test_*.c)) \
              $(patsubst tests/firmware/%.c,%,$(wildcard tests/firmware/test_*.c))
HOST_TESTS := $(patsubst tests/host/%.cpp,%,$(wildcard tests/host/test_*.cpp))

.DEFAULT_GOAL := all

## help: list the targets
help:
	@grep -hE '^## [a-z-]+: ' $(MAKEFILE_LIST) | sed -e 's/^## //' | \
	    awk '{ i = index($$0, ": "); printf "  %-13s %s\n", substr($$0, 1, i - 1), substr($$0, i + 2) }'

## deps: install the Debian packages the build and tests need (only missing ones)
deps:
	$(Q)sh tools/deps.sh

## all: host tool build/bin/ballcal, the sim firmware build/bin/ballcal-fw and the Python module build/sim/python/ballcal*.so (BOARD=cm4: build/cm4/ballcal-fw; BOARD=cortex-m7: the core library build/cortex-m7/libballcal_core.a and its size and stack report)
ifeq ($(BOARD),sim)
BOARD_FW_BIN := $(BIN)/ballcal-fw
all: deps $(BIN)/ballcal $(BIN)/ballcal-fw
else ifneq ($(BOARD_MAIN),)
all: deps $(BUILD)/ballcal-fw
else
all: deps $(BUILD)/libballcal_core.a
	$(Q)sh tools/core_mcu_report.sh $(BUILD)
endif

# ---- a board's objects: one set of rules for every board -----------------
# The core, the firmware and the board's sources (its drivers, its main, the sim's renderer), compiled by
# the board's compiler with its flags (boards/$(BOARD)/board.mk) into build/$(BOARD)/: tools/firmware.mk,
# which tools/cross.mk includes too. The host tool and the test suites are compiled by this machine's.
FW_DEPS := deps
include tools/firmware.mk

$(BUILD)/host/%.o: host/%.cpp | deps
	@echo "  CXX     $<"
	@mkdir -p $(@D)
	$(Q)$(CXX) $(WARN_CXX) -O2 -g -fPIC -MMD -MP $(HOST_INC) $(HOST_CFLAGS) -c $< -o $@

CORE_OBJ := $(BOARD_CORE_OBJ)
SIML_OBJ := $(BOARD_RENDER_OBJ)
HOST_OBJ := $(patsubst host/%.cpp,$(BUILD)/host/%.o,$(HOST_SRC))

$(BIN)/ballcal: $(HOST_OBJ) $(SIML_OBJ) $(BUILD)/libballcal_core.a | $(BIN)
	@echo "  LINK    $@"
	$(Q)$(CXX) -o $@ $^ $(HOST_LIBS)

# libballcal: the core, the renderer and the host engine (not the command line), with the C API of
# host/api/ballcal.h; and the Python module over the same objects (all compiled -fPIC for it).
LIB_OBJ := $(filter-out $(BUILD)/host/cli/%,$(HOST_OBJ)) $(SIML_OBJ) $(CORE_OBJ)
# Debian's interpreter (its NumPy and pytest are the packages deps.sh installs), whatever python3 is on PATH
PYTHON  := /usr/bin/python3
PY_EXT  := $(shell $(PYTHON)-config --extension-suffix 2>/dev/null || echo .so)
ifeq ($(BOARD),sim)
all: $(BUILD)/python/ballcal$(PY_EXT)
endif
PY_INC   = $(patsubst -I%,-isystem %,$(shell $(PYTHON)-config --includes))
$(BUILD)/libballcal.a: $(LIB_OBJ)
	@echo "  AR      $@"
	$(Q)rm -f $@ && ar rcs $@ $^
$(BUILD)/python/ballcal$(PY_EXT): host/python/ballcal_py.cpp host/python/py_convert.h $(LIB_OBJ) | deps
	@echo "  PYEXT   $@"
	@mkdir -p $(@D)
	$(Q)$(CXX) $(WARN_CXX) -O2 -g -fPIC -fvisibility=hidden -shared $(HOST_INC) $(HOST_CFLAGS) $(PY_INC) \
	    host/python/ballcal_py.cpp $(LIB_OBJ) -o $@ $(HOST_LIBS)

# ---- tests (ASan + UBSan, warnings as errors) -------------------------------
TCORE_OBJ := $(patsubst common/src/%.c,$(TBUILD)/core/%.o,$(CORE_SRC))
TSIML_OBJ := $(patsubst sim/%.c,$(TBUILD)/simlib/%.o,$(SIML_SRC))
TSIM_OBJ  := $(patsubst boards/sim/%.c,$(TBUILD)/sim/%.o,$(SIMB_SRC)) $(TSIML_OBJ)
TFW_OBJ   := $(patsubst firmware/%.c,$(TBUILD)/fw/%.o,$(wildcard firmware/*.c))
# The sanitized tree compiles each domain as one unit (a file that includes its .cpp files): a domain's files
# parse the same headers and instantiate the same Eigen, Ceres, nlohmann-json and CLI11 templates, which
# file by file were compiled again in each (camcal 130 s of compile as six units, 88 s as one; the command
# line 130 s as twelve, CLI11 8-10 s of each of its five option files). The wand calibration's four files
# are a unit of their own and linalg.cpp stays alone (69 s), so that the two cores share the longest
# units. So a domain's files share one scope here: two helpers of one name in two of its files' anonymous
# namespaces do not compile (that is how the sphere engine's second median came to light). The product
# (build/sim) compiles file by file, as before; the suites link the domains, the command line (host/cli)
# only goes into the tool.
WAND_SRC   := $(filter host/camcal/wand_%.cpp,$(HOST_SRC))
UNITS      := camcal wand sphere studies common linescan board cli
UNIT_camcal   := $(filter-out $(WAND_SRC),$(filter host/camcal/%,$(HOST_SRC)))
UNIT_wand     := $(WAND_SRC)
UNIT_common   := $(filter-out host/common/linalg.cpp,$(filter host/common/%,$(HOST_SRC)))
$(foreach u,sphere studies linescan board cli,$(eval UNIT_$(u) := $(filter host/$(u)/%,$(HOST_SRC))))
UNIT_SRC   := $(foreach u,$(UNITS),$(UNIT_$(u)))
THOST_OBJ  := $(patsubst host/%.cpp,$(TBUILD)/host/%.o,$(filter-out $(UNIT_SRC),$(HOST_SRC))) \
              $(patsubst %,$(TBUILD)/unity/%.o,$(filter-out cli,$(UNITS))) $(TBUILD)/th/json_instance.o
# nlohmann::json's members compiled once for the tree (tests/json_extern.h, force-included into every C++
# file of it) instead of in each of its 40 files: 1-5 s off each, 28 s for the one instance.
TJSON      := -include tests/json_extern.h
TCLI_OBJ   := $(TBUILD)/unity/cli.o
$(TBUILD)/unity/%.cpp: Makefile | $(TBUILD)/unity
	$(Q)printf '#include "%s"\n' $(patsubst host/%,%,$(UNIT_$*)) > $@
$(TBUILD)/unity/%.o: $(TBUILD)/unity/%.cpp | deps
	$(Q)$(CXX) $(WARN_CXX) $(HOST_TOPT) $(TDBG) $(HOST_TSAN) -fPIC -MMD -MP $(HOST_INC) $(HOST_CFLAGS) $(TJSON) -c $< -o $@
$(TBUILD)/unity/cli.o: HOST_TOPT = -O0

$(TBUILD)/core/%.o: common/src/%.c | $(TBUILD)/core
	$(Q)$(CC_HOST) $(WARN_C) -O1 $(TDBG) $(SAN) -fPIC -ffreestanding -MMD -MP $(CORE_INC) -c $< -o $@
$(TBUILD)/simlib/%.o: sim/%.c | $(TBUILD)/simlib
	$(Q)$(CC_HOST) $(WARN_C) -O1 $(TDBG) $(SAN) -fPIC -MMD -MP $(SIM_INC) -c $< -o $@
$(TBUILD)/sim/%.o: boards/sim/%.c | $(TBUILD)/sim
	$(Q)$(CC_HOST) $(WARN_C) -O1 $(TDBG) $(SAN) -D_POSIX_C_SOURCE=200809L -MMD -MP $(FW_INC) -c $< -o $@
$(TBUILD)/fw/%.o: firmware/%.c | $(TBUILD)/fw
	$(Q)$(CC_HOST) $(WARN_C) -O1 $(TDBG) $(SAN) -D_POSIX_C_SOURCE=200809L -MMD -MP $(FW_INC) -c $< -o $@
# The command line (host/cli) is built at -O0 for its compile time (make test's budget): its option files are
# CLI11's templates, its bodies read options, call the domains and print. (Every file keeps the sanitizers:
# Eigen allocates by its own aligned scheme where ASan is on, and a file without them frees what another
# allocated.)
HOST_TOPT = -O1
HOST_TSAN = $(SAN) $(SAN_CXX)
$(TBUILD)/host/%.o: host/%.cpp | deps
	@mkdir -p $(@D)
	$(Q)$(CXX) $(WARN_CXX) $(HOST_TOPT) $(TDBG) $(HOST_TSAN) -fPIC -MMD -MP $(HOST_INC) $(HOST_CFLAGS) $(TJSON) -c $< -o $@
$(TBUILD)/th/json_instance.o: tests/json_instance.cpp | $(TBUILD)/th
	$(Q)$(CXX) $(WARN_CXX) -O1 $(TDBG) $(HOST_TSAN) -fPIC -MMD -MP -c $< -o $@
$(TBUILD)/t/%.o: tests/core/%.c | $(TBUILD)/t
	$(Q)$(CC_HOST) -std=c99 -Wall -Wextra -Wpedantic -Werror -O1 $(TDBG) $(SAN) -D_POSIX_C_SOURCE=200809L -MMD -MP $(TEST_INC) -c $< -o $@
$(TBUILD)/t/%.o: tests/firmware/%.c | $(TBUILD)/t
	$(Q)$(CC_HOST) -std=c99 -Wall -Wextra -Wpedantic -Werror -O1 $(TDBG) $(SAN) -D_POSIX_C_SOURCE=200809L -MMD -MP $(TEST_INC) -c $< -o $@
UMOCK_CFLAGS = $(patsubst -I%,-isystem %,$(shell pkg-config --cflags umockdev-1.0))
UMOCK_LIBS   = $(shell pkg-config --libs umockdev-1.0)
# The suites' own C++ and the C++ fuzz harnesses at -O0: they drive the product's code (compiled at -O1
# above) and do little work themselves, and -O0 compiles them in 0.6 of the time (19 -> 12 s a file).
TEST_CXX_OPT := -O0
$(TBUILD)/th/%.o: tests/host/%.cpp | $(TBUILD)/th
	$(Q)$(CXX) $(WARN_CXX) $(TEST_CXX_OPT) $(TDBG) $(SAN) -MMD -MP $(TEST_INC) $(HOST_CFLAGS) $(UMOCK_CFLAGS) $(TJSON) -c $< -o $@

$(TBUILD)/%: $(TBUILD)/t/%.o $(TCORE_OBJ) $(TSIM_OBJ) $(TFW_OBJ)
	@echo "  LINK    $@"
	$(Q)$(CC_HOST) $(SAN) -o $@ $^ -lcmocka -lcjson -lm

# The host's domains, the core and the renderer as one shared library that the suites, the tool and the
# C++ replays link: linked once (3 s), where each of 21 executables linking the 90 MB of objects took 2.5 s.
TSIMB_OBJ := $(patsubst boards/sim/%.c,$(TBUILD)/sim/%.o,$(SIMB_SRC))
THOST_SO  := $(TBUILD)/libballcal_host.so
TSO_LINK  := -L$(TBUILD) -lballcal_host -Wl,-rpath,$(CURDIR)/$(TBUILD)
$(THOST_SO): $(THOST_OBJ) $(TCORE_OBJ) $(TSIML_OBJ)
	@echo "  LINK    $@"
	$(Q)$(CXX) $(SAN) -shared -o $@ $^ $(HOST_LIBS)

$(TBUILD)/host_%: $(TBUILD)/th/%.o $(TSIMB_OBJ) $(TFW_OBJ) $(THOST_SO)
	@echo "  LINK    $@"
	$(Q)$(CXX) $(SAN) -o $@ $(filter %.o,$^) $(TSO_LINK) -lcmocka $(HOST_LIBS) $(UMOCK_LIBS)

# The tool and the sim-board firmware as the CLI and board tests run them: the
# same objects as the suites, under the same sanitizers (and no second compile).
$(TBUILD)/ballcal: $(TCLI_OBJ) $(THOST_SO)
	@echo "  LINK    $@"
	$(Q)$(CXX) $(SAN) -o $@ $(filter %.o,$^) $(TSO_LINK) $(HOST_LIBS)
$(TBUILD)/ballcal-fw: $(TFW_OBJ) $(patsubst boards/sim/%.c,$(TBUILD)/sim/%.o,$(sim_MAIN)) $(TSIM_OBJ) $(TCORE_OBJ)
	@echo "  LINK    $@"
	$(Q)$(CC_HOST) $(SAN) -o $@ $^ -lcjson -lm

# The library and the Python module as make test installs them: the suites' sanitized objects.
$(TBUILD)/libballcal.a: $(THOST_OBJ) $(TSIML_OBJ) $(TCORE_OBJ)
	$(Q)rm -f $@ && ar rcs $@ $^
$(TBUILD)/python/ballcal$(PY_EXT): host/python/ballcal_py.cpp host/python/py_convert.h $(THOST_OBJ) $(TSIML_OBJ) $(TCORE_OBJ) | deps
	@echo "  PYEXT   $@"
	@mkdir -p $(@D)
	$(Q)$(CXX) $(WARN_CXX) $(TEST_CXX_OPT) $(TDBG) $(SAN) -fPIC -fvisibility=hidden -shared $(HOST_INC) $(HOST_CFLAGS) \
	    $(TJSON) $(PY_INC) host/python/ballcal_py.cpp $(THOST_OBJ) $(TSIML_OBJ) $(TCORE_OBJ) -o $@ $(HOST_LIBS)
$(TBUILD)/prefix/.installed: $(TBUILD)/libballcal.a $(TBUILD)/python/ballcal$(PY_EXT) tools/install.sh \
    host/api/ballcal.h $(wildcard common/include/ballcal/*.h)
	$(Q)rm -rf $(TBUILD)/prefix && sh tools/install.sh $(CURDIR)/$(TBUILD)/prefix $(TBUILD)/libballcal.a \
	    $(TBUILD)/python/ballcal$(PY_EXT) > /dev/null && touch $@

# Fuzz corpora and saved crash inputs, replayed under ASan/UBSan (make fuzz adds to them).
$(TBUILD)/t/replay_%.o: tests/fuzz/replay_main.c | $(TBUILD)/t
	$(Q)$(CC_HOST) -std=c99 -Wall -Wextra -Werror -O1 $(TDBG) $(SAN) -D_DEFAULT_SOURCE \
	    '-DREPLAY_DIRS="tests/fuzz/corpus/$*","tests/fuzz/regress/$*"' -c $< -o $@
$(TBUILD)/t/fuzz_%.o: tests/fuzz/fuzz_%.c | $(TBUILD)/t
	$(Q)$(CC_HOST) -std=c99 -Wall -Wextra -Wpedantic -Werror -O1 $(TDBG) $(SAN) -D_POSIX_C_SOURCE=200809L -MMD -MP $(TEST_INC) -c $< -o $@
$(TBUILD)/th/fuzz_%.o: tests/fuzz/fuzz_%.cpp | $(TBUILD)/th
	$(Q)$(CXX) $(WARN_CXX) $(TEST_CXX_OPT) $(TDBG) $(SAN) -MMD -MP $(TEST_INC) $(HOST_CFLAGS) $(TJSON) -c $< -o $@
REPLAY_C := core link pblock fw scene
$(addprefix $(TBUILD)/replay_,$(REPLAY_C)): $(TBUILD)/replay_%: $(TBUILD)/t/replay_%.o $(TBUILD)/t/fuzz_%.o $(TCORE_OBJ) \
    $(TSIM_OBJ) $(TFW_OBJ)
	$(Q)$(CC_HOST) $(SAN) -o $@ $^ -lcjson -lm
REPLAY_CXX := pgm params pairs camera pattern frames lsmodel rig wand
$(addprefix $(TBUILD)/replay_,$(REPLAY_CXX)): $(TBUILD)/replay_%: $(TBUILD)/t/replay_%.o $(TBUILD)/th/fuzz_%.o \
    $(TSIMB_OBJ) $(THOST_SO)
	$(Q)$(CXX) $(SAN) -o $@ $(filter %.o,$^) $(TSO_LINK) $(HOST_LIBS)

# The longest suites first, so that tools/run_tests.sh keeps every core busy to the end.
TEST_SLOW := host_test_camcal host_test_cli host_test_wand host_test_board host_test_linescan host_test_calib_inputs \
             host_test_files host_test_correction test_detect host_test_photometric
TEST_BINS := $(addprefix $(TBUILD)/,$(TEST_SLOW)) \
             $(filter-out $(addprefix $(TBUILD)/,$(TEST_SLOW)),$(addprefix $(TBUILD)/,$(CORE_TESTS)) \
                 $(addprefix $(TBUILD)/host_,$(HOST_TESTS)) $(addprefix $(TBUILD)/replay_,$(REPLAY_C) $(REPLAY_CXX)))

## test: build every test under ASan+UBSan and run them; ends with "N passed, N failed"
test: deps $(TEST_BINS) $(TBUILD)/ballcal $(TBUILD)/ballcal-fw $(TBUILD)/prefix/.installed $(BIN)/pov_stress
	$(Q)sh tools/check_layers.sh
	$(Q)sh tools/run_tests.sh tools/cross_check.sh tools/core_mcu_check.sh tools/doc_commands.sh tools/json_outputs.sh tools/chains.sh $(TEST_BINS) \
	    tests/cm4/test_gadget.sh tests/api/test_library.sh tests/python/run_pytest.sh

## install: libballcal (lib/libballcal.a, include/ballcal/, lib/pkgconfig/ballcal.pc), the Python module (lib/python3/dist-packages) and bin/ballcal under PREFIX (default /usr/local; DESTDIR honoured)
PREFIX ?= /usr/local
install: all $(BUILD)/libballcal.a $(BUILD)/python/ballcal$(PY_EXT)
	$(Q)sh tools/install.sh "$(DESTDIR)$(PREFIX)" $(BUILD)/libballcal.a $(BUILD)/python/ballcal$(PY_EXT) $(BIN)/ballcal

## python: the Python module build/sim/python/ballcal*.so (PYTHONPATH=build/sim/python python3 -c 'import ballcal')
python: deps $(BUILD)/python/ballcal$(PY_EXT)

## cross: cross-build the CM4 board firmware (aarch64) and run its unit tests under qemu-aarch64
cross: deps
	$(Q)$(MAKE) --no-print-directory -f tools/cross.mk check

## run: the main job on the sim board (render, measure, report accuracy)
run: all
	$(Q)sh tools/run_demo.sh

## povray-check: ballcal on 9 new POV-Ray sphere scenes, 14 bench cases, 4 line-scan sets and a wand session against their truth (installs povray; ~40 min; POVRAY_ONLY=wand for one section)
povray-check: all $(BIN)/pov_spheres $(BIN)/pov_linescan
	$(Q)sh tools/deps.sh povray
	$(Q)sh tools/povray_check.sh

## stress: the randomized POV-Ray bench (issue 35): 200 seeded scenes rendered once into build/stress/ and scored with sphere detect (core, host) and OpenCV; report build/stress/report.md (STRESS_N=20 for a quick run; ~40 min)
stress: $(BIN)/ballcal $(BIN)/pov_stress
	$(Q)sh tools/deps.sh povray
	$(Q)python3 tools/stress.py

# make bench's OpenCV loop outside ballcal's process (its mallopt does not apply)
$(BIN)/cv_loop: tools/bench/cv_loop.cpp | deps $(BIN)
	@echo "  CXX     $<"
	$(Q)$(CXX) $(WARN_CXX) -O2 $(patsubst -I%,-isystem %,$(shell pkg-config --cflags opencv4)) $< -o $@ \
	    $(shell pkg-config --libs opencv4)

$(BIN)/pov_%: tools/povray/pov_%.cpp tools/povray/pov_render.h | deps $(BIN)
	@echo "  CXX     $<"
	$(Q)$(CXX) $(WARN_CXX) -O2 $(patsubst -I%,-isystem %,$(shell pkg-config --cflags opencv4)) $< -o $@ \
	    $(shell pkg-config --libs opencv4)

## doc-studies: the docs' long study blocks (```sh study: ...), which regenerate their figures, run as written with the -O2 build
doc-studies: all
	$(Q)DOC_STUDIES=1 DOC_BIN=$(BIN) sh tools/doc_commands.sh

## bench: speed and accuracy of the core against OpenCV on the same frames
bench: all $(BUILD)/python/ballcal$(PY_EXT) $(BIN)/cv_loop
	$(Q)$(MAKE) --no-print-directory -f tools/mcu.mk all
	$(Q)sh tools/bench.sh

## lint: cppcheck (warning, performance, portability), clang-tidy (analyzer, bugprone) and clang-format, zero findings
LINT_SRC := $(wildcard common/src/*.c common/include/ballcal/*.h firmware/*.c firmware/*.h sim/*.c sim/*.h \
              boards/sim/*.c boards/sim/*.h boards/cm4/*.c boards/cm4/*.h boards/cortex-m7/run/*.c boards/cortex-m7/run/*.h tests/cm4/*.c host/*/*.cpp host/*/*.h tests/*.h tests/core/*.c tests/core/*.h tests/firmware/*.c tests/host/*.cpp tests/host/*.h \
              tests/fuzz/*.c tests/fuzz/*.cpp)
lint: deps
	$(Q)cppcheck --quiet --error-exitcode=1 --std=c99 --enable=warning,performance,portability \
	    --inline-suppr --suppress=missingIncludeSystem -Icommon/include -Isim -Ifirmware -Iboards/sim \
	    common/src sim firmware boards/sim boards/cortex-m7/run
	$(Q)$(MAKE) -s --no-print-directory -f tools/cross.mk lint
	$(Q)mkdir -p build && clang-tidy --quiet $(wildcard common/src/*.c firmware/*.c) -- -std=c99 -Icommon/include \
	    -Ifirmware -D_POSIX_C_SOURCE=200809L > build/clang-tidy.log 2>&1 || { cat build/clang-tidy.log; exit 1; }
	$(Q)clang-format --dry-run --Werror $(LINT_SRC)
	@echo "lint: clean"

## core-mcu: build build/cortex-m7/libballcal_core.a and report size, symbols, stack (make BOARD=cortex-m7); then run the core bare metal on an emulated Cortex-M7 (qemu-system-arm -M mps2-an500) on five POV-Ray frames beside x86: instructions, stack, identical results
MCU_FRAMES := $(foreach s,ring_a rod_end lamp_side,tests/data/povray/$(s)/frame.png:tests/data/povray/$(s)/camera.yaml:tests/data/povray/$(s)/truth.json) \
              tests/data/povray/backlit_blur/frame.png::tests/data/povray/backlit_blur/truth.json \
              tests/data/povray/spheres_a.png:tests/data/povray/spheres_a.camera.yaml:tests/data/povray/spheres_a.truth.json
core-mcu: deps
	$(Q)$(MAKE) --no-print-directory BOARD=cortex-m7 all
	$(Q)$(MAKE) --no-print-directory -f tools/mcu.mk all
	$(Q)sh tools/core_mcu_run.sh build/cortex-m7/frames $(MCU_FRAMES)

## mutate: mutation testing of the core (common/src): MUTANTS (default 100, 0 = all) one-line mutants against the suites that use it; report build/mutate/report.md (needs make test's build; ~25 min)
mutate: test-build
	$(Q)MUTANTS=$(or $(MUTANTS),100) python3 tools/mutate.py

# the suites built, not run (make mutate reuses their objects)
test-build: deps $(TEST_BINS) $(TBUILD)/ballcal $(TBUILD)/ballcal-fw

## fuzz: libFuzzer harnesses, FUZZ_SECONDS each (default 60)
fuzz: deps
	$(Q)sh tools/fuzz.sh $(or $(FUZZ_SECONDS),60)

## fuzz-long: each harness FUZZ_RUNS executions (default 10^7), corpus kept in build/fuzz-long/
fuzz-long: deps
	$(Q)FUZZ_NO_CMP=1 FUZZ_RUNS=$(or $(FUZZ_RUNS),10000000) sh tools/fuzz.sh

## clean: remove build/
clean:
	rm -rf build

# ---- directories (order-only prerequisites) ---------------------------------
DIRS := $(BIN) \
        $(TBUILD)/core $(TBUILD)/simlib $(TBUILD)/sim $(TBUILD)/fw $(TBUILD)/t $(TBUILD)/th $(TBUILD)/unity
$(DIRS): | deps
	$(Q)mkdir -p $@

.PHONY: help deps all test test-build install python cross run bench povray-check stress lint core-mcu mutate fuzz fuzz-long clean
.SECONDARY:

-include $(shell find build -name '*.d' 2>/dev/null)
