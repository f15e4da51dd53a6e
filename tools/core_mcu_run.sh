#!/bin/sh
# The core's per-frame job bare metal on an emulated Cortex-M7 beside the same source on x86 (issue 38).
#   sh tools/core_mcu_run.sh OUT FRAME[:CAMERA_YAML[:TRUTH_JSON]] ...
# Each frame (PGM, or PNG converted to PGM at the bits its truth's scene states, else at those its samples
# need, as ballcal reads it) is detected by
# build/cortex-m7/core_run.elf under qemu-system-arm -M mps2-an500 -icount shift=0 (one instruction a
# nanosecond of virtual time, counted on the board's dual timer) and by build/cortex-m7/core_run_x86; every
# field of every result must be identical. With a camera (OpenCV FileStorage YAML) the exact correction and
# the 3D centre run too, for the truth's first sphere radius. Prints for each frame
#   core-mcu: run NAME WxH: N instructions, stack S B, identical to x86
# (or names what differs, and exits 1), the instruction count's check against a loop of known length, and
# writes OUT/core_mcu.json. MCU_HZ (default 600 MHz) and MCU_CPI (default 1.0) give the frame-rate column.
set -e
OUT=$1
shift
B=build/cortex-m7
mkdir -p "$OUT"
args=""
for spec in "$@"; do
    args="$args $(/usr/bin/python3 - "$OUT" "$spec" <<'PY'
import json, os, sys
import cv2
out, spec = sys.argv[1], sys.argv[2]
parts = spec.split(":")
frame, cam, truth = parts[0], parts[1] if len(parts) > 1 else "", parts[2] if len(parts) > 2 else ""
base = os.path.splitext(os.path.basename(frame))[0]
name = os.path.basename(os.path.dirname(frame)) if base == "frame" else base  # tests/data/povray/X/frame.png: X
img = cv2.imread(frame, cv2.IMREAD_UNCHANGED)
t = json.load(open(truth)) if truth else {}
if img is None or img.ndim != 2:
    sys.exit(f"core_mcu_run: {frame}: not a grey image OpenCV reads")
pgm = os.path.join(out, name + ".pgm")
if img.dtype == "uint8":
    cv2.imwrite(pgm, img)
else:
    # maxval 2^bits - 1: the bits the truth's scene states (a 12-bit scene whose samples stay below 2048 is
    # 12-bit), else those the samples need (at least 9), which is what ballcal's reader infers from a PNG
    bits = t.get("scene", {}).get("bits") or max(9, int(img.max()).bit_length())
    h, w = img.shape
    with open(pgm, "wb") as f:
        f.write(b"P5\n%d %d\n%d\n" % (w, h, (1 << bits) - 1))
        f.write(img.astype(">u2").tobytes())
if not cam:
    print(pgm); sys.exit()
fs = cv2.FileStorage(cam, cv2.FILE_STORAGE_READ)
K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat().ravel()
D = list(D) + [0.0] * (5 - len(D))
r = 0.0
if t:
    s = t.get("spheres") or t.get("scene", {}).get("spheres") or []
    if s:
        r = s[0]["radius"] if isinstance(s[0], dict) else s[0][3]
q16 = lambda v: str(int(round(v * 65536)))
q28 = lambda v: str(int(round(v * (1 << 28))))
vals = [q16(K[0, 0]), q16(K[1, 1]), q16(K[0, 2]), q16(K[1, 2])] + [q28(d) for d in D[:5]] + [q16(r)]
print(pgm + "@" + ",".join(vals))
PY
)"
done
# shellcheck disable=SC2086
# (a comma inside one of qemu's option values is written twice)
qemu-system-arm -M mps2-an500 -nographic -monitor none -serial none -icount shift=0 \
    -semihosting-config enable=on,target=native,arg=core_run,arg=--count-check$(for a in $args; do printf ',arg=%s' "$(echo "$a" | sed 's/,/,,/g')"; done) \
    -kernel $B/core_run.elf 2> "$OUT/mcu.txt" > "$OUT/mcu.stdout" || { cat "$OUT/mcu.txt"; echo "core-mcu: FAIL: the Cortex-M7 run stopped"; exit 1; }
# shellcheck disable=SC2086
$B/core_run_x86 --count-check $args > "$OUT/x86.txt" || { cat "$OUT/x86.txt"; echo "core-mcu: FAIL: the x86 run stopped"; exit 1; }
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
hz, cpi = float(os.environ.get("MCU_HZ", 600e6)), float(os.environ.get("MCU_CPI", 1.0))
def frames(path):
    res, cur, check = {}, None, None
    for line in open(path):
        w = line.split()
        if not w: continue
        if w[0] == "count-check": check = line
        elif w[0] == "frame": cur = w[1].split("@")[0]; res[cur] = {"lines": [line], "frame": w}
        elif w[0] == "sphere": res[cur]["lines"].append(line)
        elif w[0] == "measure": res[w[1].split("@")[0]]["measure"] = dict(zip(w[2::2], map(int, w[3::2])))
        elif w[0] == "error": sys.exit("core-mcu: FAIL: " + line.strip())
    return res, check
mcu, check = frames(f"{out}/mcu.txt")
x86, _ = frames(f"{out}/x86.txt")
got = int(check.split()[-1])
print(f"core-mcu: count check: a loop of 2,000,000 instructions counted {got:,}")
bad = got != 2000000
rows = []
for name, r in mcu.items():
    f = dict(zip(r["frame"][2::2], map(int, r["frame"][3::2])))
    m = r["measure"]
    short = os.path.splitext(os.path.basename(name))[0]
    if name not in x86:
        print(f"core-mcu: run {short}: missing from the x86 run"); bad = True; continue
    a, b = r["lines"], x86[name]["lines"]
    if a == b:
        same = "identical to x86"
    else:
        bad = True
        diff = [i for i in range(max(len(a), len(b))) if i >= len(a) or i >= len(b) or a[i] != b[i]]
        same = f"DIFFERS from x86 in {len(diff)} of {max(len(a), len(b))} lines, first: " + \
            (a[diff[0]].split()[0] + " " + a[diff[0]].split()[1] if diff[0] < len(a) else "a missing line")
    n = m["instructions"]
    print(f"core-mcu: run {short} {f['w']}x{f['h']} {f['bits']}-bit, {f['count']} sphere{'s' if f['count'] != 1 else ''}: {n:,} instructions "
          f"({m['blob_pass'] / n * 100:.0f} % the blob pass), stack {m['stack']} B, {same}")
    rows.append({"frame": short, "width": f["w"], "height": f["h"], "bits": f["bits"], "spheres": f["count"],
                 "instructions": n, "blob_pass_instructions": m["blob_pass"], "stack_bytes": m["stack"], "workspace_bytes": m["workspace"],
                 "identical": a == b, "fps": hz / (n * cpi), "ms": n * cpi / hz * 1e3})
ws = rows[0]["workspace_bytes"] if rows else 0
print(f"core-mcu: workspace (bc_workspace + bc_result) {ws:,} B; at {hz / 1e6:.0f} MHz and CPI {cpi:g}: " +
      ", ".join(f"{r['frame']} {r['ms']:.1f} ms ({r['fps']:.0f} fps)" for r in rows))
json.dump({"count_check": got, "mhz": hz / 1e6, "cpi": cpi, "frames": rows}, open(f"{out}/core_mcu.json", "w"), indent=1)
sys.exit(1 if bad else 0)
PY
