"""The Python module against the command line on the same frames: every record identical, to the last
printed digit (the same doubles), through detect, detect_arrays and detect_file; its camera and
PARAMS.json files; and its refusals."""
import math
import json
import os
import re
import subprocess

import numpy as np
import pytest

import ballcal

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
CLI = os.path.join(ROOT, "build", "test", "ballcal")
OUT = os.path.join(ROOT, "build", "test", "python_frames")


def read_pgm(path):
    """A binary PGM as NumPy (uint8, or uint16 in host order), the plain way a user reads one."""
    with open(path, "rb") as f:
        data = f.read()
    fields, i = [], 2
    while len(fields) < 3:
        while data[i:i + 1].isspace():
            i += 1
        j = i
        while not data[j:j + 1].isspace():
            j += 1
        fields.append(int(data[i:j]))
        i = j
    w, h, maxval = fields
    raster = data[i + 1:]
    if maxval > 255:
        return np.frombuffer(raster, dtype=">u2", count=w * h).reshape(h, w).astype(np.uint16)
    return np.frombuffer(raster, dtype=np.uint8, count=w * h).reshape(h, w)


def cli(*args):
    out = subprocess.run([CLI, *args], check=True, capture_output=True, text=True).stdout
    return [json.loads(l) for l in out.splitlines() if l]


@pytest.fixture(scope="module")
def frames():
    os.makedirs(OUT, exist_ok=True)
    made = []
    for name, extra in (("f8", ["--random", "7"]), ("f12", ["--random", "5", "--bits", "12", "--k1", "-0.1"])):
        pgm = os.path.join(OUT, name + ".pgm")
        subprocess.run([CLI, "sphere", "render", *extra, "--width", "640", "--height", "480", "--fx", "900",
                        "--seed", "3", "-o", pgm, "--truth", os.path.join(OUT, name + ".json")],
                       check=True, capture_output=True)
        made.append((pgm, os.path.join(OUT, name + ".camera.yaml")))
    return made


def test_detect_identical_to_cli(frames):
    for pgm, cam in frames:
        img = read_pgm(pgm)
        det = ballcal.Detector(camera=cam, radius_mm=15)
        rec = det.detect(img, name=pgm)
        assert rec == cli("sphere", "detect", pgm, "--camera", cam, "--radius-mm", "15", "--json")[0]
        assert len(rec["spheres"]) >= 5
        assert "center_mm" in rec["spheres"][0]


def test_module_detect_and_arrays(frames):
    pgm, cam = frames[0]
    img = read_pgm(pgm)
    rec = ballcal.detect(img, camera=cam)
    want = cli("sphere", "detect", pgm, "--camera", cam, "--json")[0]
    want["image"] = "frame"
    assert rec == want
    arr = ballcal.Detector(camera=cam).detect_arrays(img)
    assert arr["u"].shape == (len(want["spheres"]),)
    assert list(arr["u"]) == [s["u"] for s in want["spheres"]]
    assert list(arr["v"]) == [s["v"] for s in want["spheres"]]
    assert list(arr["ellipse"][:, 2]) == [s["ellipse"]["a"] for s in want["spheres"]]
    assert list(arr["trusted"]) == [not s["flags"] for s in want["spheres"]]
    assert np.isnan(arr["center_mm"]).all()  # no radius given


def test_strided_view_and_float_engine(frames):
    pgm, cam = frames[1]
    img = read_pgm(pgm)
    wide = np.zeros((img.shape[0], img.shape[1] + 24), dtype=img.dtype)
    wide[:, 8:8 + img.shape[1]] = img
    view = wide[:, 8:8 + img.shape[1]]  # rows 24 pixels apart in memory
    assert not view.flags["C_CONTIGUOUS"]
    for engine in ("fixed", "float"):
        det = ballcal.Detector(camera=cam, engine=engine)
        want = cli("sphere", "detect", pgm, "--camera", cam, "--engine", engine, "--json")[0]
        assert det.detect(view, name=pgm) == want
        assert want["bits"] == 12  # the significant bits, found from the data as for the file


