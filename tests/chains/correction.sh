#!/bin/sh
# Gu 2012's workflow as docs/correction.md writes it, each step reading the file the last one wrote, then the
# board: fit-correction -> detect --params -> board flash -> board read -> detect --params (the read-back)
# -> board trigger. Checked against the ideal points (the truth of workflow-demo's renders), not residuals.
B=$BALLCAL
T=$TMP
ok() { echo "[       OK ] $1"; }
# rms of detect records' centres (field u,v or ellipse.cx,cy) against an ideal-points CSV, one sphere a frame
rms() { python3 - "$@" << 'PY'
import json, math, sys
recs = [json.loads(l) for l in open(sys.argv[1])]
ideal = [l.strip().split(',') for l in open(sys.argv[2]) if l.strip() and not l.startswith('u_')]
field = sys.argv[3]
assert len(recs) == len(ideal), (len(recs), len(ideal))
s = 0
for r, i in zip(recs, ideal):
    sp = [x for x in r['spheres'] if not x['flags'] or x['flags'] == ['occluded']]
    assert len(sp) == 1, r['image']
    c = sp[0] if field == 'centre' else sp[0]['ellipse']
    u, v = (c['u'], c['v']) if field == 'centre' else (c['cx'], c['cy'])
    s += (u - float(i[0])) ** 2 + (v - float(i[1])) ** 2
print('%.5f' % math.sqrt(s / len(recs)))
PY
}
below() { python3 -c "import sys; sys.exit(0 if float('$1') < float('$2') else 1)" || {
    echo "[  FAILED  ] $3: $1 is not below $2"; exit 1; }; }

# 1. the bench: frames, camera, pose, stage positions
$B sphere workflow-demo --out $T/wf > /dev/null
# 2. ideal points of the calibration and the test positions
$B sphere ideal $T/wf/positions_cal.csv --camera $T/wf/camera.yaml --pose $T/wf/pose.yaml -o $T/ideal_cal.csv
$B sphere ideal $T/wf/positions_test.csv --camera $T/wf/camera.yaml --pose $T/wf/pose.yaml -o $T/ideal_test.csv
# 3. measured ellipse centres, paired with the ideal points (one sphere a frame, in the positions' order)
$B sphere detect $T/wf/frames/cal_*.pgm --correction none --json > $T/cal.jsonl
python3 - $T/cal.jsonl $T/ideal_cal.csv > $T/pairs.csv << 'PY'
import json, sys
recs = [json.loads(l) for l in open(sys.argv[1])]
ideal = [l.strip() for l in open(sys.argv[2]) if l.strip() and not l.startswith('u_')]
print('u_ideal,v_ideal,u_measured,v_measured')
for r, i in zip(recs, ideal):
    e = r['spheres'][0]['ellipse']
    print('%s,%.6f,%.6f' % (i, e['cx'], e['cy']))
PY
# 4. the fit: PARAMS.json is the board's parameter file, the report goes beside it
$B sphere fit-correction $T/pairs.csv --camera $T/wf/camera.yaml -o $T/PARAMS.json --report $T/fit.json > $T/fit.txt
python3 -c "
import json; p = json.load(open('$T/PARAMS.json')); r = json.load(open('$T/fit.json'))
assert p['correction'] == 'poly' and 'fit' not in p and p['camera']['width'] == 1392, p
assert r['points'] == 20 and r['loo_rms_px'] < 0.05, r"
ok "fit-correction writes a board parameter file and its report apart"
# 5. detect --params PARAMS.json: the file's correction (poly), against the test positions' truth
$B sphere detect $T/wf/frames/test_*.pgm --params $T/PARAMS.json --json > $T/test_poly.jsonl
none=$(rms $T/test_poly.jsonl $T/ideal_test.csv ellipse)
poly=$(rms $T/test_poly.jsonl $T/ideal_test.csv centre)
echo "test positions: uncorrected $none px, poly $poly px"
below "$poly" 0.06 "poly from PARAMS.json"
below "$poly" "$(python3 -c "print($none / 3)")" "poly against uncorrected"
# the file says which correction: exact and none are obeyed too
sed 's/"correction": "poly"/"correction": "exact"/' $T/PARAMS.json > $T/PARAMS_exact.json
sed 's/"correction": "poly"/"correction": "none"/' $T/PARAMS.json > $T/PARAMS_none.json
$B sphere detect $T/wf/frames/test_*.pgm --params $T/PARAMS_exact.json --json > $T/test_exact.jsonl
$B sphere detect $T/wf/frames/test_*.pgm --params $T/PARAMS_none.json --json > $T/test_none.jsonl
exact=$(rms $T/test_exact.jsonl $T/ideal_test.csv centre)
plain=$(rms $T/test_none.jsonl $T/ideal_test.csv centre)
echo "the file's correction: exact $exact px, none $plain px"
below "$exact" 0.01 "exact from PARAMS.json"
python3 -c "import sys; sys.exit(0 if abs($plain - $none) < 1e-4 else 1)" ||
    { echo "[  FAILED  ] none from PARAMS.json: $plain px, not the ellipse centres' $none"; exit 1; }
