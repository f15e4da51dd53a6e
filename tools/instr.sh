#!/bin/sh
# Instructions per call of bc_detect_spheres on one frame (callgrind).
# usage: tools/instr.sh FRAME CAMERA
out=$(mktemp)
valgrind --tool=callgrind --callgrind-out-file=$out --toggle-collect=bc_detect_spheres \
    build/bin/ballcal sphere bench "$1" --camera "$2" --reps 1 > /dev/null 2>&1
sed -n 's/^summary: \([0-9]*\).*/\1/p' $out | awk '{ printf "%.3f\n", $1 / 2 / 1e6 }'
rm -f $out