def test_detect_file(frames):
    for pgm, cam in frames:
        assert ballcal.Detector(camera=cam).detect_file(pgm) == cli("sphere", "detect", pgm, "--camera", cam, "--json")[0]


def test_refine_auto_as_the_cli():
    # lamp-lit spheres the core flags shaded: with a camera the module refines them by itself, as sphere detect
    # does, the same records; refine="none" is the core's answer
    d = "tests/data/povray/lamp_a/"
    rec = ballcal.Detector(camera=d + "camera.yaml").detect_file(d + "frame.png")
    assert rec == cli("sphere", "detect", d + "frame.png", "--camera", d + "camera.yaml", "--json")[0]
    assert [s["path"] for s in rec["spheres"]] == ["photometric"] * 6 and not rec["rejected"]
    # the 1 sigma: the fit's own and the lighting model's 0.15 of the 0.09-0.13 px move with a 0.004 px floor
    # in quadrature (0.015-0.021 px measured; the truth within 0.02 px)
    assert all(0 < s["center_sigma_px"] < 0.03 for s in rec["spheres"])
    assert all(abs(s["photometric"]["model_sigma_px"] - math.hypot(0.15 * s["photometric"]["shift_px"], 0.004))
               < 1e-9 for s in rec["spheres"])
    core = ballcal.Detector(camera=d + "camera.yaml", refine="none").detect_file(d + "frame.png")
    assert [s["path"] for s in core["spheres"]] == ["core"] * 6 and len(core["rejected"]) == 6


def test_camera_round_trip(frames, tmp_path):
    _, cam = frames[1]
    c = ballcal.load_camera(cam)
    assert c["camera_matrix"].shape == (3, 3) and c["width"] == 640 and c["height"] == 480
    assert c["distortion_coefficients"][0] == pytest.approx(-0.1)
    out = str(tmp_path / "cam.yaml")
    ballcal.save_camera(out, c["camera_matrix"], c["distortion_coefficients"], c["width"], c["height"])
    d = ballcal.load_camera(out)
    assert (d["camera_matrix"] == c["camera_matrix"]).all()
    assert (d["distortion_coefficients"] == c["distortion_coefficients"]).all()


def test_params_round_trip(tmp_path):
    p = {"format": "ballcal-params", "version": 1, "correction": "poly",
         "poly": {"principal": [320.0, 240.0], "a": [1e-6, 0, 1e-6, 1e-3, 0, 0.01], "b": [0, 1e-6, 1e-6, 0, 1e-3, 0.01]},
         "sphere_radius_mm": 15.0,
         "detect": {"polarity": "bright", "threshold": 0, "min_contrast": 25, "min_radius_px": 4, "max_radius_px": 400}}
    path = str(tmp_path / "PARAMS.json")
    ballcal.save_params(path, p)
    q = ballcal.load_params(path)
    assert q["poly"]["a"] == p["poly"]["a"] and q["detect"]["min_contrast"] == 25
    p["poly"]["a"][0] = float("nan")
    with pytest.raises(ValueError, match="PARAMS.json: Out of range float"):
        ballcal.save_params(path, p)
    p["poly"]["a"][0] = 1e-6
    p["detect"]["min_contrast"] = 999
    with pytest.raises(RuntimeError, match="PARAMS.json.*min_contrast"):
        ballcal.save_params(path, p)
    assert ballcal.load_params(path)["detect"]["min_contrast"] == 25  # the file was left as it was