ok "detect --params obeys the file's correction (poly $poly, exact $exact, none $plain px)"

# the robust fit keeps good pairs however many there are: the 20 and each one of the 12 test pairs, and
# 10 random subsets of 11-32 of them, with no pair left out
python3 - $T/test_poly.jsonl $T/ideal_test.csv > $T/pairs_test.csv << 'PY'
import json, sys
recs = [json.loads(l) for l in open(sys.argv[1])]
ideal = [l.strip() for l in open(sys.argv[2]) if l.strip() and not l.startswith('u_')]
for r, i in zip(recs, ideal):
    e = r['spheres'][0]['ellipse']
    print('%s,%.6f,%.6f' % (i, e['cx'], e['cy']))
PY
n=0
while read -r row; do
    n=$((n + 1))
    { cat $T/pairs.csv; echo "$row"; } > $T/p21.csv
    $B sphere fit-correction $T/p21.csv --camera $T/wf/camera.yaml -o $T/p21.json > $T/p21.out 2>&1 ||
        { echo "[  FAILED  ] 20 pairs and test pair $n refused"; cat $T/p21.out; exit 1; }
    ! grep -q 'left out of the fit' $T/p21.out || { echo "[  FAILED  ] 20 pairs and test pair $n: a good pair left out"; cat $T/p21.out; exit 1; }
done < $T/pairs_test.csv
for s in 1 2 3 4; do
    python3 -c "
import random, sys; random.seed($s)
rows = open('$T/pairs.csv').read().split(chr(10))[1:] + open('$T/pairs_test.csv').read().split(chr(10))
rows = [r for r in rows if r]
print('u_ideal,v_ideal,u_measured,v_measured'); print(chr(10).join(random.sample(rows, random.randint(11, 32))))" > $T/ps.csv
    $B sphere fit-correction $T/ps.csv --camera $T/wf/camera.yaml -o $T/ps.json > $T/ps.out 2>&1 ||
        { echo "[  FAILED  ] random subset $s refused"; cat $T/ps.out; exit 1; }
    ! grep -q 'left out of the fit' $T/ps.out || { echo "[  FAILED  ] random subset $s: a good pair left out"; cat $T/ps.out; exit 1; }
done
ok "fit-correction keeps every good pair of 16 sets of 11-32"
# the columns swapped, --report on -o, a base that said exact
awk -F, 'NR == 1 { print; next } { print $3 "," $4 "," $1 "," $2 }' $T/pairs.csv > $T/swapped.csv
if $B sphere fit-correction $T/swapped.csv --camera $T/wf/camera.yaml -o $T/sw.json 2> $T/sw.err; then
    echo "[  FAILED  ] swapped columns fitted"; exit 1; fi
