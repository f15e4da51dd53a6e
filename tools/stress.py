#!/usr/bin/env python3
"""make stress: the randomized POV-Ray bench (issue 35 item 6).

Each seed of tests/data/stress/seeds.txt (the first STRESS_N of them) is a scene drawn and ray-traced by
tools/povray/pov_stress.cpp into build/stress/scenes/<seed>/ (kept: a second run re-renders only scenes whose
generator version changed, and only scores). Every frame is measured by
  core      ballcal sphere detect --camera C --refine none        (the board's fixed-point core, exact mode)
  host      ballcal sphere detect --camera C --refine photometric (the host's photometric refinement)
  auto      ballcal sphere detect --camera C --refine auto        (only when the option exists)
  opencv    ballcal sphere opencv-baseline (GaussianBlur, Canny, findContours, fitEllipse: ellipse centres,
            uncorrected; 10-14 bit frames given to it shifted to full scale, frame_full.png)
and scored against the truth: build/stress/report.json, report.md and PNG plots.

A detection belongs to the true sphere whose centre image (truth `proj`) is nearest, if it lies within 0.75 of
that sphere's radius; the nearest of several is the match, the others and those belonging to none are false
positives. A centre is trusted when its flags are none but "occluded" (as `sphere score` counts).
Environment: STRESS_N (scenes, default all), STRESS_SEEDS (these seeds instead, e.g. STRESS_SEEDS=83283 to
measure one scene again), STRESS_JOBS (scenes in parallel, default 2), STRESS_POV_JOBS (POV-Ray processes per
scene, default 6). The report is of the scenes of this run.
"""
import concurrent.futures as cf
import json
import math
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join("build", "stress")
BIN = os.path.join("build", "bin")
GEN = os.path.join(BIN, "pov_stress")
BALLCAL = os.path.join(BIN, "ballcal")
CNR_BINS = [0, 4, 8, 16, 32, 64, 128, 1e12]
METHODS = ["core", "host", "auto", "opencv"]


class Refused(RuntimeError):
    """ballcal refused the frame (exit 3, an input error): its spheres count as not found."""


def sh(args, out=None, timeout=3600):
    """Runs args; returns (seconds, stdout text)."""
    t0 = time.time()
    r = subprocess.run(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=timeout)
    if r.returncode == 3 and args[0] == BALLCAL:
        if out:
            open(out, "wb").close()
        raise Refused(r.stderr.decode().strip()[-300:])
    if r.returncode not in (0, 4):  # 4: no result (a frame with no sphere is an answer here)
        raise RuntimeError(f"{' '.join(args)}: exit {r.returncode}: {r.stderr.decode()[-2000:]}")
    if out:
        with open(out, "wb") as f:
            f.write(r.stdout)
    return time.time() - t0, r.stdout.decode()


def generator_version():
    _, o = sh([GEN, "--seed", "1", "--dry-run"])
    return json.loads(o)["scene"]["generator_version"]


def has_refine_auto():
    r = subprocess.run([BALLCAL, "sphere", "detect", "--help"], stdout=subprocess.PIPE, text=True)
    for line in r.stdout.splitlines():
        if "--refine" in line:
            return "auto" in line
    return False


def run_scene(seed, gen_ver, auto, pov_jobs):
    d = os.path.join(OUT, "scenes", str(seed))
    tp = os.path.join(d, "truth.json")
    rendered = False
    render_s = None
    if os.path.exists(tp):
        try:
            t = json.load(open(tp))
            if t["scene"].get("generator_version") != gen_ver:
                os.remove(tp)
        except (ValueError, KeyError):
            os.remove(tp)
    if not os.path.exists(tp):
        render_s, _ = sh([GEN, "--seed", str(seed), "-o", d, "--jobs", str(pov_jobs)])
        rendered = True
    frame = os.path.join(d, "frame.png")
    cam = os.path.join(d, "camera.yaml")
    times, refused = {}, {}
    base = [BALLCAL, "sphere", "detect", frame, "--camera", cam, "--json", "-q", "-j", "1"]
    full = os.path.join(d, "frame_full.png")
    runs = [("core", base + ["--refine", "none"]), ("host", base + ["--refine", "photometric"])]
    if auto:
        runs.append(("auto", base + ["--refine", "auto"]))
    runs.append(("opencv", [BALLCAL, "sphere", "opencv-baseline", full if os.path.exists(full) else frame, "--json"]))
    for m, args in runs:
        t0 = time.time()
        try:
            times[m], _ = sh(args, os.path.join(d, f"{m}.jsonl"))
        except Refused as e:
            times[m], refused[m] = time.time() - t0, str(e)
    return dict(seed=seed, dir=d, rendered=rendered, render_s=render_s, times=times, refused=refused)


