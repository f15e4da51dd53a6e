#!/bin/sh
# make fuzz [FUZZ_SECONDS=N]: builds the libFuzzer harnesses (clang,
# -fsanitize=fuzzer,address,undefined), runs each for N seconds on a copy
# of its seed corpus, prints executions and coverage, and fails on any
# crash, leak or UB. Crash inputs land in tests/fuzz/regress/<harness>/,
# which `make test` replays.
#
# FUZZ_HARNESSES (default all) picks the harnesses to run. Each first runs its saved
# inputs (tests/fuzz/regress/<harness>/) once and fails if one takes over 1 s;
# FUZZ_REGRESS_ONLY=1 stops there.
#
# make fuzz-long [FUZZ_RUNS=N] [FUZZ_HARNESSES=...]: the long volume runs of
# docs/robustness.md. Each harness runs N executions (default 10^7) instead
# of N seconds, on a corpus kept in build/fuzz-long/ from one run to the
# next, built without comparison tracing (FUZZ_NO_CMP=1,
# -fno-sanitize-coverage=trace-cmp) and at -O2: 2.5x the executions per
# second once a corpus has stopped growing, with the same sanitizers on the
# code under test. In this mode the sim board under fuzz_fw is built plain
# (-O2, no sanitizers): its noise quantisation and frame copy took a fifth
# of an instrumented run. It is sanitized in make test and in make fuzz.
set -e
secs=${1:-60}
B=build/fuzz${FUZZ_NO_CMP:+-long}
mkdir -p $B
# The sim board under fuzz_fw is the test double, not the target: built
# without coverage instrumentation, so that a capture's render and noise
# (half the run when instrumented) do not count as coverage or cost time;
# sanitized in make fuzz, plain in fuzz-long (above).
OPT=-O1 NOCMP= SAN_NC="-fsanitize=address,undefined -fno-sanitize-recover=all -g -O1"
if [ -n "$FUZZ_NO_CMP" ]; then OPT=-O2 NOCMP=" -fno-sanitize-coverage=trace-cmp" SAN_NC="-g -O2"; fi
SAN="-fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g $OPT$NOCMP"
CV="$(pkg-config --cflags --libs opencv4 libpng)"
INC="-Icommon/include -Isim -Ihost -Iboards/sim -Ifirmware"
echo "fuzz: building harnesses"
for c in common/src/*.c; do
    clang $SAN -std=c99 $INC -c "$c" -o $B/$(basename "$c" .c).o
done
for c in firmware/fw.c firmware/param_store.c sim/bc_render.c boards/sim/sim_flash.c sim/sim_scene.c \
    boards/sim/sim_sensor.c boards/sim/sim_gpio.c; do
    clang $SAN -std=c99 -D_POSIX_C_SOURCE=200809L $INC -c "$c" -o $B/x_$(basename "$c" .c).o
done
for c in sim/bc_render.c boards/sim/sim_flash.c sim/sim_scene.c boards/sim/sim_sensor.c boards/sim/sim_gpio.c; do
    clang $SAN_NC -std=c99 -D_POSIX_C_SOURCE=200809L $INC -c "$c" -o $B/n_$(basename "$c" .c).o
done
for h in core link pblock; do
    clang $SAN -std=c99 $INC tests/fuzz/fuzz_$h.c $B/bc_*.o -o $B/fuzz_$h
done
clang $SAN -std=c99 $INC tests/fuzz/fuzz_fw.c $B/x_fw.o $B/x_param_store.o $B/n_*.o $B/bc_*.o -lcjson -lm -o $B/fuzz_fw
clang $SAN -std=c99 $INC tests/fuzz/fuzz_scene.c $B/x_sim_scene.o $B/x_bc_render.o -lcjson -lm -o $B/fuzz_scene
# Each C++ harness with the host files it needs (the parser it drives and what that calls; when a file is
# split, its new parts go here too: `make fuzz` is not in make test, and a missing one shows as a link error).
CAMERA="host/common/camera.cpp host/common/camera_xml.cpp host/common/params.cpp"
ENGINE="host/sphere/engine.cpp host/sphere/engine_checks.cpp host/sphere/engine_edge.cpp"
LINESCAN="host/linescan/linescan.cpp host/linescan/linescan_features.cpp host/linescan/linescan_io.cpp host/common/output.cpp"
EIGEN="-isystem /usr/include/eigen3"
cxx_harness() { # NAME SOURCES... [LIBS]; only the harnesses FUZZ_HARNESSES names, when it is set
    h=$1
    shift
    case " ${FUZZ_HARNESSES:-$h} " in *" $h "*) ;; *) return 0 ;; esac
    clang++ $SAN -std=c++17 $INC $EIGEN tests/fuzz/fuzz_$h.cpp "$@" host/common/input.cpp host/common/image_io.cpp \
        $B/bc_*.o $CV -o $B/fuzz_$h
}
cxx_harness pgm
cxx_harness params $CAMERA
cxx_harness camera $CAMERA
cxx_harness pairs host/sphere/bias.cpp host/common/linalg.cpp $CAMERA $ENGINE
for h in pattern frames lsmodel; do
    cxx_harness $h $LINESCAN host/common/linalg.cpp host/common/plot.cpp -lceres -lglog
done
cxx_harness rig host/camcal/rig.cpp host/camcal/starts.cpp host/camcal/bundle.cpp host/common/linalg.cpp $ENGINE $CAMERA \
    host/common/plot.cpp host/sim/scene.cpp $B/x_bc_render.o $B/x_sim_scene.o -lceres -lglog -lcjson
cxx_harness wand host/sphere/wand.cpp $ENGINE $CAMERA
fail=0
# No saved input may take a second (issue 21): each harness runs the files of tests/fuzz/regress/<harness>/
# once, with libFuzzer's -timeout=1, before it fuzzes; the slowest is printed.
regress_time() {
    h=$1
    set -- tests/fuzz/regress/$h/*
    [ -e "$1" ] || return 0
    if ! $B/fuzz_$h -timeout=1 -rss_limit_mb=4096 "$@" > $B/$h.regress.log 2>&1; then
        fail=1
        echo "fuzz: $h: a saved input takes over 1 s or fails (see $B/$h.regress.log)"
        grep -E "ERROR|SUMMARY|Running" $B/$h.regress.log | tail -3
    fi
    slow=$(sed -n 's/^Executed .* in \([0-9]*\) ms$/\1/p' $B/$h.regress.log | sort -n | tail -1)
    echo "fuzz: $h: $# saved inputs, the slowest ${slow:-?} ms (bound 1000 ms)"
}
# Per-harness options. fw: scripts up to 2048 bytes, room for one frame of
# the largest payload (1024 bytes) and as much again of other events.
opts() {
    case $1 in
    fw) echo "-max_len=2048" ;;
    esac
}
if [ -n "$FUZZ_RUNS" ]; then
    limit="-runs=$FUZZ_RUNS"
    what="$FUZZ_RUNS runs"
    tmo=60 # a long run outlasts pauses of the machine (docs/robustness.md)
else
    limit="-max_total_time=$secs"
    what="${secs}s"
    tmo=25
fi
for h in ${FUZZ_HARNESSES:-core link pblock fw scene pgm params pairs camera pattern frames lsmodel rig wand}; do
    mkdir -p tests/fuzz/regress/$h
    regress_time $h
    [ -n "$FUZZ_REGRESS_ONLY" ] && continue
    if [ -z "$FUZZ_RUNS" ] || [ ! -d $B/corpus_$h ]; then
        rm -rf $B/corpus_$h && mkdir -p $B/corpus_$h && cp tests/fuzz/corpus/$h/* $B/corpus_$h/
    fi
    log=$B/$h.log
    start=$(date +%s)
    # shellcheck disable=SC2046 # opts is empty or one word
    if ! $B/fuzz_$h $limit $(opts $h) -print_final_stats=1 -artifact_prefix=tests/fuzz/regress/$h/ \
        -rss_limit_mb=4096 -timeout=$tmo $B/corpus_$h tests/fuzz/corpus/$h > "$log" 2>&1; then
        fail=1
        echo "fuzz: $h: FAILED, input saved in tests/fuzz/regress/$h/ (see $log)"
        grep -E "ERROR|SUMMARY" "$log" | head -5
    fi
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1)
    echo "fuzz: $h: ${execs:-0} executions ($what) in $(($(date +%s) - start)) s, ${cov:-cov: ?} edges"
done
exit $fail
