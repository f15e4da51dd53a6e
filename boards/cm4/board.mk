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
BOARD_CFLAGS  := -O2 -g -mcpu=cortex-a72
BOARD_HOSTED  := 1
BOARD_PIN_TRIGGER_IN  := GPIO17
BOARD_PIN_STROBE_OUT  := GPIO27
BOARD_GPIOCHIP        := gpiochip0
BOARD_LINE_TRIGGER_IN := 17
BOARD_LINE_STROBE_OUT := 27
BOARD_VIDEO_DEV       := /dev/video0
BOARD_FFS_DIR         := /dev/ffs-ballcal
BOARD_MTD_DEV         := /dev/mtd0
