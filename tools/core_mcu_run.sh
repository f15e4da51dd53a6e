#!/bin/sh
# The core's per-frame job bare metal on an emulated Cortex-M7 beside the same source on x86 (issue 38).
#   sh tools/core_mcu_run.sh OUT FRAME[:CAMERA_YAML[:TRUTH_JSON]] ...
# Each frame (PGM, or PNG/TIFF converted to PGM at the bits its truth's scene states, else at those its
# samples need, as ballcal reads it; a frame path cannot hold ':', OUT no space) is detected by
# build/cortex-m7/core_run.elf under qemu-system-arm -M mps2-an500 -icount shift=0 (one instruction a
# nanosecond of virtual time, counted on the board's dual timer), one qemu run a frame, and by
# build/cortex-m7/core_run_x86; every field of every result must be identical. With a camera (OpenCV
# FileStorage YAML, OpenCV's five coefficients at most, its ranges those the core takes: ballcal's own) the
# exact correction and the 3D centre run too, for the truth's first sphere radius. Prints for each frame
#   core-mcu: run NAME WxH B-bit, N spheres: I instructions (P % the blob pass), stack S B, identical to x86
# (or names what differs; a frame the core could not take whole, its label table full or spheres dropped,
# says so), after the instruction count's check against a loop of known length, and writes OUT/core_mcu.json.
# Exits 1 when any frame differs, cannot be run, or the count check fails. MCU_HZ (default 600 MHz) and
# MCU_CPI (default 1.0) give the frame-rate column.
set -e
OUT=$1
shift
B=build/cortex-m7
case "$OUT" in *[\ @,:]*) echo "core-mcu: FAIL: the output directory '$OUT' holds a space, '@', ',' or ':' (qemu's and the harness's separators)"; exit 1;; esac
mkdir -p "$OUT"
rm -f "$OUT/core_mcu.json" "$OUT"/*.mcu.txt "$OUT"/*.x86.txt "$OUT/frames.txt"
i=0
for spec in "$@"; do
    i=$((i + 1))
    /usr/bin/python3 - "$OUT" "$spec" "$i" >> "$OUT/frames.txt" <<'PY' || exit 1
import json, os, sys
import cv2
out, spec, idx = sys.argv[1], sys.argv[2], int(sys.argv[3])
def fail(what):
    sys.exit(f"core-mcu: FAIL: {what}")
parts = spec.split(":")
if len(parts) > 3:
    fail(f"'{spec}': FRAME[:CAMERA[:TRUTH]] (a frame path cannot hold ':')")
frame, cam, truth = parts[0], parts[1] if len(parts) > 1 else "", parts[2] if len(parts) > 2 else ""
base = os.path.splitext(os.path.basename(frame))[0]
name = os.path.basename(os.path.dirname(frame)) if base == "frame" else base  # tests/data/povray/X/frame.png: X
name = "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "frame"
tag = f"{idx:02d}_{name}"  # unique: two frames of one name are two rows
t = {}
if truth:
    try:
        t = json.load(open(truth))
    except (OSError, ValueError) as e:
        fail(f"{truth}: cannot read the truth JSON ({e})")
img = cv2.imread(frame, cv2.IMREAD_UNCHANGED)
if img is None:
    fail(f"{frame}: not an image OpenCV reads")
if img.ndim == 3:
    img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
if img.dtype not in ("uint8", "uint16"):
    fail(f"{frame}: {img.dtype} samples (8 or 16-bit expected)")
h, w = img.shape
if w < 8 or h < 8 or w > 8192 or h > 8192:
    fail(f"{frame}: {w}x{h}: the core takes 8..8192 px a side")
pgm = os.path.join(out, tag + ".pgm")
need = max(9, int(img.max()).bit_length()) if img.dtype == "uint16" else 8
stated = (t.get("scene") or {}).get("bits") if isinstance(t.get("scene"), dict) else None
if stated is not None:
    # the bits the truth's scene states (a 12-bit scene whose samples stay below 2048 is 12-bit)
    if img.dtype == "uint8" and stated != 8 or img.dtype == "uint16" and not (need <= stated <= 16):
        fail(f"{truth}: its scene states {stated} bits, but {frame}'s samples need {need}"
             f"{' (8-bit storage)' if img.dtype == 'uint8' else ''}")
    bits = stated
else:
    bits = need
with open(pgm, "wb") as f:
    f.write(b"P5\n%d %d\n%d\n" % (w, h, (1 << bits) - 1))
    f.write(img.tobytes() if bits == 8 else img.astype(">u2").tobytes())
arg = pgm
if cam:
    if not os.path.isfile(cam):
        fail(f"{cam}: no such camera file")
    try:
        fs = cv2.FileStorage(cam, cv2.FILE_STORAGE_READ)
        K, Dn = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
        iw, ih = fs.getNode("image_width"), fs.getNode("image_height")
        iw, ih = (int(iw.real()) if not iw.empty() else 0), (int(ih.real()) if not ih.empty() else 0)
    except (cv2.error, SystemError) as e:
        why = e.__cause__ if isinstance(e, SystemError) and e.__cause__ else e
        fail(f"{cam}: not an OpenCV FileStorage camera ({str(why).strip().splitlines()[-1]})")
    if K is None or K.shape != (3, 3):
        fail(f"{cam}: no 3x3 camera_matrix")
    D = [] if Dn is None else [float(d) for d in Dn.ravel()]
    if len(D) > 5 and any(D[5:]):
        fail(f"{cam}: distortion coefficients beyond k3 (k4..) are not the core's model (OpenCV's five)")
    D = (D + [0.0] * 5)[:5]
    if iw and ih and (iw, ih) != (w, h):
        fail(f"{cam}: a camera of {iw}x{ih} px for {frame}, which is {w}x{h}")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not (16 <= fx <= 32767 and 16 <= fy <= 32767):
        fail(f"{cam}: focal length {fx:g}, {fy:g} px outside the core's 16..32767")
    if not (-32768 < cx < 32768 and -32768 < cy < 32768):
        fail(f"{cam}: principal point ({cx:g}, {cy:g}) outside the core's Q16 range")
    if any(abs(d) >= 8 for d in D):
        fail(f"{cam}: a distortion coefficient outside the core's +-8 ({', '.join(f'{d:g}' for d in D)})")
    r = 0.0
    s = t.get("spheres") or (t.get("scene") or {}).get("spheres") or []
    if s:
        r = s[0].get("radius", 0.0) if isinstance(s[0], dict) else (s[0][3] if len(s[0]) > 3 else 0.0)
    if not 0 <= r < 32768:
        fail(f"{truth}: sphere radius {r:g} mm outside the core's Q16 range")
    q16 = lambda v: str(int(round(v * 65536)))
    q28 = lambda v: str(int(round(v * (1 << 28))))
    arg += "@" + ",".join([q16(fx), q16(fy), q16(cx), q16(cy)] + [q28(d) for d in D] + [q16(r)])
print(tag, arg)
PY
done
# The count check once, then one qemu run and one x86 run a frame (a frame that fails is that frame's row).
timeout 120 qemu-system-arm -M mps2-an500 -nographic -monitor none -serial none -icount shift=0 \
    -semihosting-config enable=on,target=native,arg=core_run,arg=--count-check -kernel $B/core_run.elf \
    2> "$OUT/count.txt" > /dev/null || true
while read -r tag arg; do
    # (a comma inside one of qemu's option values is written twice)
    timeout 600 qemu-system-arm -M mps2-an500 -nographic -monitor none -serial none -icount shift=0 \
        -semihosting-config "enable=on,target=native,arg=core_run,arg=$(echo "$arg" | sed 's/,/,,/g')" \
        -kernel $B/core_run.elf 2> "$OUT/$tag.mcu.txt" > /dev/null || echo "error qemu: exit $?" >> "$OUT/$tag.mcu.txt"
    timeout 600 $B/core_run_x86 "$arg" > "$OUT/$tag.x86.txt" 2>&1 || echo "error x86: exit $?" >> "$OUT/$tag.x86.txt"
done < "$OUT/frames.txt"
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
hz, cpi = float(os.environ.get("MCU_HZ", 600e6)), float(os.environ.get("MCU_CPI", 1.0))
def parse(path):
    r = {"lines": [], "errors": [], "frame": None, "measure": None}
    for line in open(path):
        w = line.split()
        if not w: continue
        if w[0] == "frame": r["frame"] = dict(zip(w[2::2], map(int, w[3::2]))); r["lines"].append(line)
        elif w[0] == "sphere": r["lines"].append(line)
        elif w[0] == "measure": r["measure"] = dict(zip(w[2::2], map(int, w[3::2])))
        elif w[0].startswith("error"): r["errors"].append(line.strip())
    return r
check = [l for l in open(f"{out}/count.txt") if l.startswith("count-check")]
got = int(check[0].split()[-1]) if check else -1
bad = got != 2000000
if bad:
    print(f"core-mcu: FAIL: the count check counted {got:,} instructions for a loop of 2,000,000: qemu is not "
          "counting one instruction a nanosecond (-icount shift=0); no figures are given")
    sys.exit(1)
print(f"core-mcu: count check: a loop of 2,000,000 instructions counted {got:,}")
rows = []
for line in open(f"{out}/frames.txt"):
    tag, arg = line.split()
    short = tag.split("_", 1)[1]
    a, b = parse(f"{out}/{tag}.mcu.txt"), parse(f"{out}/{tag}.x86.txt")
    if a["errors"] or b["errors"] or not a["frame"] or not a["measure"]:
        bad = True
        print(f"core-mcu: run {short}: FAIL: " + "; ".join(a["errors"] + b["errors"] or ["no result"]))
        continue
    f, m = a["frame"], a["measure"]
    if a["lines"] == b["lines"]:
        same = "identical to x86"
    else:
        bad = True
        diff = [i for i in range(max(len(a["lines"]), len(b["lines"])))
                if i >= len(a["lines"]) or i >= len(b["lines"]) or a["lines"][i] != b["lines"][i]]
        first = a["lines"][diff[0]].split()[:2] if diff[0] < len(a["lines"]) else ["a", "missing line"]
        same = f"DIFFERS from x86 in {len(diff)} of {max(len(a['lines']), len(b['lines']))} lines, first: {' '.join(first)}"
    n = m["instructions"]
    notes = []
    if f["overflow"]: notes.append("its label table filled (a frame too busy for the board's 2048 labels)")
    if f["dropped"]: notes.append(f"{f['dropped']} blobs dropped beyond the 64 spheres reported")
    print(f"core-mcu: run {short} {f['w']}x{f['h']} {f['bits']}-bit, {f['count']} sphere{'s' if f['count'] != 1 else ''}: "
          f"{n:,} instructions ({m['blob_pass'] / max(1, n) * 100:.0f} % the blob pass), stack {m['stack']} B, {same}"
          + ("; NOTE: " + "; ".join(notes) if notes else ""))
    rows.append({"frame": short, "width": f["w"], "height": f["h"], "bits": f["bits"], "spheres": f["count"],
                 "dropped": f["dropped"], "label_overflow": bool(f["overflow"]),
                 "instructions": n, "blob_pass_instructions": m["blob_pass"], "stack_bytes": m["stack"],
                 "workspace_bytes": m["workspace"], "identical": a["lines"] == b["lines"],
                 "fps": hz / (n * cpi), "ms": n * cpi / hz * 1e3})
if rows:
    print(f"core-mcu: workspace (bc_workspace + bc_result) {rows[0]['workspace_bytes']:,} B; at {hz / 1e6:.0f} MHz and "
          f"CPI {cpi:g}: " + ", ".join(f"{r['frame']} {r['ms']:.1f} ms ({r['fps']:.0f} fps)" for r in rows))
json.dump({"count_check": got, "mhz": hz / 1e6, "cpi": cpi, "frames": rows}, open(f"{out}/core_mcu.json", "w"), indent=1)
sys.exit(1 if bad else 0)
PY