def trusted(s):
    return all(f == "occluded" for f in s.get("flags", []))


def sigma_of(s):
    """The stated 1 sigma of a centre, px (the larger axis), or None."""
    if "center_cov_px2" in s and s["center_cov_px2"] is not None:
        cuu, cuv, cvv = s["center_cov_px2"]
        tr, det = cuu + cvv, cuu * cvv - cuv * cuv
        lam = tr / 2 + math.sqrt(max(tr * tr / 4 - det, 0))
        return math.sqrt(max(lam, 0)), (cuu, cuv, cvv)
    if "center_sigma_px" in s and s["center_sigma_px"] is not None:
        v = s["center_sigma_px"]
        if isinstance(v, (list, tuple)):
            return max(v), (v[0] ** 2, 0.0, v[1] ** 2)
        return v, (v * v, 0.0, v * v)
    return None, None


def mahal(du, dv, cov):
    cuu, cuv, cvv = cov
    det = cuu * cvv - cuv * cuv
    if det <= 0:
        return None
    return math.sqrt((cvv * du * du - 2 * cuv * du * dv + cuu * dv * dv) / det)


def match(dets, ts):
    """Detections against the truth's spheres ts: each belongs to the true sphere whose centre image is nearest,
    if within 0.75 of its radius; of several, the nearest. Returns ({truth index: (distance px, detection
    index)}, false positives, trusted false positives): the others, and second detections of one sphere."""
    best = {}
    fp_trusted = fp_all = 0
    for k, s in enumerate(dets):
        dist, who = 1e30, -1
        for i, t in enumerate(ts):
            e = math.hypot(s["u"] - t["proj"][0], s["v"] - t["proj"][1])
            if e < dist:
                dist, who = e, i
        if who >= 0 and dist <= 0.75 * ts[who]["radius_px"]:
            if who not in best or dist < best[who][0]:
                if who in best:  # the farther one is a duplicate
                    fp_all += 1
                    fp_trusted += trusted(dets[best[who][1]])
                best[who] = (dist, k)
            else:
                fp_all += 1
                fp_trusted += trusted(s)
        else:
            fp_all += 1
            fp_trusted += trusted(s)
    return best, fp_all, fp_trusted


def score_scene(res):
    d = res["dir"]
    truth = json.load(open(os.path.join(d, "truth.json")))
    ts = truth["spheres"]
    sc = truth["scene"]
    out = dict(seed=res["seed"], scene=sc, times=res["times"], render_s=res["render_s"], spheres=[], fp={},
               detections={}, refused=res.get("refused", {}))
    per = [dict(index=i, **{k: t[k] for k in ("radius_px", "cnr", "contrast_dn", "class", "lighting", "whole",
                                                "touching", "eligible", "polarity", "saturated", "stem",
                                                "glossy", "proj")}) for i, t in enumerate(ts)]
    for m in METHODS:
        p = os.path.join(d, f"{m}.jsonl")
        if m not in res["times"] or not os.path.exists(p):
            continue
        line = open(p).readline()
        j = json.loads(line) if line.strip() else {}
        if m == "opencv":
            dets = [dict(u=e["cx"], v=e["cy"], flags=[]) for e in j.get("ellipses", [])]
        else:
            dets = [s for s in j.get("spheres", []) if "no_center" not in s.get("flags", [])]
        best, fp_all, fp_trusted = match(dets, ts)
        out["fp"][m] = dict(all=fp_all, trusted=fp_trusted)
        out["detections"][m] = len(dets)
        for i, q in enumerate(per):
            if i not in best:
                q[m] = None
                continue
            dist, k = best[i]
            s = dets[k]
            du, dv = s["u"] - ts[i]["proj"][0], s["v"] - ts[i]["proj"][1]
            r = dict(err=dist, du=du, dv=dv, trusted=trusted(s), flags=s.get("flags", []))
            sig, cov = sigma_of(s)
            if sig is not None:
                r["sigma"] = sig
                r["mahal"] = mahal(du, dv, cov)
            if "photometric" in s:
                r["photometric_ok"] = s["photometric"].get("ok")
            for key in ("path", "shade", "shift_px"):
                if key in s:
                    r[key] = s[key]
            q[m] = r
    out["spheres"] = per
    return out


