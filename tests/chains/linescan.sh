#!/bin/sh
# docs/linescan.md's chain: linescan simulate -> linescan calibrate -> linescan project, the projections of the
# renderer's true crossings (world points it never gave the calibration) against their true image columns.
B=$BALLCAL
T=$TMP
$B linescan simulate -o $T/ls --f 4500 --u0 1010 --rot-deg 1 -2 0.7 --aim --noise 1 > /dev/null
$B linescan calibrate $T/ls/frames.json -o $T/ls/model.json > /dev/null
python3 - $T/ls/truth.json > $T/ls/points.json << 'PY'
import json, sys
t = json.load(open(sys.argv[1]))
pts = [c['world_mm'] for f in t['frames'] for c in f]
print(json.dumps({'points_mm': pts}))
PY
$B linescan project --camera $T/ls/model.json $T/ls/points.json --json > $T/ls/projected.json
python3 - $T/ls/truth.json $T/ls/projected.json << 'PY'
import json, math, sys
t = json.load(open(sys.argv[1]))
p = json.load(open(sys.argv[2]))
u = [c['u'] for f in t['frames'] for c in f]
assert len(u) == len(p['u']), (len(u), len(p['u']))
e = [a - b for a, b in zip(p['u'], u)]
rms, worst = math.sqrt(sum(x * x for x in e) / len(e)), max(abs(x) for x in e)
print('linescan: %d true crossings projected: rms %.4f px, worst %.4f px' % (len(e), rms, worst))
sys.exit(0 if rms < 0.005 and worst < 0.02 else 1)
PY
echo "[       OK ] linescan calibrate -> project, against the renderer's truth"
