#!/bin/sh
# make bench: figures, not pass/fail. Renders the benchmark frames
# (1392x1040, 10-14 spheres, 2 DN noise, 0.7 px blur), times the core's
# whole per-frame job beside the OpenCV pipeline on the same PGM frames,
# counts the core's instructions per frame with callgrind and estimates a
# 1.2 GHz Cortex-A53, runs the core bare metal on an emulated Cortex-M7 (instructions counted), times the end-to-end job a user runs (files to JSON) beside OpenCV from the same
# files, and --jobs 2, and a live fake camera at 100 fps, and prints the sim
# board's real-time headroom.
set -e
B=build/bin
D=build/bench
mkdir -p $D
# A loaded machine makes every timing below slower and wider: say so first (and again per table, by spread).
load=$(cut -d' ' -f1 /proc/loadavg)
if awk -v l="$load" -v n="$(nproc)" 'BEGIN { exit !(l > 0.25 * n) }'; then
    echo "bench: WARNING: load average $load on $(nproc) CPUs before the first timing: the machine is busy, the figures"
    echo "       below are slower and wider than on a quiet one"
fi
frames=""; truths=""; cams=""
i=0
for spec in "12 1500 0" "14 1500 0" "10 1200 -0.1" "13 1500 0" "11 900 -0.2" "14 1800 0"; do
    set -- $spec
    $B/ballcal sphere render --random $1 --fx $2 --k1 $3 --seed $((i + 40)) --radius-mm 15 --z-min 650 --z-max 1100 \
        -o $D/f$i.pgm --truth $D/f$i.json > /dev/null
    frames="$frames $D/f$i.pgm"; truths="$truths --truth $D/f$i.json"; cams="$cams --camera $D/f$i.camera.yaml"
    i=$((i + 1))
