#!/bin/sh
# docs/workflows.md §1 with a wrong radius: board sim-rig -> board session --radius-mm 7.5 for 15 mm spheres.
# The centre bias grows with the square of the radius, so the board's own frames show the radius; the session
# must refuse to flash 7.5 (it passed its rig check and flashed it before).
B=$BALLCAL
T=$TMP
$BALLCAL_FW --link unix:$T/b.sock --flash $T/flash.bin --scene boards/sim/scenes/stage_session.json &
FW=$!
trap 'kill -TERM $FW 2> /dev/null || true' EXIT
i=0
until $B board info --device unix:$T/b.sock > /dev/null 2>&1; do
    i=$((i + 1)); [ $i -lt 100 ] || { echo "[  FAILED  ] the sim firmware did not start"; exit 1; }
    sleep 0.1
done
$B board sim-rig boards/sim/scenes/stage_session.json -o $T/rig > /dev/null
rc=0
$B board session --device unix:$T/b.sock --positions $T/rig/positions.csv --camera $T/rig/camera.yaml \
    --pose $T/rig/pose.yaml --radius-mm 7.5 --out $T/s75 > $T/s75.out 2> $T/s75.err || rc=$?
cat $T/s75.err
[ $rc -eq 3 ] || { echo "[  FAILED  ] session with --radius-mm 7.5: exit $rc, not 3"; exit 1; }
grep -q -- "--radius-mm 7.5: the board's frames show spheres of radius about 1[3-6]\.[0-9]* mm " $T/s75.err ||
    { echo "[  FAILED  ] session with --radius-mm 7.5: the message does not name the implied radius"; exit 1; }
[ ! -e $T/s75/PARAMS_exact.json ] || { echo "[  FAILED  ] session with --radius-mm 7.5 wrote PARAMS"; exit 1; }
echo "[       OK ] board session refuses a radius the frames contradict"
kill -TERM $FW
wait $FW
trap - EXIT
