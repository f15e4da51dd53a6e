#!/bin/sh
# The user docs' commands, run as written (issue 22): every fenced ```sh block of docs/workflows.md,
# docs/camcal.md, docs/linescan.md and docs/correction.md runs with `sh -e` in a scratch directory laid out
# like the repository (boards/, tests/ and sim/ linked, build/bin -> the sanitized build/test binaries, a
# fresh docs/ and build/ for what the commands write), with build/bin first on PATH for a bare `ballcal`.
# A block whose fence reads ```sh hardware: REASON needs a board and is listed with its reason, not run.
# A block whose fence reads ```sh study: WHAT is a long study (it regenerates the docs' figures): listed, and
# run only with DOC_STUDIES=1 (`make doc-studies`, with the -O2 build: DOC_BIN=build/bin), where it is the
# only kind that runs.
# Prints one line per block and a CMocka-style summary for tools/run_tests.sh; fails on any block that
# exits non-zero (its output is shown).
here=$(cd "$(dirname "$0")/.." && pwd)
t=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-docs.XXXXXX") || exit 2
trap 'rm -rf "$t"' EXIT INT TERM
mkdir -p "$t/run/build" "$t/run/docs" "$t/blocks"
for d in boards tests sim; do ln -s "$here/$d" "$t/run/$d"; done
ln -s "$here/${DOC_BIN:-build/test}" "$t/run/build/bin"
for f in docs/workflows.md docs/camcal.md docs/linescan.md docs/correction.md; do
    tag=$(echo "$f" | tr '/.' '__')
    awk -v file="$f" -v tag="$tag" -v out="$t/blocks" '
        /^```/ {
            if (!inb) {
                info = substr($0, 4)
                if (info !~ /^sh( |$)/) { skip = 1; inb = 1; next }
                n = ++count; inb = 1; skip = 0
                name = sprintf("%s/%s_%04d", out, tag, NR)
                print file ":" NR "\t" info > (name ".info")
                next
            }
            inb = 0; skip = 0; next
        }
        inb && !skip { print > (name ".sh") }' "$here/$f"
done
pass=0 fail=0 hw=0 study=0
for info in "$t"/blocks/*.info; do
    [ -e "$info" ] || { echo "[  FAILED  ] no sh blocks found in the docs"; exit 1; }
    b=${info%.info}
    where=$(cut -f1 "$info")
    kind=$(cut -f2 "$info")
    case "$kind" in
    "sh hardware"*)
        echo "[ HARDWARE ] $where: ${kind#sh hardware: }"
        hw=$((hw + 1))
        continue
        ;;
    "sh study"*)
        if [ "${DOC_STUDIES:-0}" != 1 ]; then
            echo "[  STUDY   ] $where: ${kind#sh study: } (make doc-studies)"
            study=$((study + 1))
            continue
        fi
        ;;
    *)
        if [ "${DOC_STUDIES:-0}" = 1 ]; then continue; fi
        ;;
    esac
    # its own session and process group, so that whatever the block leaves running (a firmware started
    # with &, when a later line fails) is killed with it
    t0=$(date +%s%N)
    (cd "$t/run" && PATH="$t/run/build/bin:$PATH" exec setsid sh -e "$b.sh") > "$b.log" 2>&1 &
    pid=$!
    wait $pid
    rc=$?
    kill -KILL -- -$pid 2> /dev/null
    secs=$(( ($(date +%s%N) - t0) / 1000000000 ))
    if [ $rc -eq 0 ]; then
        echo "[       OK ] $where ($(grep -c . "$b.sh") lines, $secs s)"
        pass=$((pass + 1))
    else
        echo "[  FAILED  ] $where: the block exits non-zero as written"
        sed 's/^/    | /' "$b.sh"
        tail -25 "$b.log" | sed 's/^/    > /'
        fail=$((fail + 1))
    fi
done
echo "doc blocks: $pass ran as written, $fail failed, $hw need hardware, $study are studies (listed above)"
if [ $fail -ne 0 ]; then
    echo "[  FAILED  ] $fail test(s)."
    exit 1
fi
echo "[  PASSED  ] $pass test(s)."
