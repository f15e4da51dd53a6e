#!/bin/sh
# Sets up the ballcal USB gadget on a Raspberry Pi CM4 (dwc2 in peripheral
# mode: dtoverlay=dwc2,dr_mode=peripheral in config.txt) through configfs,
# mounts its FunctionFS instance at /dev/ffs-ballcal, starts the firmware
# (which writes the descriptors to ep0) and binds the gadget to the UDC.
# f_fs unregisters the gadget when ep0 closes, so when the firmware exits the
# gadget is unbound and the firmware restarted and re-bound (1 s later), until
# this script gets SIGTERM or SIGINT (tools/ballcal-gadget.service runs it).
# config.txt must not set otg_mode=1 (it makes the port a host): remove it and
# add dtoverlay=dwc2,dr_mode=peripheral (docs/workflows.md, bring-up).
# Run as root on the board:  sh cm4-gadget.sh [SERIAL] [ballcal-fw options...]
# (SERIAL "-": the board's own, from the device tree.) The system paths can be moved for a test
# (tests/cm4/test_gadget.sh): BALLCAL_CONFIGFS, BALLCAL_UDC_CLASS, BALLCAL_FFS_DIR, BALLCAL_DT_SERIAL,
# and the pause before a restart, BALLCAL_RESTART_S.
set -e
CONFIGFS=${BALLCAL_CONFIGFS:-/sys/kernel/config}
UDC_CLASS=${BALLCAL_UDC_CLASS:-/sys/class/udc}
FFS=${BALLCAL_FFS_DIR:-/dev/ffs-ballcal}
DT_SERIAL=${BALLCAL_DT_SERIAL:-/sys/firmware/devicetree/base/serial-number}
RESTART_S=${BALLCAL_RESTART_S:-1}
SERIAL=
if [ $# -gt 0 ]; then
    [ "$1" = "-" ] || SERIAL=$1
    shift
fi
if [ -z "$SERIAL" ]; then
    SERIAL=$(tr -d '\0' < "$DT_SERIAL" 2>/dev/null || true)
    [ -n "$SERIAL" ] || SERIAL=BC0001
fi
G=$CONFIGFS/usb_gadget/ballcal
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
mkdir -p "$FFS"
mountpoint -q "$FFS" || mount -t functionfs ballcal "$FFS"
UDC_NAME=$(ls "$UDC_CLASS" 2>/dev/null | head -1)
[ -n "$UDC_NAME" ] || { echo "cm4-gadget: no USB device controller (is dtoverlay=dwc2,dr_mode=peripheral set?)" >&2; exit 1; }
STOP=0
FW=
trap 'STOP=1; [ -n "$FW" ] && kill -TERM "$FW" 2>/dev/null' TERM INT
set +e
while [ $STOP -eq 0 ]; do
    ballcal-fw --ffs "$FFS" "$@" &
    FW=$!
    # The UDC can be bound only once the function's descriptors are written.
    i=0
    while [ ! -e "$FFS/ep1" ] && [ $i -lt 50 ] && kill -0 "$FW" 2>/dev/null; do sleep 0.1; i=$((i + 1)); done
    if [ -e "$FFS/ep1" ]; then
        echo "$UDC_NAME" > UDC && echo "ballcal gadget $SERIAL bound to $UDC_NAME; firmware pid $FW"
    else
        echo "cm4-gadget: ballcal-fw did not write its descriptors (see its message above)" >&2
    fi
    wait "$FW"
    rc=$?
    # A TERM to this script breaks the wait: the trap sent it on, and the firmware ends within 1 s
    [ $STOP -eq 0 ] || wait "$FW" 2>/dev/null
    FW=
    echo "" > UDC 2>/dev/null # unbind: the function went away with ep0
    [ $STOP -eq 0 ] || break
    echo "cm4-gadget: ballcal-fw exited ($rc); restarting in $RESTART_S s" >&2
    sleep "$RESTART_S"
done
echo "cm4-gadget: stopped"
