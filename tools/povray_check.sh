#!/bin/sh
# make povray-check: ballcal on sphere scenes, bench cases, line-scan sets and a wand session it has never
# seen, ray-traced by POV-Ray (line-scan sets, the wand session and bench cases after the sphere scenes).
#
# Each scene is new (tools/povray/pov_spheres.cpp: random spheres, the largest ones in corners,
# POV-Ray at 3x resolution with 3x3 antialiasing, then OpenCV for distortion, blur and noise),
# and its truth is the pinhole projection of the sphere centres. ballcal detects every frame in
# exact mode with the scene's camera YAML twice: as a user does (`sphere detect --camera`, the host's
# default `--refine auto`) and the board's core alone (`--refine none`); `ballcal sphere score` compares
# with the truth, and `ballcal sphere bench` gives the OpenCV pipeline's error on the same frame beside it.
#
# A scene passes when, on the default path, every true sphere is found with a trusted centre, there is no
# extra detection, and the centre RMS and worst error are within the scene's limits; and when the core
# detects every sphere, no centre it trusts is more than 0.02 px off (its promise: docs/core.md) and none
# it flags `imprecise` alone is beyond 5 of its stated 1 sigma. A line-scan set passes when
# `ballcal linescan calibrate` gives f, u0 and the projection of the true crossings within its
# limits (`ballcal linescan score`). Exit 1 if any scene or set fails.
# Results: build/povray/summary.md (the table printed) and build/povray/summary.json.
# POVRAY_ONLY=scenes|linescan|wand|bench runs one section alone (POVRAY_ONLY=wand make povray-check) and
# keeps the other sections' last results; any other value runs none and summarises what the last runs left.
set -e
want() { [ -z "$POVRAY_ONLY" ] || [ "$POVRAY_ONLY" = "$1" ]; }
B=build/bin
D=build/povray
mkdir -p $D
touch $D/results.txt $D/ls_results.txt $D/bench_results.txt # a section never run: an empty table
want scenes && : > $D/results.txt
# name | seed | limits: rms worst (px) | pov_spheres options
cat > $D/scenes.txt <<'EOF'
flat-1392|11|0.010 0.020|
flat-1280|12|0.010 0.020|--width 1280 --height 1024 --noise 1
flat-f1200|13|0.010 0.020|--f 1200 --noise 2
distorted|14|0.010 0.020|--dist -0.12 0.05 0.0005 -0.0003 0 --noise 2
distorted-strong|15|0.010 0.020|--f 900 --dist -0.25 0.08 0 0 0 --r-max-px 30
16-bit|16|0.010 0.020|--bits 16 --noise 1
small-6-12px|17|0.020 0.040|--r-min-px 6 --r-max-px 12 --corners 0
dark-on-bright|18|0.010 0.020|--bg 200 --fg 40
low-contrast|19|0.015 0.030|--bg 60 --fg 120 --noise 2
EOF
n=$(wc -l < $D/scenes.txt)
i=0
want scenes || : > $D/scenes.txt
while IFS='|' read -r name seed limits opts; do
    i=$((i + 1))
    S=$D/$name
    rm -rf "$S"
    printf '[%d/%d] %-18s rendering...\n' $i $n "$name"
    # shellcheck disable=SC2086 # opts is a word list
    $B/pov_spheres -o "$S" --seed "$seed" $opts > /dev/null
    $B/ballcal sphere detect "$S/frame.png" --camera "$S/camera.yaml" --json > "$S/detect.jsonl"
    $B/ballcal sphere score "$S/detect.jsonl" --truth "$S/truth.json" --json > "$S/score.json"
    $B/ballcal sphere detect "$S/frame.png" --camera "$S/camera.yaml" --refine none --json > "$S/core.jsonl"
    $B/ballcal sphere bench "$S/frame.png" --truth "$S/truth.json" --camera "$S/camera.yaml" --reps 1 --json |
        tail -1 > "$S/bench.json"
    echo "$name|$limits|$opts" >> $D/results.txt
done < $D/scenes.txt

