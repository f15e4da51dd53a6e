#!/bin/sh
# Sets up the ballcal USB gadget on a Raspberry Pi CM4 (dwc2 in peripheral
# mode: dtoverlay=dwc2,dr_mode=peripheral in config.txt) through configfs,
# mounts its FunctionFS instance at /dev/ffs-ballcal, starts the firmware
# (which writes the descriptors to ep0) and binds the gadget to the UDC.
# Run as root on the board:  sh cm4-gadget.sh [SERIAL] [ballcal-fw options...]
set -e
SERIAL=${1:-$(cat /sys/firmware/devicetree/base/serial-number 2>/dev/null | tr -d '\0' || echo BC0001)}
[ $# -gt 0 ] && shift
G=/sys/kernel/config/usb_gadget/ballcal
modprobe libcomposite
mkdir -p $G
cd $G
echo 0x1d6b > idVendor   # common/include/ballcal/bc_usb.h
echo 0x0104 > idProduct
echo 0x0100 > bcdDevice
echo 0x0200 > bcdUSB
mkdir -p strings/0x409
echo "$SERIAL" > strings/0x409/serialnumber
echo "ballcal" > strings/0x409/manufacturer
echo "ballcal capture board" > strings/0x409/product
mkdir -p configs/c.1/strings/0x409
echo "ballcal link" > configs/c.1/strings/0x409/configuration
echo 250 > configs/c.1/MaxPower
mkdir -p functions/ffs.ballcal
[ -e configs/c.1/ffs.ballcal ] || ln -s functions/ffs.ballcal configs/c.1/
mkdir -p /dev/ffs-ballcal
mountpoint -q /dev/ffs-ballcal || mount -t functionfs ballcal /dev/ffs-ballcal
ballcal-fw --ffs /dev/ffs-ballcal "$@" &
FW=$!
# The UDC can be bound only once the function's descriptors are written.
i=0
while [ ! -e /dev/ffs-ballcal/ep1 ] && [ $i -lt 50 ]; do sleep 0.1; i=$((i + 1)); done
ls /sys/class/udc | head -1 > UDC
echo "ballcal gadget $SERIAL bound; firmware pid $FW"
wait $FW
