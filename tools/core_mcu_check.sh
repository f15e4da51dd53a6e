#!/bin/sh
# make test's run of the core on the emulated Cortex-M7 (issue 38), as one entry of tools/run_tests.sh: three
# committed POV-Ray frames (8-bit with a camera, 12-bit with lens distortion, 14-bit backlit) through
# tools/core_mcu_run.sh, each one test that passes when every field of its result on the Cortex-M7 is the
# x86 build's, plus the instruction count's check; printed in the CMocka summary form run_tests.sh counts.
out=build/test/core-mcu
log=$(mktemp "${TMPDIR:-/tmp}/ballcal-mcu.XXXXXX") || exit 2
trap 'rm -f "$log"' EXIT INT TERM
make --no-print-directory -s -f tools/mcu.mk all > "$log" 2>&1 || { cat "$log"; echo "[  FAILED  ] 1 test(s). (core-mcu: build)"; exit 1; }
P=tests/data/povray
sh tools/core_mcu_run.sh $out $P/ring_a/frame.png:$P/ring_a/camera.yaml:$P/ring_a/truth.json \
    $P/rod_end/frame.png:$P/rod_end/camera.yaml:$P/rod_end/truth.json \
    $P/backlit_blur/frame.png::$P/backlit_blur/truth.json > "$log" 2>&1
rc=$?
cat "$log"
pass=$(grep -c '^core-mcu: run .*identical to x86$' "$log")
grep -q '^core-mcu: count check: .* counted 2,000,000$' "$log" && pass=$((pass + 1))
if [ $rc -eq 0 ] && [ "$pass" -eq 4 ]; then
    echo "[  PASSED  ] $pass test(s). (core-mcu)"
else
    echo "[  PASSED  ] $pass test(s). (core-mcu)"
    echo "[  FAILED  ] $((4 - pass < 1 ? 1 : 4 - pass)) test(s). (core-mcu)"
    exit 1
fi