# Line-scan sets (tools/povray/pov_linescan.cpp: each pose's pixel row ray-traced at 8x with 9x9
# antialiasing, the blur applied before the pixels integrate unless stated).
# name | limits: |f error| %, |u0 error| px, model against the true crossings px | options
cat > $D/linescan.txt <<'EOF'
ls-sample-rig|0.002 0.05 0.003|--like tests/data/povray/linescan_a
ls-new-rig|0.002 0.05 0.003|--f 4000 --u0 1015.5 --rot-deg 2 -4 1 --T-mm -90 -40 1000 --k1 0.07 --blur 0.6 --seed 2
ls-sharp|0.002 0.05 0.003|--like tests/data/povray/linescan_a --blur 0 --seed 4
ls-pixel-blur|0.01 0.5 0.010|--like tests/data/povray/linescan_a --blur 0.7 --blur-domain pixel --seed 3
EOF
want linescan && : > $D/ls_results.txt
want linescan || : > $D/linescan.txt
n=$(wc -l < $D/linescan.txt)
i=0
while IFS='|' read -r name limits opts; do
    i=$((i + 1))
    S=$D/$name
    rm -rf "$S"
    printf '[%d/%d] %-18s rendering 27 poses...\n' $i $n "$name"
    # shellcheck disable=SC2086 # opts is a word list
    $B/pov_linescan -o "$S" $opts > /dev/null 2> "$S.log" || { cat "$S.log"; exit 1; }
    $B/ballcal linescan calibrate "$S/frames.json" -o "$S/model.json" > "$S/calibrate.txt"
    $B/ballcal linescan score "$S/model.json" --truth "$S/truth.json" --json > "$S/score.json"
    echo "$name|$limits|$opts" >> $D/ls_results.txt
done < $D/linescan.txt

# A wand session (issue 19): the bar's path and the cameras' poses from ballcal's wand renderer, every image
# ray-traced by POV-Ray (tools/povray/pov_wand.py: pov_spheres --spheres, supersample 2), the truth rewritten
# for the POV-Ray cameras. calibrate-wand with no focal length given, scored against that truth, with the
# anchor method (ellipse centres) beside it.
# limits: |f error| %, principal point px, relative rotation deg (or 3 times its reported 1 sigma, whichever is
# larger: this session, kept small for the ray-tracer's time, has a 1 sigma near 0.008 deg), relative
# translation % of the baseline, held-out centres rms px, the bar's length in the check frames rms %
WAND_OPTS="--cameras 2 --separation-deg 40 --frames 80 --heldout 6 --width 800 --height 600 --f 900 --distance-mm 800"
WAND_LIMITS="0.02 0.5 0.01 0.04 0.01 0.01"
W=$D/wand
if want wand; then
rm -rf "$W" $D/wand_results.txt
echo "[wand] 2 cameras x 86 frames, ray-tracing (about 13 min on 2 cores)..."
# shellcheck disable=SC2086 # WAND_OPTS is a word list
python3 tools/povray/pov_wand.py "$W" $B/ballcal $B/pov_spheres $WAND_OPTS > "$W.log" 2>&1 || { cat "$W.log"; exit 1; }
$B/ballcal sphere calibrate-wand "$W/wand.json" -o "$W/cal" --truth "$W/truth.json" --compare-centres --json \
    > "$W/cal.json"
echo "$WAND_LIMITS|$WAND_OPTS" > $D/wand_results.txt
fi