done
frames="$frames tests/data/povray/spheres_a.png"
truths="$truths --truth tests/data/povray/spheres_a.truth.json"
cams="$cams --camera tests/data/povray/spheres_a.camera.yaml"
echo "== per-frame job, one core: ballcal (find, outline, fit, exact correction) vs OpenCV 4.6"
echo "   (GaussianBlur 5x5, Canny 50/150, findContours, fitEllipse; cv::setNumThreads(1)); median of 30 runs"
$B/ballcal sphere bench $frames $truths $cams --reps 30
echo
echo "== end to end, as a user runs it: files to JSON Lines in one process, beside OpenCV from the same files"
echo "   the 6 rendered frames, 100 times over (600 files read from the page cache); per frame = (t(600) - t(1)) / 599,"
echo "   so the process start is left out; one CPU (taskset -c ${BENCH_CPU:-1}) unless --jobs says otherwise; median of 5 runs,"
echo "   spread = (slowest - fastest) / median; OpenCV outside ballcal's process (tools/bench/cv_loop.cpp, .py) and inside it"
# One-thread figures on one CPU, the same for every pipeline: on this virtual machine CPU 0 also takes the
# host's interrupts and ran 30-40 % slower than CPU 1 in some runs (BENCH_CPU picks another).
C=${BENCH_CPU:-1}
e2e=""
for k in $(seq 100); do e2e="$e2e $D/f0.pgm $D/f1.pgm $D/f2.pgm $D/f3.pgm $D/f4.pgm $D/f5.pgm"; done
# per_frame LABEL CPUS CMD...: ms per frame of CMD on the 600 files, from CMD on the first file alone; the
# word FILES in CMD stands for the files. Five runs of each: the median, and the spread (max - min) / median.
per_frame() {
    label=$1; cpus=$2; shift 2
    python3 - "$label" "$cpus" "$@" -- $e2e <<'PY'
import os, subprocess, sys, time
args = sys.argv[1:]
label, cpus = args[0], args[1]
cut = args.index("--")
cmd, files = args[2:cut], args[cut + 1:]
env = dict(os.environ)
while cmd and "=" in cmd[0] and not cmd[0].startswith("/"):  # VAR=value before the command
    k, v = cmd.pop(0).split("=", 1); env[k] = v
pre = ["taskset", "-c", cpus]
def run(fs):
    i = cmd.index("FILES")
    t0 = time.perf_counter()
    subprocess.run(pre + cmd[:i] + fs + cmd[i + 1:], check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0
one = sorted(run(files[:1]) for _ in range(5))[2]
many = sorted(run(files) for _ in range(5))
per = [(m - one) / (len(files) - 1) * 1000 for m in many]
print(f"{label}\t{per[2]:.3f}\t{(per[-1] - per[0]) / per[2] * 100:.0f}")
PY
}
TUNED="GLIBC_TUNABLES=glibc.malloc.mmap_threshold=268435456:glibc.malloc.trim_threshold=536870912"
{
    per_frame "ballcal sphere detect --json --jobs 1" $C $B/ballcal sphere detect FILES --camera $D/f0.camera.yaml --json --jobs 1
    per_frame "ballcal sphere detect --refine none --json --jobs 1 (the core's path)" $C $B/ballcal sphere detect FILES \
        --camera $D/f0.camera.yaml --refine none --json --jobs 1
    per_frame "ballcal sphere detect --json --jobs 2" 0,1 $B/ballcal sphere detect FILES --camera $D/f0.camera.yaml --json --jobs 2
    per_frame "OpenCV C++, as a user writes it (fresh Mats, allocator untouched)" $C $B/cv_loop FILES
    per_frame "OpenCV C++, buffers reused, allocator tuned (GLIBC_TUNABLES)" $C $TUNED $B/cv_loop --reuse FILES
    per_frame "OpenCV Python (cv2), as a user writes it" $C /usr/bin/python3 tools/bench/cv_loop.py FILES
    per_frame "OpenCV in ballcal's process (sphere opencv-baseline: its mallopt)" $C $B/ballcal sphere opencv-baseline FILES --json
    per_frame "the same with Sobel + Canny(dx, dy)" $C $B/ballcal sphere opencv-baseline FILES --fast --json
} > $D/e2e.tsv
# the core on the same frames with the same camera as the runs above (f0's, for all six)
taskset -c $C $B/ballcal sphere bench $D/f0.pgm $D/f1.pgm $D/f2.pgm $D/f3.pgm $D/f4.pgm $D/f5.pgm $(for k in 0 1 2 3 4 5; do
    echo --camera $D/f0.camera.yaml; done) --reps 30 --json 2>/dev/null | python3 -c "import json,sys; print(json.load(sys.stdin)['ballcal_ms'])" > $D/core_ms.txt
python3 - $D/e2e.tsv $D/core_ms.txt <<'PY'
import sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1])]
ms = {k: float(v) for k, v, _ in rows}
core = float(open(sys.argv[2]).read())
j1 = ms["ballcal sphere detect --json --jobs 1"]
j2 = ms["ballcal sphere detect --json --jobs 2"]
best = ms["OpenCV C++, buffers reused, allocator tuned (GLIBC_TUNABLES)"]
user = ms["OpenCV C++, as a user writes it (fresh Mats, allocator untouched)"]
print(f"   {'pipeline, files to results':<68} {'ms/frame':>9} {'spread':>7} {'frames/s':>9}")
for k, v, sp in rows:
    print(f"   {k:<68} {float(v):9.3f} {sp + ' %':>7} {1000 / float(v):9.0f}")
print(f"   {'the core alone (sphere bench: bc_detect_spheres, frames in memory)':<68} {core:9.3f} {'':>7} {1000 / core:9.0f}")
j0 = ms["ballcal sphere detect --refine none --json --jobs 1 (the core's path)"]
print(f"   end to end, one thread: {best / j1:.1f}x OpenCV's C++ loop at its best (target >= 10x), {user / j1:.1f}x the loop "
      f"a user writes; the core's path (--refine none): {best / j0:.1f}x and {user / j0:.1f}x")
