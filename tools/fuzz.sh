#!/bin/sh
# make fuzz [FUZZ_SECONDS=N]: builds the libFuzzer harnesses (clang,
# -fsanitize=fuzzer,address,undefined), runs each for N seconds on a copy
# of its seed corpus, prints executions and coverage, and fails on any
# crash, leak or UB. Crash inputs land in tests/fuzz/regress/<harness>/,
# which `make test` replays.
set -e
secs=${1:-60}
B=build/fuzz
mkdir -p $B
SAN="-fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1"
CV="$(pkg-config --cflags --libs opencv4)"
INC="-Icommon/include -Ihost/src -Iboards/sim -Ifirmware"
echo "fuzz: building harnesses"
for c in common/src/*.c; do
    clang $SAN -std=c99 $INC -c "$c" -o $B/$(basename "$c" .c).o
done
for c in firmware/fw.c firmware/param_store.c boards/sim/bc_render.c boards/sim/sim_flash.c boards/sim/sim_scene.c \
    boards/sim/sim_sensor.c boards/sim/sim_gpio.c; do
    clang $SAN -std=c99 -D_POSIX_C_SOURCE=200809L $INC -c "$c" -o $B/x_$(basename "$c" .c).o
done
for h in core link pblock; do
    clang $SAN -std=c99 $INC tests/fuzz/fuzz_$h.c $B/bc_*.o -o $B/fuzz_$h
done
clang $SAN -std=c99 $INC tests/fuzz/fuzz_fw.c $B/x_*.o $B/bc_*.o -lcjson -lm -o $B/fuzz_fw
clang $SAN -std=c99 $INC tests/fuzz/fuzz_scene.c $B/x_sim_scene.o $B/x_bc_render.o -lcjson -lm -o $B/fuzz_scene
clang++ $SAN -std=c++17 $INC tests/fuzz/fuzz_pgm.cpp host/src/image_io.cpp $B/bc_*.o $CV -o $B/fuzz_pgm
clang++ $SAN -std=c++17 $INC tests/fuzz/fuzz_params.cpp host/src/camera.cpp $B/bc_*.o $CV -o $B/fuzz_params
clang++ $SAN -std=c++17 $INC -isystem /usr/include/eigen3 tests/fuzz/fuzz_pairs.cpp host/src/bias.cpp host/src/camera.cpp \
    host/src/engine.cpp host/src/image_io.cpp $B/bc_*.o $CV -o $B/fuzz_pairs
for h in pattern frames; do
    clang++ $SAN -std=c++17 $INC -isystem /usr/include/eigen3 tests/fuzz/fuzz_$h.cpp host/src/linescan.cpp host/src/input.cpp host/src/plot.cpp \
        host/src/image_io.cpp $B/bc_*.o $CV -lceres -lglog -o $B/fuzz_$h
done
clang++ $SAN -std=c++17 $INC -isystem /usr/include/eigen3 tests/fuzz/fuzz_lsmodel.cpp host/src/linescan.cpp host/src/input.cpp host/src/plot.cpp \
    host/src/image_io.cpp $B/bc_*.o $CV -lceres -lglog -o $B/fuzz_lsmodel
clang++ $SAN -std=c++17 $INC -isystem /usr/include/eigen3 tests/fuzz/fuzz_rig.cpp host/src/camcal.cpp host/src/input.cpp host/src/engine.cpp \
    host/src/camera.cpp host/src/image_io.cpp host/src/plot.cpp host/src/scene.cpp $B/x_bc_render.o $B/x_sim_scene.o \
    $B/bc_*.o $CV -lceres -lglog -lcjson -o $B/fuzz_rig
clang++ $SAN -std=c++17 $INC tests/fuzz/fuzz_camera.cpp host/src/camera.cpp $B/bc_*.o $CV -o $B/fuzz_camera
fail=0
for h in ${FUZZ_HARNESSES:-core link pblock fw scene pgm params pairs camera pattern frames lsmodel rig}; do
    mkdir -p tests/fuzz/regress/$h
    rm -rf $B/corpus_$h && mkdir -p $B/corpus_$h && cp tests/fuzz/corpus/$h/* $B/corpus_$h/
    log=$B/$h.log
    if ! $B/fuzz_$h -max_total_time="$secs" -print_final_stats=1 -artifact_prefix=tests/fuzz/regress/$h/ \
        -rss_limit_mb=4096 -timeout=25 $B/corpus_$h tests/fuzz/corpus/$h > "$log" 2>&1; then
        fail=1
        echo "fuzz: $h: FAILED, input saved in tests/fuzz/regress/$h/ (see $log)"
        grep -E "ERROR|SUMMARY" "$log" | head -5
    fi
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1)
    echo "fuzz: $h: ${execs:-0} executions in ${secs}s, ${cov:-cov: ?} edges"
done
exit $fail
