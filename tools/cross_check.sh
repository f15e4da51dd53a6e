#!/bin/sh
# The CM4 board's cross build and its unit tests under qemu-aarch64 (tools/cross.mk check), as one
# entry of tools/run_tests.sh, so that it runs beside the host suites instead of before them. Each
# qemu suite's summary is printed as "[  PASSED  ] N test(s). (qemu-aarch64 NAME)", the form
# run_tests.sh shows and counts; the exit status is the cross build's and the suites'.
out=$(mktemp "${TMPDIR:-/tmp}/ballcal-cross.XXXXXX") || exit 2
make --no-print-directory -s -f tools/cross.mk check > "$out" 2>&1
rc=$?
sed 's/^\(qemu-aarch64 [^:]*\): \(\[.*\]\) \(.*\)$/\2 \3 (\1)/' "$out"
rm -f "$out"
exit $rc
