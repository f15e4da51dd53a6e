#!/bin/sh
# The documented workflows run file to file, each step reading what the last one wrote, as a user types
# them (issue 36): every tests/chains/*.sh, with BALLCAL (the sanitized build/test/ballcal), BALLCAL_FW
# (the sim firmware) and TMP (a scratch directory of its own) in the environment, from the repository root.
# A chain prints "[       OK ] name" or "[  FAILED  ] name" per chain and exits non-zero on a failure;
# this prints their lines and a CMocka-style summary for tools/run_tests.sh.
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here" || exit 2
t=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-chains.XXXXXX") || exit 2
trap 'rm -rf "$t"' EXIT INT TERM
pass=0 fail=0
for c in tests/chains/*.sh; do
    n=$(basename "$c" .sh)
    mkdir -p "$t/$n"
    t0=$(date +%s)
    BALLCAL="$here/${CHAIN_BIN:-build/test}/ballcal" BALLCAL_FW="$here/${CHAIN_BIN:-build/test}/ballcal-fw" \
        TMP="$t/$n" setsid sh -e "$c" > "$t/$n.log" 2>&1
    rc=$?
    ok=$(grep -c '^\[       OK \]' "$t/$n.log")
    bad=$(grep -c '^\[  FAILED  \]' "$t/$n.log")
    grep -E '^\[ *(OK|FAILED) *\]' "$t/$n.log" | sed "s|\] |] $n: |"
    if [ $rc -ne 0 ] && [ "$bad" -eq 0 ]; then
        echo "[  FAILED  ] $n: exited $rc after $ok chain(s):"
        tail -25 "$t/$n.log" | sed 's/^/    > /'
        bad=1
    elif [ "$bad" -ne 0 ]; then
        tail -25 "$t/$n.log" | sed 's/^/    > /'
    fi
    echo "  $n: $(( $(date +%s) - t0 )) s"
    pass=$((pass + ok)) fail=$((fail + bad))
done
echo "[==========] chains: $((pass + fail)) ran"
if [ $fail -ne 0 ]; then
    echo "[  FAILED  ] $fail test(s)."
    exit 1
fi
echo "[  PASSED  ] $pass test(s)."
