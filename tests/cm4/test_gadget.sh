#!/bin/sh
# tools/cm4-gadget.sh against a configfs, UDC class and FunctionFS mount laid out in a temporary
# directory, with stand-ins for modprobe, mount, mountpoint and ballcal-fw on PATH (the firmware's
# stand-in writes ep1 as f_fs does once the descriptors are written, and exits, as a crash would).
# Checks: the gadget's IDs and strings, the board's serial from the device tree, a bind after the
# descriptors each time the firmware starts, re-binding after the firmware exits (issue 23 item 7), an
# unbind when it has gone, and a TERM that reaches the firmware and stops the script.
# Prints a CMocka-style summary line for tools/run_tests.sh.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
t=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-gadget.XXXXXX") || exit 2
trap 'rm -rf "$t"' EXIT
mkdir -p "$t/cfg/usb_gadget" "$t/udc/fe980000.usb" "$t/bin" "$t/dt"
printf '10000000a1b2c3d4\0' > "$t/dt/serial-number"
for c in modprobe mount; do printf '#!/bin/sh\nexit 0\n' > "$t/bin/$c"; done
printf '#!/bin/sh\nexit 1\n' > "$t/bin/mountpoint" # not mounted yet: the script mounts it
cat > "$t/bin/ballcal-fw" <<FW
#!/bin/sh
# the n-th start: descriptors written (ep1 appears), then the UDC is bound; starts 1 and 2 exit on
# their own (a crash), start 3 runs until TERM
n=\$(( \$(cat "$t/starts" 2>/dev/null || echo 0) + 1 ))
echo \$n > "$t/starts"
echo "args \$*" >> "$t/log"
trap 'echo "term \$n" >> "$t/log"; rm -f "$t/ffs/ep1"; exit 0' TERM
touch "$t/ffs/ep1"
i=0; while [ "\$(cat "$t/cfg/usb_gadget/ballcal/UDC" 2>/dev/null)" != fe980000.usb ] && [ \$i -lt 50 ]; do sleep 0.1; i=\$((i+1)); done
echo "bound \$n \$(cat "$t/cfg/usb_gadget/ballcal/UDC")" >> "$t/log"
if [ \$n -lt 3 ]; then rm -f "$t/ffs/ep1"; exit 3; fi
while :; do sleep 0.1; done
FW
chmod +x "$t/bin/"*
PATH="$t/bin:$PATH" BALLCAL_CONFIGFS="$t/cfg" BALLCAL_UDC_CLASS="$t/udc" BALLCAL_FFS_DIR="$t/ffs" \
    BALLCAL_DT_SERIAL="$t/dt/serial-number" BALLCAL_RESTART_S=0.1 \
    sh "$here/tools/cm4-gadget.sh" - --strobe-us 200 > "$t/out" 2>&1 &
pid=$!
i=0
while ! grep -q "bound 3" "$t/log" 2>/dev/null && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
kill -TERM $pid
wait $pid
rc=$?
fails=0
check() { # what, then a command that must succeed
    what=$1; shift
    if "$@"; then echo "[       OK ] $what"; else echo "[  FAILED  ] $what"; fails=$((fails + 1)); fi
}
G="$t/cfg/usb_gadget/ballcal"
check "vendor and product IDs" sh -c "[ \"\$(cat '$G/idVendor')\" = 0x1d6b ] && [ \"\$(cat '$G/idProduct')\" = 0x0104 ]"
check "serial from the device tree" sh -c "[ \"\$(cat '$G/strings/0x409/serialnumber')\" = 10000000a1b2c3d4 ]"
check "function linked into the configuration" test -L "$G/configs/c.1/ffs.ballcal"
check "bound after the descriptors, at each of 3 starts" sh -c "[ \$(grep -c 'bound [123] fe980000.usb' '$t/log') -eq 3 ]"
check "firmware options passed on" sh -c "[ \$(grep -c 'args --ffs $t/ffs --strobe-us 200' '$t/log') -eq 3 ]"
check "restarted after each exit, with its status" sh -c "[ \$(grep -c 'exited (3); restarting' '$t/out') -eq 2 ]"
check "TERM reached the firmware" grep -q "term 3" "$t/log"
check "unbound once the firmware had gone" sh -c "[ -z \"\$(cat '$G/UDC')\" ]"
check "stopped, exit 0" sh -c "[ $rc -eq 0 ] && grep -q 'cm4-gadget: stopped' '$t/out'"
if [ $fails -ne 0 ]; then
    echo "--- cm4-gadget.sh output"; cat "$t/out"; echo "--- firmware stand-in log"; cat "$t/log"
    echo "[  FAILED  ] $fails test(s)."
    exit 1
fi
echo "[  PASSED  ] 9 test(s)."
