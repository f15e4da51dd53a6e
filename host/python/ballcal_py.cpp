// The Python module `ballcal` (pybind11, NumPy): sphere detection on frames in memory through the same
// Detector as the command line, and the camera YAML and PARAMS.json files. Built by `make python`
// (and by make test, sanitized); docs/library.md shows its use.
#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "camcal/calibrate.h"
#include "linescan/linescan.h"
#include "common/camera.h"
#include "common/ceres_log.h"
#include "common/exit_codes.h"
#include "common/image_io.h"
#include "common/output.h"
#include "sphere/detector.h"
#include "python/py_convert.h"

namespace py = pybind11;
using nlohmann::json;

namespace
{

// The Detector's arguments: sphere detect's options by the names of the C API's keys, and checked by the
// same make_detect_config (messages name radius_mm, not --radius-mm). min_contrast None: the params'.
struct DetectArgs {
    std::string camera, params, correction, engine = "fixed", polarity = "auto", refine = "auto";
    double radius_mm = 0;
    int bits = 0;
    std::optional<int> min_contrast;
    std::string wand;
};

ballcal::DetectSettings settings(const DetectArgs &args)
{
    // a path with a NUL byte would be cut there by the file system and another file read
    for (const auto &kv : {std::make_pair("camera", &args.camera), std::make_pair("params", &args.params),
                           std::make_pair("wand", &args.wand)})
        if (kv.second->find('\0') != std::string::npos)
            throw ballcal::UsageError(std::string(kv.first) + ": the path holds a NUL byte");
    ballcal::DetectSettings s;
    s.words = ballcal::OptionWords::keys;
    s.camera = args.camera;
    s.params = args.params;
    s.correction = args.correction;
    s.engine = args.engine;
    s.polarity = args.polarity;
    s.refine = args.refine;
    s.radius_mm = args.radius_mm;
    s.bits = args.bits;
    s.min_contrast = args.min_contrast ? *args.min_contrast : -1;
    s.wand = args.wand;
    return s;
}

class PyDetector
{
  public:
    explicit PyDetector(const DetectArgs &a)
        : det_(ballcal::make_detect_config(settings(a))),
          record_spheres_(det_.config().refines_any()) // photometric fits: the engine's JSON writes them
    {
        det_.set_record_spheres(record_spheres_);
    }

    // The frame's record, as `sphere detect --json` prints it, parsed.
    py::dict detect(const py::array &image, const std::string &name, const py::object &bits)
    {
        return record(run(image, name, whole_arg(bits, "bits", 0)));
    }

    // The spheres as NumPy arrays (one entry per sphere, in the record's order) and the record.
    py::dict detect_arrays(const py::array &image, const std::string &name, const py::object &bits_arg)
    {
        const ballcal::FrameReport r = run(image, name, whole_arg(bits_arg, "bits", 0));
        const size_t n = r.fo.spheres.size();
        py::array_t<double> u(n), v(n), uu(n), vu(n), rms(n), ell({n, size_t(5)}), c3({n, size_t(3)});
        py::array_t<uint32_t> flags(n);
        py::array_t<bool> trusted(n);
        for (size_t i = 0; i < n; i++) {
            const auto &s = r.fo.spheres[i];
            // the record's values (record_value: the shortest decimals of the core's Q16 numbers)
            using ballcal::record_value;
            u.mutable_at(i) = record_value(s.u);
            v.mutable_at(i) = record_value(s.v);
            uu.mutable_at(i) = record_value(s.u_und);
            vu.mutable_at(i) = record_value(s.v_und);
            rms.mutable_at(i) = record_value(s.fit_rms);
            const double e[5] = {s.ecx, s.ecy, s.ea, s.eb, s.eangle};
            for (size_t k = 0; k < 5; k++) ell.mutable_at(i, k) = record_value(e[k]);
            for (size_t k = 0; k < 3; k++)
                c3.mutable_at(i, k) = s.has_3d ? record_value(s.center_mm[k]) : NAN;
            flags.mutable_at(i) = s.flags;
            trusted.mutable_at(i) = !(s.flags & ~BC_FLAGS_INFO);
        }
        py::dict d;
        d["u"] = u;
        d["v"] = v;
        d["u_undistorted"] = uu;
        d["v_undistorted"] = vu;
        d["ellipse"] = ell;
        d["fit_rms_px"] = rms;
        d["center_mm"] = c3;
        d["flags"] = flags;
        d["trusted"] = trusted;
        d["record"] = record(r);
        return d;
    }