def rms(v):
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else None


def pct(v, p):
    if not v:
        return None
    v = sorted(v)
    return v[min(len(v) - 1, int(p / 100 * len(v)))]


def share(x):
    return "-" if x is None else f"{100 * x:.0f} %"


def fmt(x, n=4):
    return "-" if x is None else f"{x:.{n}f}"


def summarise(scenes, methods):
    sph = [dict(seed=s["seed"], **q) for s in scenes for q in s["spheres"]]
    rep = dict(scenes=len(scenes), spheres=len(sph), eligible=sum(q["eligible"] for q in sph), methods=methods)
    # found share (trusted) against contrast-to-noise, eligible spheres
    bins = []
    for lo, hi in zip(CNR_BINS[:-1], CNR_BINS[1:]):
        row = dict(cnr=[lo, hi])
        pool = [q for q in sph if lo <= q["cnr"] < hi and q["whole"] and q["radius_px"] >= 6 and not q["touching"]]
        row["spheres"] = len(pool)
        for m in methods:
            ok = sum(1 for q in pool if q.get(m) and (m == "opencv" or q[m]["trusted"]))
            row[m] = ok / len(pool) if pool else None
            row[m + "_n"] = ok
        bins.append(row)
    rep["found_vs_cnr"] = bins
    el = [q for q in sph if q["eligible"]]
    rep["found_eligible"] = {m: (sum(1 for q in el if q.get(m) and (m == "opencv" or q[m]["trusted"])) / len(el)
                                 if el else None) for m in methods}
    rep["found_eligible_n"] = {m: sum(1 for q in el if q.get(m) and (m == "opencv" or q[m]["trusted"]))
                               for m in methods}
    # why eligible spheres were not trusted: not detected at all, or the flags they carried
    why = {}
    for m in methods:
        if m == "opencv":
            continue
        missed = sum(1 for q in el if not q.get(m))
        flags = {}
        for q in el:
            r = q.get(m)
            if r and not r["trusted"]:
                for f in r["flags"]:
                    if f != "occluded":
                        flags[f] = flags.get(f, 0) + 1
        why[m] = dict(missed=missed, flagged=sum(1 for q in el if q.get(m) and not q[m]["trusted"]),
                      flags=dict(sorted(flags.items(), key=lambda x: -x[1])))
    rep["untrusted_eligible"] = why
    # trusted but wrong
    tbw = {}
    for m in methods:
        if m == "opencv":
            continue
        lst = []
        for q in sph:
            r = q.get(m)
            if not r or not r["trusted"]:
                continue
            if m == "core":
                lim = 0.02
            else:
                lim = max(0.05, 5 * r["sigma"]) if "sigma" in r else 0.05
            if r["err"] > lim:
                lst.append(dict(seed=q["seed"], index=q["index"], err=r["err"], limit=lim, cls=q["class"],
                                radius_px=q["radius_px"], cnr=q["cnr"], flags=r["flags"]))
        tbw[m] = dict(count=len(lst), trusted=sum(1 for q in sph if q.get(m) and q[m]["trusted"]),
                      eligible_count=sum(1 for x in lst if sph_lookup(sph, x)["eligible"]),
                      worst=sorted(lst, key=lambda x: -x["err"])[:10])
    rep["trusted_but_wrong"] = tbw
    # error over the stated 1 sigma
    es = {}
    for m in methods:
        if m == "opencv":
            continue
        v = [q[m]["mahal"] for q in sph if q.get(m) and q[m]["trusted"] and q[m].get("mahal") is not None]
        n = sum(1 for q in sph if q.get(m) and q[m]["trusted"])
        if not v:
            es[m] = dict(stated=0, trusted=n, note="not stated")
        else:
            es[m] = dict(stated=len(v), trusted=n, beyond_3sigma=sum(x > 3 for x in v) / len(v),
                         beyond_5sigma=sum(x > 5 for x in v) / len(v), median=pct(v, 50), p95=pct(v, 95))
    rep["error_over_sigma"] = es
    # rms per condition class (trusted, matched)
    classes = sorted({q["class"] for q in sph})
    pc = []
    for c in classes:
        row = dict(cls=c, spheres=sum(1 for q in sph if q["class"] == c),
                   eligible=sum(1 for q in sph if q["class"] == c and q["eligible"]))
        for m in methods:
            v = [q[m]["err"] for q in sph if q["class"] == c and q.get(m) and (m == "opencv" or q[m]["trusted"])]
            ve = [q[m]["err"] for q in sph if q["class"] == c and q["eligible"] and q.get(m)
                  and (m == "opencv" or q[m]["trusted"])]
            row[m] = dict(n=len(v), rms=rms(v), median=pct(v, 50), worst=max(v) if v else None,
                          eligible_n=len(ve), eligible_rms=rms(ve),
                          found=len(ve) / row["eligible"] if row["eligible"] else None)
        pc.append(row)
    rep["per_class"] = pc
    allrow = {}
    for m in methods:
        v = [q[m]["err"] for q in sph if q.get(m) and (m == "opencv" or q[m]["trusted"])]
        ve = [q[m]["err"] for q in sph if q["eligible"] and q.get(m) and (m == "opencv" or q[m]["trusted"])]
        allrow[m] = dict(n=len(v), rms=rms(v), median=pct(v, 50), p95=pct(v, 95), worst=max(v) if v else None,
                         eligible_n=len(ve), eligible_rms=rms(ve), eligible_median=pct(ve, 50),
                         found=len(ve) / rep["eligible"] if rep["eligible"] else None)
    rep["all"] = allrow
    rep["false_positives"] = {m: dict(trusted=sum(s["fp"].get(m, {}).get("trusted", 0) for s in scenes),
                                      all=sum(s["fp"].get(m, {}).get("all", 0) for s in scenes))
                              for m in methods}
    rep["fp_scenes"] = {m: sorted([(s["seed"], s["fp"][m]["trusted"]) for s in scenes
                                   if s["fp"].get(m, {}).get("trusted", 0)], key=lambda x: -x[1])[:10]
                        for m in methods}
    # worst ten trusted spheres per method
    worst = {}
    for m in methods:
        v = [(q[m]["err"], q) for q in sph if q.get(m) and (m == "opencv" or q[m]["trusted"])]
        v.sort(key=lambda x: -x[0])
        worst[m] = [dict(seed=q["seed"], index=q["index"], err=e, cls=q["class"], radius_px=q["radius_px"],
                         cnr=q["cnr"], eligible=q["eligible"], flags=q[m]["flags"], proj=q["proj"])
                    for e, q in v[:10]]
    rep["worst"] = worst
    rep["refused"] = [dict(seed=s["seed"], path=m, error=e) for s in scenes for m, e in s.get("refused", {}).items()]
    rep["times_s"] = {m: sum(s["times"].get(m, 0) for s in scenes) for m in methods}
    rep["render_s"] = sum(s["render_s"] or 0 for s in scenes)
    # the scenes' spread
    sc = [s["scene"] for s in scenes]
    rep["scene_ranges"] = dict(
        mpx=[min(x["width"] * x["height"] for x in sc) / 1e6, max(x["width"] * x["height"] for x in sc) / 1e6],
        bits=sorted({x["bits"] for x in sc}), noise=[min(x["noise"] for x in sc), max(x["noise"] for x in sc)],
        blur=[min(x["blur"] for x in sc), max(x["blur"] for x in sc)],
        coverage=[min(x["coverage"] for x in sc), max(x["coverage"] for x in sc)],
        radius_px=[min(q["radius_px"] for q in sph), max(q["radius_px"] for q in sph)],
        contrast_dn=[min(q["contrast_dn"] for q in sph), max(q["contrast_dn"] for q in sph)],
        lighting={l: sum(1 for x in sc if x["lighting"] == l) for l in sorted({x["lighting"] for x in sc})},
        distorted=sum(1 for x in sc if any(x["dist"])), clutter=sum(1 for x in sc if x["clutter"]),
        stems=sum(1 for x in sc if x["stems"] > 0), panel=sum(1 for x in sc if x["panel"]),
        glossy=sum(1 for x in sc if x["glossy"]))
    return rep, sph


