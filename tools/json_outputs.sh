#!/bin/sh
# Every command's --json output (docs/formats.md, "JSON outputs"), from small runs on the sim board, the
# POV-Ray sample and Aravis's fake camera, checked against its schema in docs/schemas/ (tools/check_json.py,
# python3-jsonschema). Prints one line per output and a CMocka-style summary for tools/run_tests.sh.
# `tools/json_outputs.sh --draft` writes a schema inferred from the output for each command that has none:
# a start for a new command's schema, to be completed with descriptions and units by hand.
here=$(cd "$(dirname "$0")/.." && pwd)
B=${BALLCAL_BIN:-$here/build/test}
t=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-json.XXXXXX") || exit 2
FW=
trap '[ -n "$FW" ] && kill $FW 2>/dev/null; rm -rf "$t"' EXIT INT TERM
cd "$here" || exit 2
P=tests/data/povray/spheres_a
o=$t/out
mkdir -p $o
fails=0
# run NAME COMMAND...: the command's stdout (JSON lines) into $o/NAME.jsonl; a non-zero exit is a failure
run() {
    name=$1
    shift
    if ! "$@" > "$o/$name.jsonl" 2> "$t/$name.err"; then
        echo "[  FAILED  ] $name: '$*' exited non-zero"
        tail -5 "$t/$name.err"
        fails=$((fails + 1))
    fi
}
ballcal() { "$B/ballcal" "$@"; }
run sphere_detect ballcal sphere detect $P.png --camera $P.camera.yaml --radius-mm 25 --json
run sphere_cameras ballcal sphere cameras --fake --json
run sphere_opencv_baseline ballcal sphere opencv-baseline $P.png --json
# live: a fake camera showing the POV-Ray frame (the records are sphere_detect's)
run sphere_detect_live ballcal sphere detect --device aravis:Fake_1 --inject $P.png --camera $P.camera.yaml --frames 2 --json
cat $o/sphere_detect_live.jsonl >> $o/sphere_detect.jsonl && rm $o/sphere_detect_live.jsonl
head -1 $o/sphere_detect.jsonl > $t/first.jsonl
run sphere_score ballcal sphere score $t/first.jsonl --truth $P.truth.json --json
run sphere_render ballcal sphere render -o $t/r.pgm --truth $t/r.truth.json --random 3 --width 320 --height 240 --json
run sphere_bench ballcal sphere bench $t/r.pgm --truth $t/r.truth.json --reps 2 --json
run sphere_accuracy ballcal sphere accuracy --out $t/acc --frames 1 --json
run sphere_simulate ballcal sphere simulate --grid 5 --out $t/sim --json
run sphere_sensitivity ballcal sphere sensitivity --trials 10 --out $t/sens --json
run sphere_workflow_demo ballcal sphere workflow-demo --out $t/wf --json
printf 'x_mm,y_mm,z_mm\n0,0,0\n10,0,0\n' > $t/pos.csv
echo '{"rvec": [0, 0, 0], "tvec": [0, 0, 700]}' > $t/pose.json
run sphere_ideal ballcal sphere ideal $t/pos.csv --camera $P.camera.yaml --pose $t/pose.json --json
run sphere_fit_correction ballcal sphere fit-correction $t/wf/pairs.csv --principal 639.5,511.5 -o $t/fit.json --json
run sphere_rig_simulate ballcal sphere rig-simulate -o $t/rig --cameras 2 --positions 6 --heldout 2 --json
run sphere_calibrate_camera ballcal sphere calibrate-camera $t/rig/rig.json -o $t/cal --truth $t/rig/truth.json --json
run sphere_wand_simulate ballcal sphere wand-simulate -o $t/wand --cameras 3 --separation-deg 40 --distance-mm 800 --frames 14 --heldout 1 --width 480 --height 360 --f 520 --json
run sphere_wand_study ballcal sphere wand-study --cameras 2 --separation-deg 40 --distance-mm 800 --frames 12 --width 480 --height 360 --f 520 --trials 2 --json
run sphere_calibrate_wand ballcal sphere calibrate-wand $t/wand/wand.json -o $t/wandcal --truth $t/wand/truth.json --axis 0,7 --json
ballcal sphere detect $t/wand/cam0 --camera $t/wand/cam0.truth.yaml --wand $t/wand/wand.json --json >> $o/sphere_detect.jsonl 2> $t/wd.err ||
    { echo "[  FAILED  ] sphere_detect --wand exited non-zero"; fails=$((fails + 1)); }
run sphere_rig_study ballcal sphere rig-study --trials 2 --positions 6 --json
run linescan_simulate ballcal linescan simulate -o $t/ls --noise 1 --json
run linescan_calibrate ballcal linescan calibrate $t/ls/frames.json -o $t/ls/model.json --json
run linescan_score ballcal linescan score $t/ls/model.json --truth $t/ls/truth.json --json
echo '{"points_mm": [[0, 0, 1000], [50, 0, 1000]]}' > $t/points.json
run linescan_project ballcal linescan project --camera $t/ls/model.json $t/points.json --json
run linescan_study ballcal linescan study tilt --trials 2 --json
run linescan_acquire ballcal linescan acquire --device Fake_1 --lines 16 --inject $t/ls/f000.pgm -o $t/acq.pgm --json
# the board commands on a sim board
"$B/ballcal-fw" --link unix:$t/b.sock --flash $t/b.bin --scene boards/sim/scenes/stage_session.json 2> $t/fw.log &
FW=$!
D="--device unix:$t/b.sock"
run board_info ballcal board info $D --json
run board_trigger ballcal board trigger $D -n 2 --json
run board_stats ballcal board stats $D --json
run board_read ballcal board read $D --json
ballcal board read $D --json > $t/params.json 2>/dev/null
run board_flash ballcal board flash $t/params.json $D --json
run board_reset ballcal board reset $D --json
run board_sim_rig ballcal board sim-rig tests/data/session_small.json -o $t/simrig --json
kill -TERM $FW && wait $FW
# the session on a small stage scene (20 positions x 4 spheres, 640 x 480): its output, not its figures
"$B/ballcal-fw" --link unix:$t/q.sock --flash $t/q.bin --scene tests/data/session_small.json 2> $t/fwq.log &
FW=$!
run board_session ballcal board session --device unix:$t/q.sock --positions $t/simrig/positions.csv \
    --camera $t/simrig/camera.yaml --pose $t/simrig/pose.yaml --radius-mm 15 --json
kill -TERM $FW && wait $FW
"$B/ballcal-fw" --link unix:$t/s.sock --flash $t/s.bin --scene tests/data/session_small.json --rate 30 \
    2> $t/fw2.log &
FW=$!
run board_stream ballcal board stream --device unix:$t/s.sock --count 3 --json
kill -TERM $FW && wait $FW
FW=
/usr/bin/python3 tools/check_json.py docs/schemas "$o" ${1:+"$1"} || fails=$((fails + 1))
if [ $fails -ne 0 ]; then
    echo "[  FAILED  ] $fails test(s)."
    exit 1
fi
echo "[  PASSED  ] $(ls $o/*.jsonl | wc -l) test(s)."
