# Board: cm4 — Raspberry Pi Compute Module 4 (BCM2711, 4x Cortex-A72, aarch64
# Linux) on a CM4 IO board, as a capture board:
#   sensor   /dev/video0: a global-shutter mono CSI-2 camera on CAM1 through
#            the unicam driver (e.g. OV9281 at 1280x800 Y8/Y10 or a Sony IMX296),
#            V4L2 mmap streaming;
#   trigger  gpiochip0 line 17 (GPIO17, 40-pin header pin 11): stage trigger
#            input, rising edges; line 27 (GPIO27, pin 13): strobe output to
#            the camera's external trigger (the software trigger);
#   link     USB FunctionFS gadget on the CM4's USB-C/OTG port (dwc2), mounted
#            at /dev/ffs-ballcal (tools/cm4-gadget.sh sets up configfs);
#   flash    /dev/mtd0: 64 KiB partition of a SPI NOR (W25Q128 on SPI0), or an
#            eMMC partition (/dev/mmcblk0p5) with --flash-type emmc.
BOARD_DESC    := Raspberry Pi CM4 capture board (aarch64 Linux)
BOARD_CC      := aarch64-linux-gnu-gcc
BOARD_AR      := aarch64-linux-gnu-ar
BOARD_PIC     :=
BOARD_CFLAGS  := -O2 -g -mcpu=cortex-a72
BOARD_SIZE    := aarch64-linux-gnu-size
BOARD_LIBS    := -lgpiod -lpthread
BOARD_HOSTED  := 1
# The board's sources: its drivers (the HAL's ops, unit-tested on fakes by tests/cm4), its main (options,
# board assembly, the service loop) and its include directory.
cm4_DRIVERS   := boards/cm4/cm4_ffs.c boards/cm4/cm4_gpio.c boards/cm4/cm4_mtd.c boards/cm4/cm4_sys.c \
                 boards/cm4/cm4_v4l2.c
cm4_MAIN      := boards/cm4/cm4_main.c
BOARD_DRIVERS := $(cm4_DRIVERS)
BOARD_MAIN    := $(cm4_MAIN)
BOARD_INC     := -Iboards/cm4
BOARD_RENDER  :=
# libgpiod's API: 2.x where the arm64 system has it (pkg-config), else 1.6 (Debian 12 ships 1.6.3).
# `make BOARD=cm4 GPIOD_V2=1` (or `make cross GPIOD_V2=1`) forces the v2 backend (boards/cm4/cm4_gpio.c);
# its tests are then the ones that do not use the v1 fakes.
GPIOD_V2 ?= $(shell PKG_CONFIG_LIBDIR=/usr/lib/aarch64-linux-gnu/pkgconfig pkg-config --atleast-version=2 libgpiod 2>/dev/null && echo 1)
GPIOD_DEF := $(if $(filter 1,$(GPIOD_V2)),-DBC_GPIOD_V2)
BOARD_SRC_DEFS := -D_GNU_SOURCE $(GPIOD_DEF)
BOARD_PIN_TRIGGER_IN  := GPIO17
BOARD_PIN_STROBE_OUT  := GPIO27
BOARD_GPIOCHIP        := gpiochip0
BOARD_LINE_TRIGGER_IN := 17
BOARD_LINE_STROBE_OUT := 27
BOARD_VIDEO_DEV       := /dev/video0
# unicam in media-controller mode (the camera overlays' default): the sensor pad is set through it
BOARD_MEDIA_DEV       := /dev/media0
BOARD_FFS_DIR         := /dev/ffs-ballcal
BOARD_MTD_DEV         := /dev/mtd0
BOARD_WIDTH           := 1280
BOARD_HEIGHT          := 800
BOARD_BITS            := 8
# Pairing frames with triggers (docs/timing.md): the camera is triggered by the stage's line or the
# strobe and unicam stamps a frame at its CSI-2 frame start, after the exposure; so a trigger at e
# takes the first frame stamped in [e + delay, e + delay + window]. The window covers exposures up
# to 100 ms; for a free-running sensor set delay to the stamp jitter and window to a frame period.
BOARD_TRIGGER_DELAY_US := 0
# The strobe pulse (the software trigger; on the Pi Global Shutter camera the exposure is its width +
# 14.26 us) and the input's bounce window.
BOARD_STROBE_US        := 100
BOARD_DEBOUNCE_US      := 2000
BOARD_MATCH_WINDOW_US  := 100000
# The firmware's defaults (`ballcal-fw --help`) come from the settings above, compiled in as macros.
BOARD_DEFS := -DBC_BOARD_GPIOCHIP='"$(BOARD_GPIOCHIP)"' -DBC_BOARD_LINE_TRIGGER_IN=$(BOARD_LINE_TRIGGER_IN) \
              -DBC_BOARD_LINE_STROBE_OUT=$(BOARD_LINE_STROBE_OUT) -DBC_BOARD_VIDEO_DEV='"$(BOARD_VIDEO_DEV)"' \
              -DBC_BOARD_MEDIA_DEV='"$(BOARD_MEDIA_DEV)"' \
              -DBC_BOARD_FFS_DIR='"$(BOARD_FFS_DIR)"' -DBC_BOARD_MTD_DEV='"$(BOARD_MTD_DEV)"' \
              -DBC_BOARD_WIDTH=$(BOARD_WIDTH) -DBC_BOARD_HEIGHT=$(BOARD_HEIGHT) -DBC_BOARD_BITS=$(BOARD_BITS) \
              -DBC_BOARD_TRIGGER_DELAY_US=$(BOARD_TRIGGER_DELAY_US) \
              -DBC_BOARD_STROBE_US=$(BOARD_STROBE_US) -DBC_BOARD_DEBOUNCE_US=$(BOARD_DEBOUNCE_US) -DBC_BOARD_MATCH_WINDOW_US=$(BOARD_MATCH_WINDOW_US) \
              -DBC_BOARD_PIN_TRIGGER_IN='"$(BOARD_PIN_TRIGGER_IN)"' -DBC_BOARD_PIN_STROBE_OUT='"$(BOARD_PIN_STROBE_OUT)"'