def sph_lookup(sph, x):
    for q in sph:
        if q["seed"] == x["seed"] and q["index"] == x["index"]:
            return q
    return {}


def plots(rep, sph, methods):
    """PNG plots with gnuplot: found share vs CNR, error histogram, error over sigma."""
    dat = os.path.join(OUT, "plot")
    os.makedirs(dat, exist_ok=True)
    with open(os.path.join(dat, "found.dat"), "w") as f:
        for b in rep["found_vs_cnr"]:
            if not b["spheres"]:
                continue
            x = math.sqrt(max(b["cnr"][0], 2) * min(b["cnr"][1], 256))
            f.write(f"{x} " + " ".join(str(b[m] if b[m] is not None else "NaN") for m in methods) +
                    f" {b['spheres']}\n")
    # error histogram: log bins 1e-4..10 px
    edges = [10 ** (-4 + 0.2 * k) for k in range(26)]
    with open(os.path.join(dat, "err.dat"), "w") as f:
        for a, b in zip(edges[:-1], edges[1:]):
            row = []
            for m in methods:
                v = [q[m]["err"] for q in sph if q.get(m) and (m == "opencv" or q[m]["trusted"])]
                row.append(sum(1 for e in v if a <= e < b))
            f.write(f"{math.sqrt(a * b)} " + " ".join(map(str, row)) + "\n")
    cols = {"core": 2, "host": 3, "auto": 4, "opencv": 5}
    cols = {m: i + 2 for i, m in enumerate(methods)}
    g = ["set terminal pngcairo size 900,560 font 'DejaVu Sans,11'", "set grid"]
    g += [f"set output '{OUT}/found_vs_cnr.png'",
          "set title 'make stress: share found with a trusted centre (whole, radius >= 6 px, not touching)'",
          "set logscale x", "set xlabel 'contrast-to-noise (edge contrast / noise)'",
          "set ylabel 'found share'", "set yrange [0:1.05]", "set key bottom right",
          "set arrow from 8, graph 0 to 8, graph 1 nohead dt 2",
          "set label 'eligible: CNR >= 8' at 8.5, graph 0.97 font ',9'",
          # auto dashed: it mostly lies on the host's line
          "plot " + ", ".join(f"'{dat}/found.dat' using 1:{cols[m]} with linespoints lw 2"
                              f"{' dt 2' if m == 'auto' else ''} title '{m}'" for m in methods)]
    g += ["unset arrow", "unset label", f"set output '{OUT}/error_hist.png'",
          "set title 'make stress: centre error of trusted spheres (OpenCV: every ellipse matched)'",
          "set xlabel 'error against truth, px'", "set ylabel 'spheres'", "set yrange [0:*]",
          "set key top left", "set arrow from 0.02, graph 0 to 0.02, graph 1 nohead dt 2",
          "set arrow from 0.05, graph 0 to 0.05, graph 1 nohead dt 3",
          "set label 'core limit 0.02' at 0.021, graph 0.95 font ',9'",
          "set label 'host limit 0.05' at 0.053, graph 0.90 font ',9'",
          "plot " + ", ".join(f"'{dat}/err.dat' using 1:{cols[m]} with histeps lw 2 title '{m}'"
                              for m in methods)]
    have_sigma = any(q.get(m) and q[m].get("mahal") is not None for q in sph for m in methods)
    if have_sigma:
        edges = [0.25 * k for k in range(41)]
        with open(os.path.join(dat, "sig.dat"), "w") as f:
            for a, b in zip(edges[:-1], edges[1:]):
                row = []
                for m in methods:
                    v = [q[m]["mahal"] for q in sph if q.get(m) and q[m]["trusted"] and q[m].get("mahal") is not None]
                    row.append(sum(1 for e in v if a <= e < b) / max(1, len(v)) / (b - a))
                # the 2-D normal: density of |e|/sigma is x exp(-x^2/2)
                x = 0.5 * (a + b)
                f.write(f"{x} " + " ".join(map(str, row)) + f" {x * math.exp(-x * x / 2)}\n")
        g += ["unset arrow", "unset label", "unset logscale x", f"set output '{OUT}/error_over_sigma.png'",
              "set title 'make stress: error over the stated 1 sigma (Mahalanobis), trusted spheres'",
              "set xlabel 'error / sigma'", "set ylabel 'density'", "set xrange [0:10]", "set key top right",
              "plot " + ", ".join(f"'{dat}/sig.dat' using 1:{cols[m]} with histeps lw 2 title '{m}'"
                                  for m in methods if any(q.get(m) and q[m].get("mahal") is not None
                                                          for q in sph)) +
              f", '{dat}/sig.dat' using 1:{len(methods) + 2} with lines dt 2 lw 2 title '2-D normal'"]
    elif os.path.exists(f"{OUT}/error_over_sigma.png"):
        os.remove(f"{OUT}/error_over_sigma.png")
    with open(os.path.join(dat, "plots.gp"), "w") as f:
        f.write("\n".join(g) + "\n")
    subprocess.run(["gnuplot", os.path.join(dat, "plots.gp")], check=True)
    return have_sigma