    py::dict detect_file(const std::string &path)
    {
        ballcal::FrameReport r;
        {
            py::gil_scoped_release nogil;
            reader_.read(path, img_);
            det_.prepare(img_, path);
            r = det_.measure(img_, path);
        }
        return record(r);
    }

    // make bench: the median time of the core alone (bc_detect_spheres) on this frame, in this process
    // and on the same memory as detect() reads, over reps runs after one warm-up; 8-bit frames only.
    double core_ms(const py::array_t<uint8_t> &image, int reps)
    {
        if (image.ndim() != 2 || reps < 1) throw py::value_error("core_ms: a 2-D uint8 frame and reps >= 1");
        bc_frame f{};
        f.data = image.data();
        f.width = uint32_t(image.shape(1));
        f.height = uint32_t(image.shape(0));
        f.stride = uint32_t(image.strides(0));
        f.bits = 8;
        auto ws = std::make_unique<bc_workspace>();
        auto r = std::make_unique<bc_result>();
        std::vector<double> t;
        py::gil_scoped_release nogil;
        for (int k = 0; k <= reps; k++) {
            const auto a = std::chrono::steady_clock::now();
            const int err = bc_detect_spheres(&f, &det_.config().bp, ws.get(), r.get());
            const auto b = std::chrono::steady_clock::now();
            if (err) throw std::runtime_error(std::string("core: ") + bc_strerror(err));
            if (k) t.push_back(std::chrono::duration<double, std::milli>(b - a).count());
        }
        std::nth_element(t.begin(), t.begin() + long(t.size() / 2), t.end());
        return t[t.size() / 2];
    }

  private:
    // The record as a dict: the frame's fields from the engine's JSON, the spheres written straight from
    // their numbers (sphere_fields, the same keys and values as --json; a third of the cost).
    py::dict record(const ballcal::FrameReport &r) const
    {
        py::dict d = to_py(r.record);
        if (!record_spheres_) {
            py::list l(r.fo.spheres.size());
            for (size_t i = 0; i < r.fo.spheres.size(); i++) {
                py::dict sd;
                PyOut out{{sd.ptr()}};
                ballcal::sphere_fields(r.fo.spheres[i], out);
                if (!out.ok) throw py::error_already_set();
                l[i] = sd;
            }
            d["spheres"] = l; // the key is in place already: its position (sorted) is kept
        }
        return d;
    }

    ballcal::FrameReport run(const py::array &image, const std::string &name, int bits)
    {
        const bool u8 = check_frame_array(image, "image");
        const auto h = size_t(image.shape(0)), w = size_t(image.shape(1));
        const int cfg_bits = det_.config().settings.bits;
        if (bits == 0) bits = cfg_bits;
        bc_frame f{};
        f.data = image.data();
        f.width = uint32_t(w);
        f.height = uint32_t(h);
        f.stride = uint32_t(image.strides(0));
        ballcal::FrameReport r;
        {
            py::gil_scoped_release nogil;
            if (u8) {
                if (bits && bits != 8)
                    throw ballcal::UsageError("image: uint8 data is 8-bit; bits " + std::to_string(bits) +
                                              " needs uint16");
                f.bits = 8;
            } else if (bits) {
                if (bits < 9 || bits > 16)
                    throw ballcal::UsageError("image: uint16 data needs bits 9..16, not " +
                                              std::to_string(bits));
                f.bits = uint8_t(bits);
            } else
                f.bits = ballcal::significant_bits(static_cast<const uint16_t *>(image.data()), f.width,
                                                   f.height, f.stride);
            if (bits)
                det_.check_frame(f, name); // the camera's size, and no pixel above bits
            else
                det_.check_size(f.width, f.height, name);
            r = det_.measure(f, name);
        }
        return r;
    }

