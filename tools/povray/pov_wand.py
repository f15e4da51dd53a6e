#!/usr/bin/python3
"""pov_wand: a wand session ray-traced by POV-Ray, for make povray-check (issue 19).

The bar's path and the cameras' poses come from `ballcal sphere wand-simulate` (its truth.json only); every
image is POV-Ray's (tools/povray/pov_spheres --spheres: the two balls in that camera's frame at 3x resolution, OpenCV
for the distortion, blur and noise; at 2x the centres carry 0.0076 px rms of aliasing against 0.0040 at 3x). The truth is rewritten for the POV-Ray cameras: a pinhole with fx = fy = f and the
principal point at the frame's centre, the rig renderer's distortion and pose, and each ball's centre projected
through it (OpenCV's model). Writes OUT/wand.json, OUT/truth.json and OUT/camK/fNNNN.png.

usage: pov_wand.py OUT BALLCAL POV_SPHERES [wand-simulate options...]
"""
import concurrent.futures
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile


def rodrigues(r):
    th = math.sqrt(sum(x * x for x in r))
    if th == 0:
        return [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    k = [x / th for x in r]
    c, s, v = math.cos(th), math.sin(th), 1 - math.cos(th)
    return [[c + k[0] * k[0] * v, k[0] * k[1] * v - k[2] * s, k[0] * k[2] * v + k[1] * s],
            [k[1] * k[0] * v + k[2] * s, c + k[1] * k[1] * v, k[1] * k[2] * v - k[0] * s],
            [k[2] * k[0] * v - k[1] * s, k[2] * k[1] * v + k[0] * s, c + k[2] * k[2] * v]]


def to_camera(cam, p):
    R = rodrigues(cam["rvec"])
    return [sum(R[i][j] * p[j] for j in range(3)) + cam["tvec"][i] for i in range(3)]


def project(cam, X):
    x, y = X[0] / X[2], X[1] / X[2]
    k1, k2, p1, p2, k3 = cam["dist"]
    r2 = x * x + y * y
    rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return [cam["fx"] * xd + cam["cx"], cam["fy"] * yd + cam["cy"]]


def main():
    out, ballcal, pov = sys.argv[1], sys.argv[2], sys.argv[3]
    opts = sys.argv[4:]
    os.makedirs(out, exist_ok=True)
    geom = os.path.join(out, "geometry")
    subprocess.run([ballcal, "sphere", "wand-simulate", "-o", geom] + opts, check=True, stdout=subprocess.DEVNULL)
    wand = json.load(open(os.path.join(geom, "wand.json")))
    truth = json.load(open(os.path.join(geom, "truth.json")))
    W, H = wand["cameras"][0]["width"], wand["cameras"][0]["height"]
    cams = []
    for c in truth["cameras"]:
        cams.append(dict(name=c["name"], fx=c["fx"], fy=c["fx"], cx=(W - 1) / 2.0, cy=(H - 1) / 2.0,
                         dist=list(c["dist"]), rvec=c["rvec"], tvec=c["tvec"]))
    jobs = []
    for kind in ("frames", "heldout"):
        for fr in truth[kind]:
            for i, c in enumerate(cams):
                X = [to_camera(c, b["center_mm"]) + [b["radius_mm"]] for b in fr["balls"]]
                jobs.append((fr["frame"], i, X))
                for b in fr["balls"]:
                    b["proj"][c["name"]] = project(c, to_camera(c, b["center_mm"]))
    tmp = tempfile.mkdtemp(prefix="pov_wand.")

    def render(job):
        k, i, X = job
        d = os.path.join(tmp, f"{i}_{k}")
        c = cams[i]
        args = [pov, "-o", d, "--width", str(W), "--height", str(H), "--f", repr(c["fx"]), "--dist"] + \
            [repr(v) for v in c["dist"]] + ["--noise", "2", "--blur", "0.7", "--supersample", "3",
                                             "--seed", str(1000 * i + k + 1), "--spheres"] + \
            [repr(v) for s in X for v in s]
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
        os.makedirs(os.path.join(out, c["name"]), exist_ok=True)
        shutil.move(os.path.join(d, "frame.png"), os.path.join(out, c["name"], f"f{k:04d}.png"))
        shutil.rmtree(d)
        return job

    done = 0
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as ex:
        for _ in ex.map(render, jobs):
            done += 1
            if done % 20 == 0 or done == len(jobs):
                print(f"  pov_wand: {done}/{len(jobs)} renders", file=sys.stderr)
    shutil.rmtree(tmp)
    for kind in ("frames", "check_frames"):
        for fr in wand[kind]:
            fr["images"] = {n: p.replace(".pgm", ".png") for n, p in fr["images"].items()}
    json.dump(wand, open(os.path.join(out, "wand.json"), "w"), indent=1)
    truth["cameras"] = cams
    truth["renderer"] = "POV-Ray 3.7 (tools/povray/pov_spheres --spheres, supersample 3)"
    json.dump(truth, open(os.path.join(out, "truth.json"), "w"), indent=1)
    shutil.rmtree(geom)
    print(f"{out}: {len(wand['frames'])} frames + {len(wand['check_frames'])} check frames, {len(cams)} cameras")


if __name__ == "__main__":
    main()