grep -q "swapped.csv: in 20 of 20 pairs the measured centre lies nearer the principal point" $T/sw.err
[ ! -e $T/sw.json ]
if $B sphere fit-correction $T/pairs.csv --camera $T/wf/camera.yaml -o $T/same.json --report $T/same.json 2> $T/same.err
then echo "[  FAILED  ] --report on -o accepted"; exit 1; fi
grep -q "name the same file" $T/same.err
if $B sphere fit-correction $T/pairs.csv --camera $T/wf/camera.yaml -o $T/P3.json --report $T/nodir/fit.json 2> /dev/null
then echo "[  FAILED  ] a report into a missing folder accepted"; exit 1; fi
[ ! -e $T/P3.json ] || { echo "[  FAILED  ] PARAMS written though the report could not be"; exit 1; }
$B sphere fit-correction $T/pairs.csv --base $T/PARAMS_exact.json -o $T/Pb.json > $T/Pb.out
grep -q '"correction": "poly"' $T/Pb.json && grep -q "said exact" $T/Pb.out
ok "fit-correction refuses swapped columns and --report on -o, writes nothing on a failed check, sets poly over a base"

# 6. the board: flash what fit-correction wrote, read it back, measure with the read-back
$BALLCAL_FW --link unix:$T/b.sock --flash $T/flash.bin --scene boards/sim/scenes/stage_session.json &
FW=$!
trap 'kill -TERM $FW 2> /dev/null || true' EXIT
i=0
until $B board info --device unix:$T/b.sock --json > $T/info.json 2> /dev/null; do
    i=$((i + 1)); [ $i -lt 100 ] || { echo "[  FAILED  ] board: the sim firmware did not start"; exit 1; }
    sleep 0.1
done
python3 -c "
import json; i = json.load(open('$T/info.json'))
assert i['factory_defaults'] and i['slot_errors'] == ['empty', 'empty'], i"
ok "a fresh board says its slots are empty"
$B board flash $T/PARAMS.json --device unix:$T/b.sock
$B board read --device unix:$T/b.sock -o $T/READ.json > /dev/null
python3 - $T/PARAMS.json $T/READ.json << 'PY'
import json, sys
a, b = (json.load(open(f)) for f in sys.argv[1:3])
assert a['correction'] == b['correction'] == 'poly'
for k in ('a', 'b'):
    for x, y in zip(a['poly'][k], b['poly'][k]):
        assert abs(x - y) <= 1e-4 * abs(x) + 2e-5, (k, x, y)
for k in ('fx', 'fy', 'cx', 'cy', 'width', 'height'):
    assert abs(a['camera'][k] - b['camera'][k]) < 2e-5, k
PY
$B sphere detect $T/wf/frames/test_*.pgm --params $T/READ.json --json > $T/test_read.jsonl
python3 - $T/test_poly.jsonl $T/test_read.jsonl << 'PY'
import json, sys
for la, lb in zip(*(open(f) for f in sys.argv[1:3])):
    a, b = json.loads(la)['spheres'][0], json.loads(lb)['spheres'][0]
    assert abs(a['u'] - b['u']) < 2e-3 and abs(a['v'] - b['v']) < 2e-3, (a['u'], b['u'], a['v'], b['v'])
PY
# the read-back goes onto the board again (board read writes the sensor's size beside the camera)
$B board flash $T/READ.json --device unix:$T/b.sock > /dev/null
$B board trigger --device unix:$T/b.sock --json > $T/trig.json
python3 -c "
import json; r = json.load(open('$T/trig.json'))
assert r['spheres'] and r['correction'] == 'poly', r"
ok "fit-correction -> board flash -> board read -> detect --params and board flash again"
# a camera without its size is not flashed
python3 -c "
import json; p = json.load(open('$T/PARAMS.json')); del p['camera']['width']; del p['camera']['height']
json.dump(p, open('$T/nosize.json', 'w'))"
if $B board flash $T/nosize.json --device unix:$T/b.sock 2> $T/nosize.err; then
    echo "[  FAILED  ] a camera without its size was flashed"; exit 1
fi
grep -q "nosize.json: its camera has no image size" $T/nosize.err
ok "board flash refuses a camera without its size"
kill -TERM $FW
wait $FW
trap - EXIT