print(f"   (--refine auto, the default, refines each flagged sphere photometrically: f4's six small spheres are imprecise)")
print(f"   --jobs 2: {j1 / j2:.2f}x the one-thread throughput (target >= 1.8x); files to JSON cost {j1 / core:.2f}x the core alone")
wide = [k for k, v, sp in rows if float(sp) > 20]
if wide:
    print(f"   WARNING: the spread over the five runs is above 20 % for {len(wide)} of {len(rows)} rows: the machine was busy; "
          "these figures are not to be compared")
PY
echo
echo "== Python: Detector.detect on frames in NumPy memory (the record as a dict) beside the core alone on the"
echo "   same memory in the same process (median of 200 each, one thread)"
PYTHONPATH=$(ls -d build/sim/python) taskset -c $C /usr/bin/python3 - $D <<'PY'
import sys, time
import numpy as np
import ballcal
d = sys.argv[1]
def pgm(p):
    data = open(p, "rb").read()
    i = data.index(b"255\n") + 4
    return np.frombuffer(data[i:], np.uint8).reshape(1040, 1392)
rat = []
for k in range(6):
    im = pgm(f"{d}/f{k}.pgm")
    det = ballcal.Detector(camera=f"{d}/f{k}.camera.yaml")
    core = det._core_ms(im, 200)
    t = []
    for _ in range(200):
        t0 = time.perf_counter(); det.detect(im); t.append(time.perf_counter() - t0)
    t.sort()
    py = t[100] * 1000
    rat.append(py / core)
    print(f"   f{k}.pgm: core {core:.3f} ms, Python detect {py:.3f} ms ({(py / core - 1) * 100:+.1f} %)")
print(f"   mean overhead of Python over the core: {(sum(rat) / len(rat) - 1) * 100:+.1f} % (target within 10 %)")
PY
echo
echo "== live: Aravis's fake camera at 100 fps, 1392 x 1040 Mono8 (the frame f0 injected), 300 frames measured as they arrive"
$B/ballcal sphere detect --device aravis:Fake_1 --inject $D/f0.pgm --camera $D/f0.camera.yaml --frames 300 --frame-rate 100 \
    --json 2> $D/live.json > $D/live.jsonl
python3 - $D/live.json <<'PY'
import json, sys
s = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
print(f"   {s['measured']} frames measured in {s['seconds']:.2f} s ({s['measured_fps']:.1f} fps), {s['dropped']} dropped, "
      f"{s['underruns']} stream underruns, {s['incomplete']} incomplete (target: every frame, 0 dropped)")
PY
echo
if command -v valgrind >/dev/null 2>&1; then
    echo
    echo "== instructions per frame (callgrind, inside bc_detect_spheres), frame f0"
    valgrind --tool=callgrind --callgrind-out-file=$D/cg.out --toggle-collect=bc_detect_spheres \
        $B/ballcal sphere bench $D/f0.pgm --camera $D/f0.camera.yaml --reps 1 > /dev/null 2>&1
    ir=$(sed -n 's/^summary: \([0-9]*\).*/\1/p' $D/cg.out)
    echo "$ir" | awk '{ per = $1 / 2; printf "core: %.2f M instructions per frame; on a 1.2 GHz Cortex-A53 at an assumed IPC of 0.8: %.2f ms per frame (%.0f%% of one core at 15 fps)\n", per / 1e6, per / 0.8 / 1.2e6, per / 0.8 / 1.2e9 * 15 * 100 }'
fi
echo
echo "== the core bare metal on an emulated Cortex-M7 (qemu-system-arm -M mps2-an500 -icount shift=0: instructions"
echo "   counted, one a nanosecond of virtual time), -Os, beside the same source on x86: the six frames above, a"
echo "   12-bit render of the same kind and the POV-Ray sample (tools/core_mcu_run.sh); frame rates at 600 MHz, CPI 1"
$B/ballcal sphere render --random 14 --fx 1500 --seed 46 --radius-mm 15 --z-min 650 --z-max 1100 --bits 12 \
    -o $D/f12bit.pgm --truth $D/f12bit.json > /dev/null