def markdown(rep, methods, have_sigma):
    L = []
    sr = rep["scene_ranges"]
    L.append(f"# make stress: {rep['scenes']} randomized POV-Ray scenes, {rep['spheres']} spheres "
             f"({rep['eligible']} eligible)\n")
    L.append(f"Scenes: {sr['mpx'][0]:.2f}-{sr['mpx'][1]:.1f} Mpx, {sr['bits']} bits, noise "
             f"{sr['noise'][0]:.2f}-{sr['noise'][1]:.1f} DN, blur {sr['blur'][0]:.2f}-{sr['blur'][1]:.2f} px, "
             f"radius {sr['radius_px'][0]:.1f}-{sr['radius_px'][1]:.1f} px, edge contrast "
             f"{sr['contrast_dn'][0]:.0f}-{sr['contrast_dn'][1]:.0f} DN, frame covered "
             f"{100 * sr['coverage'][0]:.3f}-{100 * sr['coverage'][1]:.1f} %; lighting "
             + ", ".join(f"{k} {v}" for k, v in sr["lighting"].items())
             + f"; {sr['distorted']} distorted, {sr['clutter']} with clutter, {sr['stems']} with stems, "
             f"{sr['panel']} with both polarities, {sr['glossy']} glossy.\n")
    L.append("Eligible (the found-share target's population): whole in frame, contrast >= 8x noise, radius >= 6 px, "
             "not touching another object. Trusted: no flag but `occluded`. OpenCV has no trust: every ellipse "
             "matched counts, its centre is the uncorrected ellipse centre.\n")
    L.append("## Found with a trusted centre, against contrast-to-noise (whole, radius >= 6 px, not touching)\n")
    L.append("| CNR | spheres | " + " | ".join(methods) + " |")
    L.append("|---|---|" + "---|" * len(methods))
    for b in rep["found_vs_cnr"]:
        hi = "inf" if b["cnr"][1] > 1e6 else f"{b['cnr'][1]:g}"
        L.append(f"| {b['cnr'][0]:g}-{hi} | {b['spheres']} | " +
                 " | ".join("-" if b[m] is None else f"{100 * b[m]:.1f} % ({b[m + '_n']})" for m in methods) + " |")
    L.append("| **eligible (CNR >= 8)** | " + str(rep["eligible"]) + " | " +
             " | ".join("-" if rep["found_eligible"][m] is None else
                        f"**{100 * rep['found_eligible'][m]:.1f} %** ({rep['found_eligible_n'][m]})"
                        for m in methods) + " |")
    L.append("")
    L.append("Eligible spheres without a trusted centre: " + "; ".join(
        f"{m}: {w['missed']} not detected, {w['flagged']} flagged ("
        + ", ".join(f"{f} {n}" for f, n in w["flags"].items()) + ")"
        for m, w in rep["untrusted_eligible"].items()) + " (a sphere can carry several flags).\n")
    L.append("## Trusted but wrong\n")
    L.append("Core: trusted and off by more than 0.02 px. Host: trusted and off by more than max(0.05 px, 5 sigma) "
             "(0.05 px where no sigma is stated).\n")
    L.append("| path | trusted centres | trusted but wrong | of them eligible | worst |")
    L.append("|---|---|---|---|---|")
    for m, t in rep["trusted_but_wrong"].items():
        w = t["worst"][0] if t["worst"] else None
        L.append(f"| {m} | {t['trusted']} | **{t['count']}** | {t['eligible_count']} | " +
                 ("-" if not w else f"{w['err']:.3f} px (seed {w['seed']} #{w['index']}, {w['cls']})") + " |")
    L.append("")
    L.append("## Error over the stated 1 sigma\n")
    for m, e in rep["error_over_sigma"].items():
        if e.get("note"):
            L.append(f"- {m}: not stated (the detections carry no `center_cov_px2` / `center_sigma_px`)")
        else:
            L.append(f"- {m}: {e['stated']} of {e['trusted']} trusted centres state one; beyond 3 sigma "
                     f"**{100 * e['beyond_3sigma']:.1f} %** (the 2-D normal: 1.1 %), beyond 5 sigma "
                     f"{100 * e['beyond_5sigma']:.1f} %, median {e['median']:.2f}, 95th percentile {e['p95']:.2f}")
    L.append("")
    L.append("## Centre error per condition class (trusted; OpenCV: every matched ellipse)\n")
    L.append("RMS px (n) over all trusted spheres of the class; in brackets the eligible ones: RMS (n), and the "
             "share of the class's eligible spheres found with a trusted centre.\n")
    L.append("| class | spheres (eligible) | " + " | ".join(methods) + " |")
    L.append("|---|---|" + "---|" * len(methods))
    for r in rep["per_class"] + [dict(cls="**all**", spheres=rep["spheres"], eligible=rep["eligible"],
                                       **rep["all"])]:
        L.append(f"| {r['cls']} | {r['spheres']} ({r['eligible']}) | " +
                 " | ".join(f"{fmt(r[m]['rms'])} ({r[m]['n']}) [{fmt(r[m]['eligible_rms'])} ({r[m]['eligible_n']}), "
                            f"{share(r[m]['found'])}]"
                            for m in methods) + " |")
    L.append("")
    a = rep["all"]
    L.append("Median / 95th percentile / worst over all trusted: " +
             "; ".join(f"{m} {fmt(a[m]['median'])} / {fmt(a[m]['p95'])} / {fmt(a[m]['worst'], 3)} px" for m in methods)
             + "\n")
    L.append("## False positives\n")
    L.append("| path | trusted false positives | all false positives (detections belonging to no sphere, "
             "or second detections of one) | scenes with the most trusted |")
    L.append("|---|---|---|---|")
    for m in methods:
        fp = rep["false_positives"][m]
        L.append(f"| {m} | **{fp['trusted'] if m != 'opencv' else '-'}** | {fp['all']} | " +
                 ", ".join(f"seed {s} ({n})" for s, n in rep["fp_scenes"][m]) + " |")
    L.append("")
    L.append("## The worst ten trusted spheres\n")
    for m in methods:
        if m == "opencv":
            continue
        L.append(f"**{m}**\n")
        L.append("| seed | sphere | error px | class | radius px | CNR | eligible | flags |")
        L.append("|---|---|---|---|---|---|---|---|")
        for w in rep["worst"][m]:
            L.append(f"| {w['seed']} | {w['index']} at ({w['proj'][0]:.1f}, {w['proj'][1]:.1f}) | {w['err']:.4f} | "
                     f"{w['cls']} | {w['radius_px']:.1f} | {w['cnr']:.0f} | {'yes' if w['eligible'] else 'no'} | "
                     f"{', '.join(w['flags']) or '-'} |")
        L.append("")
    L.append("Re-render one scene and measure it again (seed S; `STRESS_SEEDS=S make stress` measures and reports it "
             "alone):\n")
    L.append("```sh\nbuild/bin/pov_stress --seed S -o build/stress/scenes/S\n"
             "build/bin/ballcal sphere detect build/stress/scenes/S/frame.png --camera build/stress/scenes/S/camera.yaml "
             "--refine photometric --json\n```\n")
    t = rep["times_s"]
    L.append("Time: rendering " + f"{rep['render_s']:.0f} s (this run's new scenes); detection " +
             ", ".join(f"{m} {t[m]:.0f} s" for m in methods) + ".\n")
    if rep.get("refused"):
        L.append("**Frames ballcal refused** (exit 3; their spheres count as not found): " +
                 "; ".join(f"seed {x['seed']} ({x['path']}): {x['error']}" for x in rep["refused"]) + "\n")
    if rep.get("failed"):
        L.append("**Scenes that failed** (not in the figures): " +
                 "; ".join(f"seed {x['seed']}: {x['error'][:200]}" for x in rep["failed"]) + "\n")
    L.append("Plots: found_vs_cnr.png, error_hist.png" + (", error_over_sigma.png" if have_sigma else
                                                          " (error over sigma: not stated, no plot)") + ".\n")
    return "\n".join(L)


