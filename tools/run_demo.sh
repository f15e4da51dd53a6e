#!/bin/sh
# make run: the main job on the sim board. Starts the sim firmware, connects
# the host over the board link and runs a full sphere calibration session
# (docs/workflows.md), then stops the firmware cleanly; then the host tool on
# the independent POV-Ray frame. Each part ends with its accuracy against
# ground truth. Last, a line-scan camera calibrated from frames the project
# renders and feeds through Aravis's in-process fake camera (Fake_1).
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
echo "== host: the rig's files, as a real rig has them (stage positions, camera, pose); the host never reads the scene"
$B/ballcal board sim-rig $SCENE -o $R/rig
echo "== host: sphere calibration session (measure, pair with the ideal points, fit the polynomial, flash it with K, measure again)"
$B/ballcal board session --device unix:$SOCK --positions $R/rig/positions.csv --camera $R/rig/camera.yaml \
    --pose $R/rig/pose.yaml --radius-mm 15 --out $R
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
$B/ballcal linescan calibrate tests/data/povray/linescan_a/frames.json -o $R/linescan_povray.json | grep -v "^  [rT]"
$B/ballcal linescan score $R/linescan_povray.json --truth tests/data/povray/linescan_a/truth.json
echo
echo "== host: line-scan session through Aravis: render 27 stage poses, acquire each from the fake camera Fake_1"
LS=$R/linescan
rm -rf $LS && mkdir -p $LS/acquired
$B/ballcal linescan simulate -o $LS/render --f 4500 --u0 1010 --rot-deg 1 -2 0.7 --aim \
    --end-distortion-px 5 --noise 1
same=0
for f in $LS/render/f*.pgm; do
    n=$(basename $f)
    $B/ballcal linescan acquire --device Fake_1 --lines 16 --line-rate-hz 800 --exposure-us 1000 --inject $f \
        -o $LS/acquired/$n > $LS/acquire.log
    cmp -s $f $LS/acquired/$n && same=$((same + 1))
done
cp $LS/render/frames.json $LS/render/pattern.json $LS/acquired/
echo "acquire: $same of $(ls $LS/render/f*.pgm | wc -l) frames arrived identical to the rendered ones ($(cat $LS/acquire.log))"
$B/ballcal linescan calibrate $LS/acquired/frames.json -o $LS/model.json --plot $LS/uncertainty.png | grep -v "^  [rT]"
$B/ballcal linescan score $LS/model.json --truth $LS/render/truth.json