    ballcal::Detector det_;
    bool record_spheres_;
    ballcal::ImageReader reader_;
    ballcal::Image img_;
};

py::dict camera_dict(const ballcal::Camera &cam)
{
    py::array_t<double> k({3, 3}), d(5);
    const double m[9] = {cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1};
    for (size_t i = 0; i < 9; i++) k.mutable_at(i / 3, i % 3) = m[i];
    for (size_t i = 0; i < 5; i++) d.mutable_at(i) = cam.dist[i];
    py::dict o;
    o["width"] = cam.width;
    o["height"] = cam.height;
    o["camera_matrix"] = k;
    o["distortion_coefficients"] = d;
    return o;
}

// save_camera: every value checked before anything is written, in the caller's words (camera_matrix[0][1],
// not a file's line), so that a refused call leaves no file and an existing one as it was; the text is
// read back through the camera reader before it replaces the file.
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>; // any shape, C order

void save_camera(const std::string &path, const DoubleArray &k, const DoubleArray &d, int width, int height)
{
    auto refuse = [&](const std::string &what) {
        throw py::value_error(what + " (nothing written to " + path + ")");
    };
    auto num = [](double v) {
        char b[32];
        std::snprintf(b, sizeof b, "%.15g", v);
        return std::string(b);
    };
    if (k.ndim() != 2 || k.shape(0) != 3 || k.shape(1) != 3) refuse("camera_matrix must be 3x3");
    if (d.size() < 4 || d.size() > 5) // (5,) or OpenCV's (1, 5)
        refuse("distortion_coefficients: 4 or 5 values (k1 k2 p1 p2 [k3])");
    for (ssize_t i = 0; i < 3; i++)
        for (ssize_t j = 0; j < 3; j++) {
            const double v = k.at(i, j);
            const std::string at =
                "camera_matrix[" + std::to_string(i) + "][" + std::to_string(j) + "] is " + num(v);
            if (!std::isfinite(v)) refuse(at + ": not a finite number");
            if (i == 0 && j == 1 && v != 0)
                refuse(at + ": a skew, which ballcal's camera model does not hold (it must be 0)");
            const bool fixed = i > j || (i == 2 && j == 2); // the entries that are not parameters
            const double must = i == 2 && j == 2 ? 1 : 0;
            if (fixed && v != must)
                refuse(at + ", must be " + num(must) + " (a camera matrix is [fx 0 cx; 0 fy cy; 0 0 1])");
        }
    ballcal::Camera c;
    c.fx = k.at(0, 0);
    c.fy = k.at(1, 1);
    c.cx = k.at(0, 2);
    c.cy = k.at(1, 2);
    for (const auto &[v, n] : {std::pair{c.fx, "fx"}, std::pair{c.fy, "fy"}})
        if (v < 16 || v > 32767)
            refuse("camera_matrix: " + std::string(n) + " " + num(v) + " is outside 16..32767 px");
    for (ssize_t i = 0; i < d.size(); i++) {
        const double v = d.data()[i];
        const std::string at = "distortion_coefficients[" + std::to_string(i) + "] is " + num(v);
        if (!std::isfinite(v)) refuse(at + ": not a finite number");
        if (std::fabs(v) >= 8) refuse(at + ", outside +-8");
        c.dist[size_t(i)] = v;
    }
    for (const auto &[v, n] : {std::pair{width, "width"}, std::pair{height, "height"}})
        if (v < 0 || v > 65535)
            refuse(std::string(n) + " " + std::to_string(v) + " is outside 0..65535 (0: unknown)");
    c.width = width;
    c.height = height;
    // the text in memory (FileStorage's own writer), read back by the reader ballcal uses, then written
    const bool as_json = path.size() >= 5 && path.compare(path.size() - 5, 5, ".json") == 0;
    cv::FileStorage fs(as_json ? ".json" : ".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
    fs << "image_width" << c.width << "image_height" << c.height;
    fs << "camera_matrix" << cv::Mat(cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1));
    fs << "distortion_coefficients"
       << cv::Mat(cv::Matx<double, 1, 5>(c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]));
    const std::string text = fs.releaseAndGetString();
    (void)ballcal::parse_camera_yaml(text, path);
    ballcal::write_text_file(path, text, "camera file");
}

} // namespace

