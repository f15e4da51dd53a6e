#!/bin/sh
# Runs every test binary, prints each one's CMocka summary, then one line
# "N passed, N failed" over all suites; exits non-zero on any failure.
pass=0; fail=0; bad=0
for t in "$@"; do
    out=$("$t" 2>&1); rc=$?
    printf '%s\n' "$out" | grep -E '^\[ *(PASSED|FAILED|==========) *\]|^\[  ERROR   \]|FAILED|ERROR:|runtime error' | sed "s|^|$(basename "$t"): |"
    p=$(printf '%s\n' "$out" | sed -n 's/^\[  PASSED  \] \([0-9]*\) test.*/\1/p' | awk '{s+=$1} END {print s+0}')
    f=$(printf '%s\n' "$out" | sed -n 's/^\[  FAILED  \] \([0-9]*\) test.*/\1/p' | awk '{s+=$1} END {print s+0}')
    pass=$((pass + p)); fail=$((fail + f))
    if [ $rc -ne 0 ] && [ "$f" -eq 0 ]; then
        echo "$(basename "$t"): exited $rc"; printf '%s\n' "$out" | tail -20; bad=$((bad + 1)); fail=$((fail + 1))
    fi
done
echo "$pass passed, $fail failed"
[ $fail -eq 0 ] && [ $bad -eq 0 ]