def test_refusals(frames):
    pgm, cam = frames[0]
    img = read_pgm(pgm)
    det = ballcal.Detector(camera=cam)
    with pytest.raises(ValueError, match="2-D"):
        det.detect(np.zeros((4, 4, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="dtype float64"):
        det.detect(img.astype(np.float64))
    with pytest.raises(RuntimeError, match="but the camera"):
        det.detect(img[:400, :600].copy())
    with pytest.raises(ballcal.UsageError, match="exact needs a camera"):
        ballcal.Detector(correction="exact")
    with pytest.raises(RuntimeError, match="no such file"):
        ballcal.Detector(camera=os.path.join(OUT, "none.yaml"))


# Issue 36, part C: the Detector's settings go through the CLI's one check (make_detect_config), named as
# Python names them: radius_mm, not --radius-mm.
def no_flag(e):
    assert "--" not in str(e.value), str(e.value)


def test_settings_refused_by_name(frames):
    _, cam = frames[0]
    for kw, msg in ((dict(radius_mm=float("nan")), r"radius_mm: nan is not a finite number"),
                    (dict(radius_mm=-5), r"radius_mm: -5 is outside \[0, 10000\] mm \(0: no 3D centre\)"),
                    (dict(radius_mm=float("inf")), r"radius_mm: inf is not a finite number"),
                    (dict(min_contrast=-5), r"min_contrast: -5 is not a whole number in \[0, 255\] DN"),
                    (dict(min_contrast=300), r"min_contrast: 300 is not a whole number in \[0, 255\]"),
                    (dict(bits=17), r"bits: 17 is not a whole number in \[8, 16\] \(0: from the data\)"),
                    (dict(engine="double"), r"engine must be fixed or float, not 'double'")):
        with pytest.raises(ballcal.UsageError, match=msg) as e:
            ballcal.Detector(camera=cam, **kw)
        no_flag(e)
    with pytest.raises(ballcal.UsageError, match=r"correction exact needs a camera \(camera CAM.yaml or a camera in params\)") as e:
        ballcal.Detector(correction="exact")
    no_flag(e)
    with pytest.raises(ballcal.UsageError, match=r"radius_mm gives the 3D centre .* needs camera CAM.yaml") as e:
        ballcal.Detector(radius_mm=15)
    no_flag(e)
    with pytest.raises(ballcal.UsageError, match=r"refine photometric needs camera CAM.yaml") as e:
        ballcal.Detector(refine="photometric")
    no_flag(e)
    # the one-call form goes through the same check
    with pytest.raises(ballcal.UsageError, match=r"radius_mm: -5 is outside"):
        ballcal.detect(read_pgm(frames[0][0]), camera=cam, radius_mm=-5)
    # in range: taken (None and -1 are the params' min_contrast)
    for mc in (None, -1, 0, 255):
        ballcal.Detector(camera=cam, radius_mm=15, bits=12, min_contrast=mc)


def test_frames_refused_by_name(frames):
    pgm, cam = frames[0]
    det = ballcal.Detector()
    for shape in ((0, 0), (0, 640), (480, 0)):
        with pytest.raises(ValueError, match=r"image: the array is empty \(%dx%d\)" % (shape[1], shape[0])):
            det.detect(np.zeros(shape, dtype=np.uint8))
    # rows 2^32 and 2^33 bytes apart: refused by name before a pixel is read (was truncated to 32 bits)
    base = np.zeros(16, dtype=np.uint8)
    for s in (2 ** 32, 2 ** 33):
        view = np.lib.stride_tricks.as_strided(base, shape=(480, 640), strides=(s, 1))
        with pytest.raises(ValueError, match=r"image: rows %d bytes apart, above 4294967295, the most the core's 32-bit row stride holds" % s):
            det.detect(view)
    # 12-bit data with a pixel above 12 bits, bits given to detect or to the Detector
    img = np.full((480, 640), 100, dtype=np.uint16)
    img[3, 5] = 5000
    with pytest.raises(RuntimeError, match=r"frame: pixel \(5, 3\) is 5000, above bits 12 \(max 4095\)"):
        det.detect(img, bits=12)
    with pytest.raises(RuntimeError, match=r"f16: pixel \(5, 3\) is 5000, above bits 12"):
        ballcal.Detector(bits=12).detect(img, name="f16")
    assert det.detect(img, bits=13)["bits"] == 13  # within 13 bits: measured


def test_save_camera_checked_before_writing(frames, tmp_path):
    _, cam = frames[1]
    c = ballcal.load_camera(cam)
    K, D = c["camera_matrix"], c["distortion_coefficients"]
    out = str(tmp_path / "cam.yaml")
    ballcal.save_camera(out, K, D.reshape(1, 5), 640, 480)  # OpenCV's (1, 5) distortion is taken
    before = open(out, "rb").read()
    assert (ballcal.load_camera(out)["distortion_coefficients"] == D).all()

    def refused(msg, k=K, d=D, w=640, h=480, path=out):
        with pytest.raises(ValueError, match=msg):
            ballcal.save_camera(path, k, d, w, h)

    skew = K.copy(); skew[0, 1] = 0.5  # was written as 0
    refused(r"camera_matrix\[0\]\[1\] is 0.5: a skew, which ballcal's camera model does not hold \(it must be 0\) \(nothing written to .*cam.yaml\)", k=skew)
    k22 = K.copy(); k22[2, 2] = 0  # was written as 1
    refused(r"camera_matrix\[2\]\[2\] is 0, must be 1", k=k22)
    k10 = K.copy(); k10[1, 0] = 2
    refused(r"camera_matrix\[1\]\[0\] is 2, must be 0", k=k10)
    knan = K.copy(); knan[0, 2] = float("nan")
    refused(r"camera_matrix\[0\]\[2\] is nan: not a finite number", k=knan)
    dinf = D.copy(); dinf[1] = float("inf")
    refused(r"distortion_coefficients\[1\] is inf: not a finite number", d=dinf)
    refused(r"width -1 is outside 0..65535", w=-1)
    assert open(out, "rb").read() == before  # every refusal left the file as it was
    # a focal length the reader refuses: was written, then refused on reading back, the file left on disk
    kf = K.copy(); kf[0, 0] = 5
    new = str(tmp_path / "new.yaml")
    refused(r"camera_matrix: fx 5 is outside 16..32767 px \(nothing written to .*new.yaml\)", k=kf, path=new)
    assert sorted(os.listdir(tmp_path)) == ["cam.yaml"]  # no file, no temporary left behind


def test_wand(tmp_path):
    """Detector(wand=...) is sphere detect --wand: each frame's balls named, each with its 3D centre."""
    out = str(tmp_path / "wand")
    subprocess.run([CLI, "sphere", "wand-simulate", "-o", out, "--cameras", "2", "--frames", "2", "--heldout", "0",
                    "--width", "480", "--height", "360", "--f", "520", "--distance-mm", "800"],
                   check=True, capture_output=True)
    cam, wand = os.path.join(out, "cam0.truth.yaml"), os.path.join(out, "wand.json")
    det = ballcal.Detector(camera=cam, wand=wand)
    for f in ("f0000.pgm", "f0001.pgm"):
        pgm = os.path.join(out, "cam0", f)
        rec = det.detect(read_pgm(pgm), name=pgm)
        assert rec == cli("sphere", "detect", pgm, "--camera", cam, "--wand", wand, "--json")[0]
        assert rec["wand"]["found"] and [b["name"] for b in rec["wand"]["balls"]] == ["A", "B"]
        assert abs(rec["wand"]["lengths_mm"][0] - 250) < 2
        assert all("center_mm" in rec["spheres"][b["sphere"]] for b in rec["wand"]["balls"])
    with pytest.raises(ballcal.UsageError, match=r"wand gives each ball its own radius from WAND.json: leave out radius_mm"):
        ballcal.Detector(camera=cam, wand=wand, radius_mm=15)
    with pytest.raises(ballcal.UsageError, match=r"wand names the balls by their 3D centres: it needs camera CAM.yaml"):
        ballcal.Detector(wand=wand)


def test_params_correction_obeyed(frames, tmp_path):
    """A params file's correction is what Detector(params=...) applies, as sphere detect --params does."""
    pgm, cam = frames[1]  # k1 -0.1: exact centres differ from the ellipse centres
    img = read_pgm(pgm)
    c = ballcal.load_camera(cam)
    K = c["camera_matrix"]
    camera = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "width": 640, "height": 480,
              "distortion": list(c["distortion_coefficients"])}
    exact_centres = ballcal.Detector(camera=cam).detect(img)["spheres"]
    for corr in ("exact", "none"):
        path = str(tmp_path / ("%s.json" % corr))
        ballcal.save_params(path, {"format": "ballcal-params", "version": 1, "correction": corr, "camera": camera})
        rec = ballcal.Detector(params=path).detect(img, name=pgm)
        assert rec["correction"] == corr
        assert rec == cli("sphere", "detect", pgm, "--params", path, "--json")[0]
        s = rec["spheres"]
        assert len(s) == len(exact_centres) >= 5
        if corr == "exact":
            assert [(x["u"], x["v"]) for x in s] == [(x["u"], x["v"]) for x in exact_centres]
            assert max(abs(x["u"] - x["ellipse"]["cx"]) + abs(x["v"] - x["ellipse"]["cy"]) for x in s) > 0.05
        else:
            assert all(x["u"] == x["ellipse"]["cx"] and x["v"] == x["ellipse"]["cy"] for x in s)


def test_numbers_refused_in_the_apis_words():
    # bits and min_contrast as Python gives them: 12.7 is the C API's message, not pybind11's TypeError
    cam = os.path.join(ROOT, "tests", "data", "povray", "spheres_a.camera.yaml")
    for kw, needle in [({"bits": 12.7}, "bits: 12.7 is not a whole number in [8, 16]"),
                       ({"min_contrast": 20.5}, "min_contrast: 20.5 is not a whole number"),
                       ({"bits": 2 ** 40}, "bits: "),
                       ({"bits": "12"}, "bits: must be a number, not str"),
                       ({"camera": cam + "\0x"}, "camera: the path holds a NUL byte")]:
        with pytest.raises(ValueError, match=re.escape(needle)):
            ballcal.Detector(**({"camera": cam} | kw))
    d = ballcal.Detector(camera=cam, bits=np.float64(12), min_contrast=np.int64(20))
    with pytest.raises(ValueError, match=re.escape("bits: 12.7 is not a whole number")):
        d.detect(np.zeros((64, 64), np.uint16), bits=12.7)


def _tree(d):
    """Every file under d by its relative path, with its bytes."""
    out = {}
    for root, _, names in os.walk(d):
        for n in names:
            p = os.path.join(root, n)
            with open(p, "rb") as f:
                out[os.path.relpath(p, d)] = f.read()
    return out


def _same_as_cli(args, out, call):
    """call() (the module) returns what `ballcal ARGS -o OUT --json` prints, and writes the same files."""
    import shutil
    shutil.rmtree(out, ignore_errors=True)
    printed = subprocess.run([CLI, *args, "-o", out, "--json"], check=True, capture_output=True, text=True).stdout
    cli_files = _tree(out)
    shutil.rmtree(out)
    got = call()
    assert got == json.loads(printed)
    assert _tree(out) == cli_files and len(cli_files) >= 6


def test_calibrations_as_the_cli(tmp_path):
    """calibrate_camera and calibrate_wand are the commands' own calls (issue 37)."""
    rig, wand = str(tmp_path / "rig"), str(tmp_path / "wand")
    subprocess.run([CLI, "sphere", "rig-simulate", "-o", rig, "--cameras", "1", "--positions", "7", "--heldout", "2"],
                   check=True, capture_output=True)
    out = str(tmp_path / "cam_out")
    _same_as_cli(["sphere", "calibrate-camera", rig + "/rig.json", "--truth", rig + "/truth.json"], out,
                 lambda: ballcal.calibrate_camera(rig + "/rig.json", out=out, truth=rig + "/truth.json"))
    subprocess.run([CLI, "sphere", "wand-simulate", "-o", wand, "--cameras", "2", "--separation-deg", "40",
                    "--frames", "10", "--heldout", "1", "--width", "480", "--height", "360", "--f", "520"],
                   check=True, capture_output=True)
    out = str(tmp_path / "wand_out")
    _same_as_cli(["sphere", "calibrate-wand", wand + "/wand.json", "--axis", "0,4"], out,
                 lambda: ballcal.calibrate_wand(wand + "/wand.json", out=out, axis=(0, 4)))
    ls = str(tmp_path / "ls")
    subprocess.run([CLI, "linescan", "simulate", "-o", ls, "--noise", "1"], check=True, capture_output=True)
    out = str(tmp_path / "ls_out")
    printed = subprocess.run([CLI, "linescan", "calibrate", ls + "/frames.json", "-o", out + ".json", "--json"],
                             check=True, capture_output=True, text=True).stdout
    with open(out + ".json", "rb") as f:
        model = f.read()
    os.remove(out + ".json")
    assert ballcal.calibrate_linescan(ls + "/frames.json", out=out + ".json") == json.loads(printed)
    with open(out + ".json", "rb") as f:
        assert f.read() == model
    with pytest.raises(ballcal.UsageError, match=r"features must be exact or paper"):
        ballcal.calibrate_linescan(ls + "/frames.json", features="wang")
    with pytest.raises(ballcal.UsageError, match=r"max_rms_px must be in 0.001..1000"):
        ballcal.calibrate_camera(rig + "/rig.json", max_rms_px=0)
    with pytest.raises(RuntimeError, match=r"axis: F1 and F2 are both frame 2"):
        ballcal.calibrate_wand(wand + "/wand.json", axis=(2, 2))
    with pytest.raises(RuntimeError, match=r"nothere.json"):
        ballcal.calibrate_camera(str(tmp_path / "nothere.json"))


def cli_json(*args):
    """What a command prints with --json, parsed whole."""
    return json.loads(subprocess.run([CLI, *args], check=True, capture_output=True, text=True).stdout)


def _as_lists(report):
    """A report of arrays=True as the JSON text gives it: NumPy arrays as lists, and without the
    camera_matrix and distortion_coefficients that arrays=True adds beside fx, fy, cx, cy and dist."""
    back = json.loads(json.dumps(report, default=lambda a: a.tolist()))
    for c in back.get("cameras", []):
        c.pop("camera_matrix", None)
        c.pop("distortion_coefficients", None)
    return back


def test_calibrations_from_arrays(tmp_path):
    """The calibrations on frames in memory (issue 37): the input file's content as a dict, the images as
    NumPy arrays by the names it gives them (each read the plain way, read_pgm); with arrays=True the numbers
    come back as NumPy arrays (and K, D as OpenCV takes them). The report is the command's, number for
    number, but for the input's name ("rig", "wand", "frames" where the file's path stood)."""
    rig, wand, ls = str(tmp_path / "rig"), str(tmp_path / "wand"), str(tmp_path / "ls")
    subprocess.run([CLI, "sphere", "rig-simulate", "-o", rig, "--cameras", "1", "--positions", "7", "--heldout", "2"],
                   check=True, capture_output=True)
    # RIG.json with its CSV's rows inline, as [image, x_mm, y_mm, z_mm], each image at its full path
    with open(rig + "/rig.json") as f:
        desc = json.load(f)
    for cam in desc["cameras"]:
        with open(os.path.join(rig, cam["positions"])) as f:
            rows = [line.strip().split(",") for line in f if line.strip()][1:]
        cam["positions"] = [[os.path.join(rig, r[0])] + [float(x) for x in r[1:]] for r in rows]
    images = {r[0]: read_pgm(r[0]) for c in desc["cameras"] for r in c["positions"]}
    printed = cli_json("sphere", "calibrate-camera", rig + "/rig.json", "--truth", rig + "/truth.json", "--json")
    got = ballcal.calibrate_camera(desc, truth=rig + "/truth.json", images=images, arrays=True)
    c, k = printed["cameras"][0], got["cameras"][0]["camera_matrix"]
    assert isinstance(k, np.ndarray) and k.shape == (3, 3) and k.dtype == np.float64
    assert k.tolist() == [[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]]
    assert got["cameras"][0]["distortion_coefficients"].tolist() == c["dist"]
    assert isinstance(got["cameras"][0]["tvec_stage_to_camera_mm"], np.ndarray)
    assert got["rig"] == "rig"
    assert _as_lists(got) == printed | {"rig": "rig"}
    # 16-bit frames (12 bits of data): the same as the command on the same pixels written as 16-bit PGMs
    rig16 = str(tmp_path / "rig16")
    os.makedirs(rig16 + "/cam0")
    desc16 = json.loads(json.dumps(desc))
    images16 = {}
    for row in desc16["cameras"][0]["positions"]:
        px = images[row[0]].astype(np.uint16) * 16 + 7
        row[0] = os.path.join(rig16, "cam0", os.path.basename(row[0]))
        with open(row[0], "wb") as f:
            f.write(b"P5 %d %d 4095\n" % (px.shape[1], px.shape[0]) + px.astype(">u2").tobytes())
        images16[row[0]] = px
    with open(rig16 + "/rig.json", "w") as f:
        json.dump(desc16, f)
    printed16 = cli_json("sphere", "calibrate-camera", rig16 + "/rig.json", "--json")
    assert _as_lists(ballcal.calibrate_camera(desc16, images=images16, arrays=True)) == printed16 | {"rig": "rig"}
    # every image the input names must be given: a missing one is named, and no file is read in its place
    first = desc["cameras"][0]["positions"][0][0]
    with pytest.raises(RuntimeError, match=re.escape(first + ": is not among the %d images given in memory"
                                                     % (len(images) - 1))):
        ballcal.calibrate_camera(desc, images={n: a for n, a in images.items() if n != first})
    nan = json.loads(json.dumps(desc))
    nan["cameras"][0]["positions"][1][1] = float("nan")
    with pytest.raises(ValueError, match=re.escape("rig: Out of range float values are not JSON compliant (it "
                                                   "holds a NaN or an infinity")):
        ballcal.calibrate_camera(nan, images=images)
    with pytest.raises(ValueError, match=re.escape("images['" + first + "']: a 2-D array")):
        ballcal.calibrate_camera(desc, images=images | {first: np.zeros((4, 64, 64), np.uint8)})

    subprocess.run([CLI, "sphere", "wand-simulate", "-o", wand, "--cameras", "2", "--separation-deg", "40",
                    "--frames", "10", "--heldout", "1", "--width", "480", "--height", "360", "--f", "520"],
                   check=True, capture_output=True)
    with open(wand + "/wand.json") as f:
        desc = json.load(f)
    for key in ("frames", "check_frames"):
        for fr in desc.get(key, []):
            fr["images"] = {c: os.path.join(wand, p) for c, p in fr["images"].items()}
    images = {p: read_pgm(p) for key in ("frames", "check_frames") for fr in desc.get(key, [])
              for p in fr["images"].values()}
    printed = cli_json("sphere", "calibrate-wand", wand + "/wand.json", "--axis", "0,4", "--json")
    got = ballcal.calibrate_wand(desc, axis=(0, 4), images=images, arrays=True)
    assert isinstance(got["cameras"][1]["camera_matrix"], np.ndarray)
    assert _as_lists(got) == printed | {"wand": "wand"}

    subprocess.run([CLI, "linescan", "simulate", "-o", ls, "--noise", "1"], check=True, capture_output=True)
    with open(ls + "/frames.json") as f:
        desc = json.load(f)
    for fr in desc["frames"]:
        fr["image"] = os.path.join(ls, fr["image"])
    with open(os.path.join(ls, desc["pattern"])) as f:
        desc["pattern"] = json.load(f)  # inline: pattern.json's content
    images = {fr["image"]: ballcal.read_image(fr["image"]) for fr in desc["frames"]}
    printed = cli_json("linescan", "calibrate", ls + "/frames.json", "--json")
    got = ballcal.calibrate_linescan(desc, images=images)
    assert got["inputs"]["frames_json"] == "frames"
    got["inputs"]["frames_json"] = printed["inputs"]["frames_json"]
    assert got == printed