# Bench cases (issue 17): frames that look like a real bench, 1392x1040, f 1000, spheres of 17-28 px
# radius, 0.6 px blur, 1.5 DN noise. Each is scored twice: the board's fixed-point core, and the
# host's photometric refinement (`--refine photometric`). Limits: rms of the trusted spheres, px;
# "flag" means the core must flag what it cannot measure (shading) rather than meet a limit.
# A case passes when on the host path every true sphere the core gives no geometry flag is trusted (a
# refinement clears none) within the limit; on the core path every sphere is detected, trusted within the
# limit or flagged `imprecise` alone with its error within 5 of its 1 sigma (or, for "flag", no unflagged
# sphere is off by more than 3x the case's host limit); 10-14 bit frames
# must also give the centres of the same data shifted to full scale within 0.001 px.
# name | seed | core limit | host limit | pov_spheres options
BENCH="--f 1000 --r-min-px 17 --r-max-px 28 --blur 0.6 --noise 1.5 --count-min 10 --count-max 12"
cat > $D/bench.txt <<EOF
bench-lamp-20deg|31|flag|0.020|$BENCH --lamp 150 -100 0 --diffuse 0.5
bench-lamp-30deg|37|flag|0.020|$BENCH --lamp -300 -150 0 --diffuse 0.7
bench-lamp-diffuse30|39|flag|0.020|$BENCH --lamp 200 120 0 --diffuse 0.3
bench-coaxial|32|0.015|0.008|$BENCH --lamp 0 0 0 --diffuse 0.5
bench-shaded-from-above|20|flag|0.020|--shade 0.4
bench-gloss|33|flag|0.015|$BENCH --lamp 60 -40 0 --diffuse 0.6 --phong 0.5 --phong-size 60
bench-backlit-stems-quarter|34|0.015|0.015|$BENCH --bg 220 --fg 20 --stems 0.25 --vignette 0.35
bench-backlit-stems-third|38|0.015|0.015|$BENCH --bg 220 --fg 20 --stems 0.33 --vignette 0.35
bench-dim-stems|36|0.010|0.010|$BENCH --stems 0.25 --stem-fg 80
bench-backlit-gradient|42|0.015|0.015|$BENCH --bg 220 --fg 20 --stems 0.25 --gradient 0.6 --vignette 0.35
bench-front-gradient|43|0.015|0.015|$BENCH --gradient 0.6 --vignette 0.35
bench-bits10|40|0.010|0.010|$BENCH --bits 10
bench-bits12|35|0.010|0.010|$BENCH --bits 12
bench-bits14|41|0.010|0.010|$BENCH --bits 14
EOF
want bench && : > $D/bench_results.txt
want bench || : > $D/bench.txt
n=$(wc -l < $D/bench.txt)
i=0
while IFS='|' read -r name seed lcore lhost opts; do
    i=$((i + 1))
    S=$D/$name
    rm -rf "$S"
    printf '[%d/%d] %-28s rendering...\n' $i $n "$name"
    # shellcheck disable=SC2086 # opts is a word list
    $B/pov_spheres -o "$S" --seed "$seed" $opts > /dev/null
    $B/ballcal sphere detect "$S/frame.png" --camera "$S/camera.yaml" --refine none --json > "$S/core.jsonl"
    $B/ballcal sphere score "$S/core.jsonl" --truth "$S/truth.json" --json > "$S/core_score.json"
    $B/ballcal sphere detect "$S/frame.png" --camera "$S/camera.yaml" --refine photometric --json \
        > "$S/host.jsonl"
    $B/ballcal sphere score "$S/host.jsonl" --truth "$S/truth.json" --json > "$S/host_score.json"
    if [ -f "$S/frame_full.png" ]; then
        $B/ballcal sphere detect "$S/frame_full.png" --camera "$S/camera.yaml" --refine none --json \
            > "$S/core_full.jsonl"
    fi
    echo "$name|$lcore|$lhost|$opts" >> $D/bench_results.txt
done < $D/bench.txt

python3 - $D <<'PY'
import json, os, sys
sys.path.insert(0, "tools")
import stress  # its matching of detections to the truth
d = sys.argv[1]
rows, ok_all, out = [], True, []
CORE_PROMISE_PX = 0.02  # the core's trusted centres (docs/core.md)


def core_judged(scene):
    """The core's detections (--refine none) against the truth, matched as make stress matches them
    (tools/stress.py): (detected, trusted, worst trusted error px, imprecise-only centres beyond 5 of their 1
    sigma, trusted beyond the promise)."""
    truth = json.load(open(f"{d}/{scene}/truth.json"))["spheres"]
    det = [sp for l in open(f"{d}/{scene}/core.jsonl") for sp in json.loads(l)["spheres"]]
    best = stress.match(det, truth)[0]
    trusted, worst, over5, beyond = 0, 0.0, 0, 0
    for e, k in best.values():
        flags = set(det[k]["flags"]) - {"occluded"}
        if not flags:
            trusted += 1
            worst = max(worst, e)
            beyond += e > CORE_PROMISE_PX
        elif flags == {"imprecise"} and e > 5 * stress.sigma_of(det[k])[0]:
            over5 += 1
    return len(best), trusted, worst, over5, beyond
