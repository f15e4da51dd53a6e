#!/bin/sh
# Camera and wand calibration as a user chains the commands (issue 36, docs/camcal.md), each chain's
# exported files read by the next tool, the result checked against the renderer's truth:
#   rig_pose_ideal:   sphere rig-simulate -> sphere calibrate-camera -o DIR -> sphere ideal --camera
#                     DIR/<cam>.yaml --pose DIR/<cam>.pose.yaml on the held-out positions: every ideal
#                     point within 0.05 px of the truth's centre image (the session's held-out centres
#                     are 0.0083 and 0.0073 px rms, worst 0.015 px).
#   wand_stereo_opencv: sphere wand-simulate -> sphere calibrate-wand -o DIR -> DIR/cam0-cam1.stereo.yaml
#                     read by OpenCV (cv2.FileStorage: K1 D1 K2 D2 R T) -> cv2.stereoRectify: each true
#                     ball centre of the check frames, undistorted and rectified in both cameras, on the
#                     same row within 0.05 px (measured 0.037 px worst), and the pair triangulated
#                     (cv2.triangulatePoints) the bar's length within 0.02 mm (measured 0.0014 mm).
# Run from the repository root: BALLCAL (default build/test/ballcal), TMP (a scratch folder; default a new
# one under /tmp), PYTHON (default Debian's /usr/bin/python3, which has python3-opencv: make deps).
# Prints "[       OK ] name" or "[  FAILED  ] name" per chain; exits 1 when one failed. About 40 s with the
# sanitized build.
BALLCAL=${BALLCAL:-build/test/ballcal}
PYTHON=${PYTHON:-/usr/bin/python3}
if [ -z "$TMP" ]; then
    TMP=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-chain.XXXXXX") || exit 2
    trap 'rm -rf "$TMP"' EXIT INT TERM
fi
D=$TMP/camcal
rm -rf "$D"
mkdir -p "$D" || exit 2
fails=0
# chain NAME: runs the function NAME, its output into $D/NAME.log (shown when it fails)
chain() {
    if "$1" > "$D/$1.log" 2>&1; then
        echo "[       OK ] $1"
    else
        echo "[  FAILED  ] $1"
        sed 's/^/    /' "$D/$1.log" | tail -25
        fails=$((fails + 1))
    fi
}

rig_pose_ideal() {
    "$BALLCAL" sphere rig-simulate -o "$D/rig" --cameras 2 --positions 16 --heldout 6 || return 1
    "$BALLCAL" sphere calibrate-camera "$D/rig/rig.json" -o "$D/rig/cal" || return 1
    for cam in cam0 cam1; do
        # the held-out positions (truth only: not in the calibration) as sphere ideal reads them
        "$PYTHON" - "$D/rig/truth.json" "$cam" "$D/rig/held_$cam.csv" <<'EOF' || return 1
import json, sys
t = json.load(open(sys.argv[1]))
cam = [c for c in t["cameras"] if c["name"] == sys.argv[2]][0]
with open(sys.argv[3], "w") as f:
    f.write("x_mm,y_mm,z_mm\n")
    for h in cam["heldout"]:
        f.write("%.9f,%.9f,%.9f\n" % tuple(h["stage_mm"]))
EOF
        "$BALLCAL" sphere ideal "$D/rig/held_$cam.csv" --camera "$D/rig/cal/$cam.yaml" \
            --pose "$D/rig/cal/$cam.pose.yaml" -o "$D/rig/ideal_$cam.csv" || return 1
        "$PYTHON" - "$D/rig/truth.json" "$cam" "$D/rig/ideal_$cam.csv" <<'EOF' || return 1
import csv, json, math, sys
t = json.load(open(sys.argv[1]))
cam = [c for c in t["cameras"] if c["name"] == sys.argv[2]][0]
rows = list(csv.DictReader(open(sys.argv[3])))
assert len(rows) == len(cam["heldout"]) == 6, (len(rows), len(cam["heldout"]))
worst = max(math.hypot(float(r["u_ideal"]) - h["u"], float(r["v_ideal"]) - h["v"])
            for r, h in zip(rows, cam["heldout"]))
print("%s: %d held-out positions, worst %.4f px from the truth's centre images" % (sys.argv[2], len(rows), worst))
sys.exit(0 if worst < 0.05 else 1)
EOF
    done
}

wand_stereo_opencv() {
    "$BALLCAL" sphere wand-simulate -o "$D/wand" --cameras 2 --separation-deg 40 --frames 60 --heldout 6 \
        --width 640 --height 480 --f 700 --distance-mm 800 || return 1
    "$BALLCAL" sphere calibrate-wand "$D/wand/wand.json" -o "$D/wand/cal" || return 1
    "$PYTHON" - "$D/wand/cal/cam0-cam1.stereo.yaml" "$D/wand/truth.json" <<'EOF'
import json, sys
import cv2
import numpy as np
fs = cv2.FileStorage(sys.argv[1], cv2.FILE_STORAGE_READ)
assert fs.isOpened(), sys.argv[1]
K1, D1, K2, D2, R, T = (fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R", "T"))
for name, m, shape in (("K1", K1, (3, 3)), ("D1", D1, (1, 5)), ("K2", K2, (3, 3)), ("D2", D2, (1, 5)),
                       ("R", R, (3, 3)), ("T", T, (3, 1))):
    assert m is not None and m.shape == shape, (name, None if m is None else m.shape)
size = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
c1, c2 = fs.getNode("camera1").string(), fs.getNode("camera2").string()
R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(K1, D1, K2, D2, size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
t = json.load(open(sys.argv[2]))
rows, lengths, n = 0.0, 0.0, 0
for f in t["heldout"]:
    X = []
    for b in f["balls"]:
        a = cv2.undistortPoints(np.array([[b["proj"][c1]]]), K1, D1, R=R1, P=P1)[0, 0]
        c = cv2.undistortPoints(np.array([[b["proj"][c2]]]), K2, D2, R=R2, P=P2)[0, 0]
        rows = max(rows, abs(a[1] - c[1]))
        h = cv2.triangulatePoints(P1, P2, a.reshape(2, 1), c.reshape(2, 1))
        X.append((h[:3] / h[3]).ravel())
        n += 1
    lengths = max(lengths, abs(np.linalg.norm(X[0] - X[1]) - f["length_mm"]))
print("%d true ball centres of %d check frames, rectified: rows agree within %.4f px; the bar triangulated "
      "within %.4f mm of its length" % (n, len(t["heldout"]), rows, lengths))
sys.exit(0 if n == 12 and rows < 0.05 and lengths < 0.02 else 1)
EOF
}

chain rig_pose_ideal
chain wand_stereo_opencv
[ "$fails" -eq 0 ]
