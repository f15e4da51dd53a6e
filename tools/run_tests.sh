#!/bin/sh
# Runs every test binary, TEST_JOBS at a time (default: the machine's cores),
# in the order given (the Makefile lists the longest first). Then prints each
# one's CMocka summary in that order, and one line "N passed, N failed" over
# all suites; exits non-zero on any failure. The suites share no files: each
# writes under its own build/test/<name> directory.
jobs=${TEST_JOBS:-$(nproc 2>/dev/null || echo 2)}
out=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-tests.XXXXXX") || exit 2
trap 'rm -rf "$out"' EXIT INT TERM

i=0
for t in "$@"; do
    i=$((i + 1))
    printf '%s %s\n' "$i" "$t"
done | xargs -P "$jobs" -L 1 sh -c 't0=$(date +%s%N); "$2" > "$0/$1.log" 2>&1; rc=$?; echo $rc > "$0/$1.rc"
    echo "  TEST    ${2##*/} (exit $rc, $(( ($(date +%s%N) - t0) / 1000000000 )) s)"' "$out"

pass=0; fail=0; bad=0; i=0
for t in "$@"; do
    i=$((i + 1))
    rc=$(cat "$out/$i.rc" 2>/dev/null || echo 127)
    grep -E '^\[ *(PASSED|FAILED|==========) *\]|^\[  ERROR   \]|FAILED|ERROR:|runtime error' "$out/$i.log" |
        sed "s|^|$(basename "$t"): |"
    p=$(sed -n 's/^\[  PASSED  \] \([0-9]*\) test.*/\1/p' "$out/$i.log" | awk '{s+=$1} END {print s+0}')
    f=$(sed -n 's/^\[  FAILED  \] \([0-9]*\) test.*/\1/p' "$out/$i.log" | awk '{s+=$1} END {print s+0}')
    pass=$((pass + p)); fail=$((fail + f))
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then
        echo "$(basename "$t"): exited $rc"; tail -20 "$out/$i.log"; bad=$((bad + 1)); fail=$((fail + 1))
    fi
done
echo "$pass passed, $fail failed"
[ $fail -eq 0 ] && [ $bad -eq 0 ]