for line in open(f"{d}/results.txt"):
    name, limits, opts = line.rstrip("\n").split("|")
    lim_rms, lim_worst = map(float, limits.split())
    sc = json.load(open(f"{d}/{name}/score.json"))
    be = json.load(open(f"{d}/{name}/bench.json"))
    truth = json.load(open(f"{d}/{name}/truth.json"))
    det = [json.loads(l) for l in open(f"{d}/{name}/detect.jsonl")]
    found = sum(len(f["spheres"]) for f in det)
    radii = [s["radius_px"] for s in truth["spheres"]]
    why = []
    if sc["matched"] != sc["truth_spheres"]:
        why.append(f"{sc['truth_spheres'] - sc['matched']} missed")
    if sc["flagged"]:
        why.append(f"{sc['flagged']} flagged")
    if found != sc["truth_spheres"]:
        why.append(f"{found} detections for {sc['truth_spheres']} spheres")
    if sc["rms_px"] > lim_rms:
        why.append(f"rms {sc['rms_px']:.4f} > {lim_rms}")
    if sc["worst_px"] > lim_worst:
        why.append(f"worst {sc['worst_px']:.4f} > {lim_worst}")
    c_found, c_trusted, c_worst, c_over5, c_beyond = core_judged(name)
    if c_found != sc["truth_spheres"]:
        why.append(f"core detected {c_found} of {sc['truth_spheres']}")
    if c_beyond:
        why.append(f"core trusted {c_beyond} beyond {CORE_PROMISE_PX} px")
    if c_over5:
        why.append(f"core: {c_over5} imprecise beyond 5 sigma")
    ok_all &= not why
    rows.append(dict(scene=name, options=opts, spheres=sc["truth_spheres"], matched=sc["matched"],
                     flagged=sc["flagged"], detections=found, radius_px=[min(radii), max(radii)],
                     core=dict(detected=c_found, trusted=c_trusted, worst_trusted_px=c_worst,
                               imprecise_beyond_5_sigma=c_over5, trusted_beyond_promise=c_beyond),
                     rms_px=sc["rms_px"], worst_px=sc["worst_px"], limit_rms_px=lim_rms,
                     limit_worst_px=lim_worst, ellipse_centre_rms_px=sc["ellipse_center_rms_px"],
                     opencv_rms_px=be["opencv_rms_px"], ok=not why, why=why))
out.append("| scene | options | spheres (radius px) | found, trusted | ballcal exact rms / worst, px | "
           "core: trusted (worst px) | limits | ellipse centre rms | OpenCV fitEllipse rms | result |")
