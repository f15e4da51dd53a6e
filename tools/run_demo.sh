#!/bin/sh
# make run: the main job on the sim board. Starts the sim firmware, connects
# the host over the board link and runs a full sphere calibration session
# (docs/workflows.md), then stops the firmware cleanly; then the host tool on
# the independent POV-Ray frame. Each part ends with its accuracy against
# ground truth.
set -e
B=build/bin
R=build/run
SCENE=boards/sim/scenes/stage_session.json
SOCK=$R/board.sock
mkdir -p $R
rm -f $R/flash.bin
echo "== sim board: ballcal-fw --link unix:$SOCK --flash $R/flash.bin --scene $SCENE"
$B/ballcal-fw --link unix:$SOCK --flash $R/flash.bin --scene $SCENE 2> $R/fw.log &
FW=$!
trap 'kill $FW 2>/dev/null || true' EXIT INT TERM
i=0
while [ ! -S $SOCK ] && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
$B/ballcal board info --device unix:$SOCK
echo
echo "== host: sphere calibration session (measure, fit the polynomial, flash it with K, stream corrected centres)"
$B/ballcal board session --device unix:$SOCK --scene $SCENE --out $R
$B/ballcal board stats --device unix:$SOCK --json > $R/stats.json
kill -TERM $FW
wait $FW
trap - EXIT INT TERM
sed 's/^/   /' $R/fw.log
echo
echo "== host: ballcal sphere detect on the POV-Ray sample (tests/data/povray)"
$B/ballcal sphere detect tests/data/povray/spheres_a.png --camera tests/data/povray/spheres_a.camera.yaml --json \
    > $R/povray.jsonl
$B/ballcal sphere score $R/povray.jsonl --truth tests/data/povray/spheres_a.truth.json
echo
echo "== host: line-scan calibration of the POV-Ray sample (27 frames x 21 stripes; docs/linescan.md)"
$B/ballcal linescan calibrate tests/data/povray/linescan_a/frames.json -o $R/linescan_model.json
$B/ballcal linescan score $R/linescan_model.json --truth tests/data/povray/linescan_a/truth.json
