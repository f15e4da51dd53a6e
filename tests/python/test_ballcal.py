"""The Python module against the command line on the same frames: every record identical, to the last
printed digit (the same doubles), through detect, detect_arrays and detect_file; its camera and
PARAMS.json files; and its refusals."""
import json
import os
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