out.append("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    c = r["core"]
    out.append(f"| {r['scene']} | `{r['options'] or 'defaults'}` | {r['spheres']} ({r['radius_px'][0]:.0f}-"
               f"{r['radius_px'][1]:.0f}) | {r['matched']} | **{r['rms_px']:.4f}** / {r['worst_px']:.4f} | "
               f"{c['trusted']} ({c['worst_trusted_px']:.4f}) | "
               f"{r['limit_rms_px']} / {r['limit_worst_px']} | {r['ellipse_centre_rms_px']:.3f} | "
               f"{r['opencv_rms_px']:.3f} | {'pass' if r['ok'] else 'FAIL: ' + ', '.join(r['why'])} |")
flat = [r for r in rows if not r["scene"].startswith("shaded")]
n = sum(r["spheres"] for r in flat)
pooled = (sum(r["rms_px"] ** 2 * r["spheres"] for r in flat) / n) ** 0.5 if n else float("nan")
out.append("")
out.append(f"{sum(r['ok'] for r in rows)} of {len(rows)} scenes pass; {sum(r['spheres'] for r in rows)} spheres; "
           f"pooled rms over the {len(flat)} unshaded scenes ({n} spheres): {pooled:.4f} px")
ls_rows = []
out.append("")
out.append("| line-scan set | options | f error | u0 error | model vs true crossings (worst) | fit rms | limits | "
           "result |")
out.append("|---|---|---|---|---|---|---|---|")
for line in open(f"{d}/ls_results.txt"):
    name, limits, opts = line.rstrip("\n").split("|")
    lf, lu, lm = map(float, limits.split())
    sc = json.load(open(f"{d}/{name}/score.json"))
    cal = json.load(open(f"{d}/{name}/model.json"))
    why = []
    if abs(sc["f_error_percent"]) > lf:
        why.append(f"f {sc['f_error_percent']:+.4f} % > {lf}")
    if abs(sc["u0_error_px"]) > lu:
        why.append(f"u0 {sc['u0_error_px']:+.3f} px > {lu}")
    if sc["model_rms_px"] > lm:
        why.append(f"model {sc['model_rms_px']:.4f} px > {lm}")
    ok_all &= not why
    ls_rows.append(dict(set=name, options=opts, **sc, fit_rms_px=cal["rmse_px"], limits=[lf, lu, lm],
                        ok=not why, why=why))
    out.append(f"| {name} | `{opts}` | {sc['f_error_percent']:+.4f} % | {sc['u0_error_px']:+.3f} px | "
               f"**{sc['model_rms_px']:.4f}** ({sc['model_worst_px']:.4f}) px | {cal['rmse_px']:.4f} px | "
               f"{lf} % / {lu} / {lm} px | {'pass' if not why else 'FAIL: ' + ', '.join(why)} |")
# bench cases: core and host paths
bench_rows = []
out.append("")
out.append("| bench case | core: trusted / spheres, rms (worst); flagged | host photometric: trusted, rms (worst) | "
           "limits core / host | unflagged > 3x limit | depth vs full scale | result |")
out.append("|---|---|---|---|---|---|---|")
for line in open(f"{d}/bench_results.txt"):
    name, lcore, lhost, opts = line.rstrip("\n").split("|")
    lh = float(lhost)
    cs = json.load(open(f"{d}/{name}/core_score.json"))
    hs = json.load(open(f"{d}/{name}/host_score.json"))
    why = []
    nt = cs["truth_spheres"]
    # a refinement clears no geometry flag (partial_arc, merged, truncated, no_center, few_points): the
    # spheres the core flags so stay untrusted on the host path too
    geo = {"partial_arc", "merged", "truncated", "no_center", "few_points"}
    ngeo = sum(bool(geo & set(sp["flags"]))
               for sp in json.loads(open(f"{d}/{name}/core.jsonl").readline())["spheres"])
    if hs["matched"] < nt - ngeo:
        why.append(f"host trusted {hs['matched']} of {nt} ({ngeo} with a geometry flag)")
    if hs["rms_px"] > lh:
        why.append(f"host rms {hs['rms_px']:.4f} > {lh}")
    lc = None
    if lcore != "flag":
        # the core measures every sphere: trusted within its limit, or flagged `imprecise` with an honest 1 sigma
        lc = float(lcore)
        c_found, c_trusted, c_worst, c_over5, c_beyond = core_judged(name)
        other = sum(bool(set(sp["flags"]) - {"occluded", "imprecise"})
                    for sp in json.loads(open(f"{d}/{name}/core.jsonl").readline())["spheres"])
        if c_found != nt:
            why.append(f"core detected {c_found} of {nt}")
        if other:
            why.append(f"core flagged {other} (more than imprecise)")
        if c_beyond:
            why.append(f"core trusted {c_beyond} beyond {CORE_PROMISE_PX} px")
        if c_over5:
            why.append(f"core: {c_over5} imprecise beyond 5 sigma")
        if cs["rms_px"] > lc:
            why.append(f"core rms {cs['rms_px']:.4f} > {lc}")
    bad = sum(e > 3 * lh for e in cs["errors_px"]) + sum(e > 3 * lh for e in hs["errors_px"])
    if bad:
        why.append(f"{bad} unflagged beyond 3x {lh}")
    bits = None
    if os.path.exists(f"{d}/{name}/core_full.jsonl"):
        a = json.loads(open(f"{d}/{name}/core.jsonl").readline())["spheres"]
        b = json.loads(open(f"{d}/{name}/core_full.jsonl").readline())["spheres"]
        if len(a) != len(b):
            why.append(f"{len(a)} spheres at depth, {len(b)} at full scale")
            bits = float("inf")
        else:
            bits = max(max(abs(p["u"] - q["u"]), abs(p["v"] - q["v"])) for p, q in zip(a, b))
            if bits > 0.001:
                why.append(f"depth vs full scale {bits:.4f} px > 0.001")
    ok_all &= not why
    bench_rows.append(dict(case=name, options=opts, spheres=nt, core=cs, host=hs, limit_core=lc, limit_host=lh,
                           depth_vs_full_px=bits, ok=not why, why=why))
    out.append(f"| {name} | {cs['matched']} / {nt}, {cs['rms_px']:.4f} ({cs['worst_px']:.4f}); {cs['flagged']} "
               f"| {hs['matched']}, **{hs['rms_px']:.4f}** ({hs['worst_px']:.4f}) | {lcore} / {lh} | {bad} | "
               f"{'-' if bits is None else f'{bits:.5f} px'} | {'pass' if not why else 'FAIL: ' + ', '.join(why)} |")
# the wand session
wand_row = None
if os.path.exists(f"{d}/wand_results.txt"):
    limits, opts = open(f"{d}/wand_results.txt").read().rstrip("\n").split("|")
    lf, lp, lr, lt, lh, ll = map(float, limits.split())
    cal = json.load(open(f"{d}/wand/cal.json"))
    why = []
    cams = cal["cameras"]
    anchor = cal.get("centres", {}).get("truth", [])
    out.append("")
    out.append("| wand (POV-Ray) camera | f error | principal point error | relative rotation | relative translation | "
               "held-out centres | anchor method: f, principal point, held-out | limits |")
    out.append("|---|---|---|---|---|---|---|---|")
    for i, c in enumerate(cams):
        t = c["truth"]
        pp = (t["cx_error_px"] ** 2 + t["cy_error_px"] ** 2) ** 0.5
        if abs(t["f_error_percent"]) > lf: why.append(f"{c['name']} f {t['f_error_percent']:+.4f} % > {lf}")
        if pp > lp: why.append(f"{c['name']} principal point {pp:.3f} px > {lp}")
        if t["heldout_rms_px"] > lh: why.append(f"{c['name']} held-out {t['heldout_rms_px']:.4f} px > {lh}")
        rot = t.get("rotation_error_deg")
        tr = t.get("translation_error_percent")
        rsig = cal["relative_poses"][i - 1]["rotation_sigma_deg"] if i > 0 else 0
        if rot is not None and rot > max(lr, 3 * rsig):
            why.append(f"{c['name']} rotation {rot:.5f} deg > max({lr}, 3 x its 1 sigma {rsig:.5f})")
        if tr is not None and tr > lt: why.append(f"{c['name']} translation {tr:.4f} % > {lt}")
        a = anchor[i] if i < len(anchor) else None
        astr = "-" if a is None else (f"{a['f_error_percent']:+.4f} %, "
                                      f"{(a['cx_error_px'] ** 2 + a['cy_error_px'] ** 2) ** 0.5:.3f} px, "
                                      f"{a['heldout_rms_px']:.4f} px")
        out.append(f"| {c['name']} | {t['f_error_percent']:+.4f} % | {pp:.3f} px | "
                   f"{'-' if rot is None else f'{rot:.5f} deg (1σ {rsig:.5f})'} | {'-' if tr is None else f'{tr:.4f} %'} | "
                   f"**{t['heldout_rms_px']:.4f}** px | {astr} | {lf} % / {lp} / {lr} deg / {lt} % / {lh} px |")
    ck = cal.get("check_frames", {})
    lp_ = ck.get("length_rms_percent")
    if lp_ is None or lp_ > ll: why.append(f"check frames' length {lp_} % > {ll}")
    out.append("")
    out.append(f"wand: `{opts}`; {cal['frames_used']} of {cal['frames']} frames used, {len(cal['rejected'])} views "
               f"left out; the bar in {ck.get('measured', 0)} check frames: {ck.get('length_rms_mm', float('nan')):.4f} mm "
               f"rms ({lp_ if lp_ is None else f'{lp_:.4f}'} %, limit {ll} %); start: {cal['start']}; "
               f"{'pass' if not why else 'FAIL: ' + ', '.join(why)}")
    ok_all &= not why
    wand_row = dict(options=opts, limits=[lf, lp, lr, lt, lh, ll], cameras=[c["truth"] for c in cams],
                    anchor=anchor, check_frames=ck, ok=not why, why=why)
print("\n".join(out))
open(f"{d}/summary.md", "w").write("\n".join(out) + "\n")
json.dump(dict(scenes=rows, pooled_rms_px=pooled, linescan=ls_rows, bench=bench_rows, wand=wand_row, ok=ok_all), open(f"{d}/summary.json", "w"), indent=1)
sys.exit(0 if ok_all else 1)
PY