// The module's table of functions and classes, over 80 lines by design: one binding per entry of
// docs/library.md, in its order.
PYBIND11_MODULE(ballcal, m)
{
    m.doc() =
        "ballcal: sphere-centre measurement (the fixed-point core of the board, and its double reference) "
        "on NumPy frames, with the same results as `ballcal sphere detect --json`";
    py::register_exception<ballcal::UsageError>(m, "UsageError", PyExc_ValueError);
    ballcal::quiet_ceres_logging();
    m.attr("__version__") = "0.1.0";

    py::class_<PyDetector>(
        m, "Detector",
        "A detector made once from sphere detect's options (files are read here), for many "
        "frames. Not for concurrent use: one per thread (the GIL is released while it "
        "measures).")
        .def(py::init([](const std::string &camera, const std::string &params, const std::string &correction,
                         const std::string &engine, const std::string &polarity, const std::string &refine,
                         double radius_mm, const py::object &bits, const py::object &min_contrast,
                         const std::string &wand) {
                 const int mc = whole_arg(min_contrast, "min_contrast", -1);
                 return std::make_unique<PyDetector>(DetectArgs{
                     camera, params, correction, engine, polarity, refine, radius_mm,
                     whole_arg(bits, "bits", 0), mc < 0 ? std::nullopt : std::optional<int>(mc), wand});
             }),
             py::arg("camera") = "", py::arg("params") = "", py::arg("correction") = "",
             py::arg("engine") = "fixed", py::arg("polarity") = "auto", py::arg("refine") = "auto",
             py::arg("radius_mm") = 0.0, py::arg("bits") = 0, py::arg("min_contrast") = py::none(),
             py::arg("wand") = "",
             "sphere detect's options by the C API's names: camera (CAM.yaml), params (PARAMS.json), "
             "correction (exact | poly | none), engine (fixed | float), polarity (auto | bright | dark), "
             "refine (auto: with a camera, the spheres the core flags shaded, model_mismatch or imprecise "
             "refined "
             "photometrically, else the core's answer | none | photometric: every sphere), radius_mm "
             "(0..10000, 0: no 3D centre), bits (8..16, 0: from "
             "the data), min_contrast (0..255 DN at 8-bit scale, None: the params'), wand (WAND.json: "
             "name the balls of each frame, as sphere detect --wand).")
        .def("detect", &PyDetector::detect, py::arg("image"), py::arg("name") = "frame", py::arg("bits") = 0,
             "Measures a 2-D uint8 or uint16 frame; returns the record `sphere detect --json` prints for it "
             "(a dict). bits: significant bits of uint16 data (0: from the data, as for files).")
        .def("detect_arrays", &PyDetector::detect_arrays, py::arg("image"), py::arg("name") = "frame",
             py::arg("bits") = 0,
             "The same, with the spheres as arrays: u, v, u_undistorted, v_undistorted, ellipse (n x 5: cx, "
             "cy, "
             "a, b, angle_deg), fit_rms_px, center_mm (n x 3, NaN without radius_mm), flags, trusted; and "
             "'record'.")
        .def("_core_ms", &PyDetector::core_ms, py::arg("image"), py::arg("reps") = 100,
             "make bench: the core alone on this frame, median ms (not for users: no result)")
        .def("detect_file", &PyDetector::detect_file, py::arg("path"),
             "Reads and measures an image file (PGM, PNG, TIFF) as `sphere detect FILE --json` does.");

    m.def(
        "detect",
        [](const py::array &image, const std::string &camera, const std::string &params,
           const std::string &correction, const std::string &engine, double radius_mm,
           const py::object &bits) {
            DetectArgs a;
            a.camera = camera;
            a.params = params;
            a.correction = correction;
            a.engine = engine;
            a.radius_mm = radius_mm;
            PyDetector d(a);
            return d.detect(image, "frame", bits);
        },
        py::arg("image"), py::arg("camera") = "", py::arg("params") = "", py::arg("correction") = "",
        py::arg("engine") = "fixed", py::arg("radius_mm") = 0.0, py::arg("bits") = 0,
        "One frame, one call: Detector(camera=..., ...).detect(image). For many frames make a Detector "
        "once.");

    m.def(
        "load_camera", [](const std::string &path) { return camera_dict(ballcal::load_camera_yaml(path)); },
        py::arg("path"),
        "An OpenCV FileStorage camera (YAML or JSON): width, height, camera_matrix (3x3), "
        "distortion_coefficients (k1 k2 p1 p2 k3).");
    m.def("save_camera", &save_camera, py::arg("path"), py::arg("camera_matrix"),
          py::arg("distortion_coefficients"), py::arg("width") = 0, py::arg("height") = 0,
          "Writes an OpenCV FileStorage camera file (JSON for a .json path, else YAML), whole or not at all, "
          "after the checks load_camera makes: K = [fx 0 cx; 0 fy cy; 0 0 1] (no skew), finite values, "
          "fx and fy in 16..32767 px, distortion k1 k2 p1 p2 [k3] within +-8, width and height 0..65535.");
    m.def(
        "load_params",
        [](const std::string &path) {
            return to_py(ballcal::params_to_json(ballcal::load_params_json(path)));
        },
        py::arg("path"),
        "A PARAMS.json (docs/formats.md) as a dict, checked as the board's flasher checks it.");
    m.def(
        "save_params",
        [](const std::string &path, const py::dict &p) {
            const ballcal::Params q = ballcal::parse_params_json(from_py(p, path).dump(), path);
            (void)ballcal::to_fixed(q, path); // refuses values the board cannot hold
            ballcal::write_text_file(path, ballcal::params_to_json(q).dump(2) + "\n", "parameter file");
        },
        py::arg("path"), py::arg("params"), "Writes a PARAMS.json after the checks load_params makes.");

    // The calibrations (camcal/calibrate.h): the same two calls as the command line, so the dict is the
    // JSON `--json` prints and the output folder the same files, byte for byte (tests/python). The GIL is
    // released while they measure and solve. Each input is its file, or the file's content as a dict with
    // the frames in memory (`images`); `arrays` gives the report's numbers as NumPy arrays.
    static const char *kInput =
        " The input: its file's path, or the file's content as a dict (docs/formats.md; a rig's positions "
        "then inline rows [image, x_mm, y_mm, z_mm]); images: None (the files it names) or a dict of name -> "
        "2-D uint8/uint16 array holding every image it names, by those names (no file is read in their "
        "place); arrays: every list of numbers in the result a NumPy array (as numpy.asarray of the list: "
        "rvec, tvec, covariances), and each camera's camera_matrix (3x3) and distortion_coefficients beside "
        "its fx, fy, cx, cy and dist.";
    m.def(
        "calibrate_camera",
        [](const py::object &rig, const std::string &out, const std::string &truth, bool compare_opencv,
           double max_rms_px, const py::object &images, bool arrays) {
            check_range(max_rms_px, 1e-3, 1e3, "max_rms_px", "0.001..1000");
            const CalibrationInput in = calibration_input(rig, "rig", images);
            ballcal::CameraCalibrationOptions o;
            o.rig = in.name;
            o.text = in.text;
            o.images = &in.images; // holding none: the files
            o.truth = truth;
            o.opencv = compare_opencv;
            o.max_rms_px = max_rms_px;
            return without_gil(
                [&] {
                    ballcal::OutDir dir(out);
                    return ballcal::report_camera_calibration(ballcal::calibrate_camera(o), dir);
                },
                arrays);
        },
        py::arg("rig"), py::arg("out") = "", py::arg("truth") = "", py::arg("compare_opencv") = false,
        py::arg("max_rms_px") = 0.5, py::arg("images") = py::none(), py::arg("arrays") = false,
        (std::string("`ballcal sphere calibrate-camera RIG.json` (docs/camcal.md): every camera of the rig from "
                     "its spheres at stage positions; returns calibration.json's content as a dict (what --json "
                     "prints). out: the output folder (<camera>.yaml, .pose.yaml, the stereo pairs, the views "
                     "and the plots), written whole once every check passed; truth: rig-simulate's truth.json "
                     "to score against; compare_opencv: OpenCV's calibrateCamera on the ellipse centres beside "
                     "it. A file that is bad, or spheres that do not determine a camera, raise RuntimeError "
                     "naming them.") +
         kInput)
            .c_str());
    m.def(
        "calibrate_wand",
        [](const py::object &wand, const std::string &out, const std::string &truth, const std::string &stage,
           const std::optional<std::vector<int>> &axis, bool compare_centres, double max_rms_px,
           const py::object &images, bool arrays) {
            check_range(max_rms_px, 1e-3, 1e3, "max_rms_px", "0.001..1000");
            if (axis && axis->size() != 2)
                throw ballcal::UsageError("axis must be two frame numbers (F1, F2)");
            const CalibrationInput in = calibration_input(wand, "wand", images);
            ballcal::WandCalibrationOptions o;
            o.wand = in.name;
            o.text = in.text;
            o.images = &in.images; // holding none: the files
            o.truth = truth;
            o.stage = stage;
            if (axis) o.axis = *axis;
            o.axis_name = "axis";
            o.centres = compare_centres;
            o.max_rms_px = max_rms_px;
            return without_gil(
                [&] {
                    ballcal::OutDir dir(out);
                    return ballcal::report_wand_calibration(ballcal::calibrate_wand(o), dir);
                },
                arrays);
        },
        py::arg("wand"), py::arg("out") = "", py::arg("truth") = "", py::arg("stage") = "",
        py::arg("axis") = py::none(), py::arg("compare_centres") = false, py::arg("max_rms_px") = 0.5,
        py::arg("images") = py::none(), py::arg("arrays") = false,
        (std::string("`ballcal sphere calibrate-wand WAND.json` (docs/camcal.md, Wand sessions): the rig from a "
                     "wand waved by hand; returns calibration.json's content as a dict. out, truth and "
                     "max_rms_px as for calibrate_camera; stage: a RIG.json of stage-known positions solved "
                     "with it (a mixed rig; its images from `images` too when given); axis: (F1, F2), the axis "
                     "frame from two frames of the solve; compare_centres: the anchor method beside it.") +
         kInput)
            .c_str());
    m.def(
        "calibrate_linescan",
        [](const py::object &frames, const std::string &out, const std::string &plot,
           const std::string &features, const std::string &distortion, double max_rms_px, double max_rejected,
           const py::object &images, bool arrays) {
            if (features != "exact" && features != "paper")
                throw ballcal::UsageError("features must be exact or paper");
            if (distortion != "none" && distortion != "radial" && distortion != "paper")
                throw ballcal::UsageError("distortion must be none, radial or paper");
            check_range(max_rms_px, 1e-4, 1e3, "max_rms_px", "0.0001..1000");
            check_range(max_rejected, 0, 0.5, "max_rejected", "0..0.5");
            const CalibrationInput in = calibration_input(frames, "frames", images);
            ballcal::CalibOptions o;
            o.features = features;
            o.distortion = distortion;
            o.max_rms_px = max_rms_px;
            o.max_rejected_share = max_rejected;
            o.text = in.text;
            o.images = &in.images; // holding none: the files
            return without_gil(
                [&] {
                    return ballcal::report_linescan_calibration(ballcal::calibrate_linescan(in.name, o), out,
                                                                plot);
                },
                arrays);
        },
        py::arg("frames"), py::arg("out") = "", py::arg("plot") = "", py::arg("features") = "exact",
        py::arg("distortion") = "radial", py::arg("max_rms_px") = 0.5, py::arg("max_rejected") = 0.2,
        py::arg("images") = py::none(), py::arg("arrays") = false,
        (std::string("`ballcal linescan calibrate FRAMES.json` (docs/linescan.md): the line camera from a stripe "
                     "pattern at stage poses; returns what --json prints (the model, its 1 sigma, the "
                     "warnings, the DLT's rank) as a dict. out: MODEL.json to write (whole or not at all); "
                     "plot: the uncertainty PNG.") +
         kInput)
            .c_str());
    m.def(
        "read_image",
        [](const std::string &path) {
            const ballcal::Image img = ballcal::load_image(path);
            const auto h = py::ssize_t(img.height), w = py::ssize_t(img.width);
            if (img.bits == 8) {
                py::array_t<uint8_t> a({h, w});
                std::memcpy(a.mutable_data(), img.data.data(), img.data.size());
                return py::array(a);
            }
            py::array_t<uint16_t> a({h, w});
            std::memcpy(a.mutable_data(), img.data.data(), img.data.size());
            return py::array(a);
        },
        py::arg("path"),
        "An image file (PGM, PNG, TIFF: by content) as ballcal reads it: a 2-D uint8 array, or uint16 for "
        "16-bit storage.");
}