def main():
    os.chdir(ROOT)
    seeds = [int(x.split("#")[0]) for x in open("tests/data/stress/seeds.txt") if x.split("#")[0].strip()]
    n = int(os.environ.get("STRESS_N", len(seeds)) or len(seeds))
    seeds = seeds[:n]
    if os.environ.get("STRESS_SEEDS"):  # these scenes alone (any seeds), e.g. to look at one again
        seeds = [int(x) for x in os.environ["STRESS_SEEDS"].replace(",", " ").split()]
    jobs = int(os.environ.get("STRESS_JOBS", "2"))
    pov_jobs = int(os.environ.get("STRESS_POV_JOBS", "6"))
    gen_ver = generator_version()
    auto = has_refine_auto()
    methods = ["core", "host"] + (["auto"] if auto else []) + ["opencv"]
    print(f"stress: {len(seeds)} scenes, {jobs} at a time; paths: {', '.join(methods)}", flush=True)
    t0 = time.time()
    results, failed = [], []
    with cf.ThreadPoolExecutor(max_workers=jobs) as ex:
        futs = {ex.submit(run_scene, s, gen_ver, auto, pov_jobs): s for s in seeds}
        for k, f in enumerate(cf.as_completed(futs), 1):
            try:
                res = f.result()
                sc = score_scene(res)
            except Exception as e:  # a scene that cannot be rendered or measured is reported, the rest go on
                failed.append((futs[f], str(e)))
                print(f"[{k}/{len(seeds)}] seed {futs[f]}: FAILED: {e}", flush=True)
                continue
            results.append(sc)
            s = sc["scene"]
            nt = len(sc["spheres"])
            tr = {m: sum(1 for q in sc["spheres"] if q.get(m) and (m == "opencv" or q[m]["trusted"])) for m in methods}
            el = sum(q["eligible"] for q in sc["spheres"])
            print(f"[{k}/{len(seeds)}] seed {res['seed']}: {s['width']}x{s['height']} {s['bits']}-bit {s['lighting']}, "
                  f"{nt} spheres ({el} eligible); " + ("rendered %.1f s; " % res["render_s"] if res["rendered"] else "cached; ")
                  + ", ".join(f"{m} {tr[m]}" for m in methods) + f" found; {time.time() - t0:.0f} s", flush=True)
    results.sort(key=lambda r: seeds.index(r["seed"]))
    rep, sph = summarise(results, methods)
    rep["wall_s"] = time.time() - t0
    rep["failed"] = [dict(seed=sd, error=e) for sd, e in failed]
    have_sigma = plots(rep, sph, methods)
    md = markdown(rep, methods, have_sigma)
    with open(os.path.join(OUT, "report.json"), "w") as f:
        json.dump(dict(report=rep, scenes=results), f, indent=1)
    with open(os.path.join(OUT, "report.md"), "w") as f:
        f.write(md + "\n")
    print(md)
    print(f"stress: {OUT}/report.md, report.json, PNG plots; {rep['wall_s']:.0f} s")
    if failed:
        print(f"stress: {len(failed)} scenes failed: " + ", ".join(str(sd) for sd, _ in failed))
        sys.exit(1)


if __name__ == "__main__":
    main()