sh tools/core_mcu_run.sh $D/mcu $(for k in 0 1 2 3 4 5; do echo $D/f$k.pgm:$D/f$k.camera.yaml:$D/f$k.json; done) \
    $D/f12bit.pgm:$D/f12bit.camera.yaml:$D/f12bit.json \
    tests/data/povray/spheres_a.png:tests/data/povray/spheres_a.camera.yaml:tests/data/povray/spheres_a.truth.json | sed 's/^/   /'
echo
echo "== sim board real-time headroom (15 fps = 66.7 ms period)"
$B/ballcal-fw --frames 30 | sed 's/^/   /'
echo "   the whole board loop, as deployed: the stage triggers by itself at 15 Hz for 6 s (1392x1040, 12 spheres),"
echo "   the board captures, measures and streams every frame to the host over its link:"
S=build/bench/fw.sock
rm -f build/bench/flash.bin
$B/ballcal-fw --link unix:$S --flash build/bench/flash.bin --rate 15 --prewarm 2> build/bench/fw.log &
FW=$!
# the firmware is stopped however this script ends
trap 'kill -TERM $FW 2>/dev/null || true' EXIT
# Ready once it answers: the socket exists before --prewarm has rendered every stage position, which
# takes a few seconds on a busy machine (the link client gives up after 7 x 400 ms).
i=0
until $B/ballcal board info --device unix:$S > /dev/null 2>&1; do
    i=$((i + 1))
    if [ $i -gt 120 ]; then echo "bench: the sim firmware did not answer within 60 s (build/bench/fw.log)" >&2; exit 1; fi
    sleep 0.5
done
$B/ballcal board stream --device unix:$S --period-us 66667 --seconds 6 --json > build/bench/stream.jsonl
$B/ballcal board stats --device unix:$S --json > build/bench/stats.json
kill -TERM $FW
wait $FW || true
trap - EXIT
python3 - build/bench/stats.json build/bench/stream.jsonl <<'PY'
import json, sys
st = json.load(open(sys.argv[1]))
n = sum(1 for _ in open(sys.argv[2]))
mean, worst = st["mean_us"] / 1000, st["worst_us"] / 1000
print(f"   {n} frames streamed in 6 s; board: {st['triggers']} triggers, {st['frames']} measured, overruns {st['overruns']}, "
      f"busy triggers {st['busy_triggers']}, missed {st['missed_triggers']}, sequence gaps {st['seq_gaps']}; "
      f"core {mean:.2f} ms mean, {worst:.2f} ms worst: headroom {66.667 / mean:.0f}x mean, {66.667 / worst:.0f}x worst")
PY
echo
echo "== line-scan calibration, one core (taskset -c 0), 27 frames x 21 stripes, 2048 x 16 px each: the whole"
echo "   command (read the frames, stripes, features, linear solve, Ceres refinement, covariance); median of 5"
echo "   (OpenCV has no line-scan camera model to run beside it)"
rm -rf $D/linescan && $B/ballcal linescan simulate -o $D/linescan --end-distortion-px 5 > /dev/null
for set in tests/data/povray/linescan_a $D/linescan; do
    python3 - "$B/ballcal" "$set/frames.json" <<'PY'
import subprocess, sys, time
cmd = ["taskset", "-c", "0", sys.argv[1], "linescan", "calibrate", sys.argv[2], "--json"]
t = []
for _ in range(5):
    t0 = time.perf_counter(); subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL); t.append(time.perf_counter() - t0)
t.sort()
print(f"   {sys.argv[2]}: {t[2]:.3f} s median ({t[0]:.3f}..{t[-1]:.3f}); target < 0.5 s")
PY
done
