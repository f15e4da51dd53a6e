// The Python module's conversions (pybind11, NumPy): JSON to Python objects and back, the frame arrays'
// checks and copies, a calibration's input (a file or a dict, its images in memory) and its report (as
// lists or NumPy arrays). Included once, by ballcal_py.cpp: the module is one translation unit, and these
// stay in its anonymous namespace.
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include <nlohmann/json.hpp>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "common/exit_codes.h"
#include "common/image_io.h"
#include "sphere/detector.h"

namespace py = pybind11;

namespace
{

using nlohmann::json;

// A JSON value as the Python object json.loads would give: dict, list, str, int, float, bool, None.
// Through the C API (a new reference; nullptr with the Python error set): the record of a frame of 14
// spheres is some 400 objects, and pybind11's accessors doubled the cost of making them.
PyObject *to_py_raw(const json &j)
{
    switch (j.type()) {
    case json::value_t::object: {
        PyObject *d = PyDict_New();
        if (!d) return nullptr;
        for (const auto &kv : j.items()) {
            const std::string &k = kv.key();
            PyObject *key = PyUnicode_FromStringAndSize(k.data(), Py_ssize_t(k.size()));
            PyObject *v = key ? to_py_raw(kv.value()) : nullptr;
            const int bad = !v || PyDict_SetItem(d, key, v) != 0;
            Py_XDECREF(key);
            Py_XDECREF(v);
            if (bad) {
                Py_DECREF(d);
                return nullptr;
            }
        }
        return d;
    }
    case json::value_t::array: {
        PyObject *l = PyList_New(Py_ssize_t(j.size()));
        if (!l) return nullptr;
        Py_ssize_t i = 0;
        for (const auto &v : j) {
            PyObject *o = to_py_raw(v);
            if (!o) {
                Py_DECREF(l);
                return nullptr;
            }
            PyList_SET_ITEM(l, i++, o); // steals o
        }
        return l;
    }
    case json::value_t::string: {
        const std::string &t = j.get_ref<const std::string &>();
        return PyUnicode_FromStringAndSize(t.data(), Py_ssize_t(t.size()));
    }
    case json::value_t::boolean:
        return PyBool_FromLong(j.get<bool>());
    case json::value_t::number_integer:
        return PyLong_FromLongLong(j.get<int64_t>());
    case json::value_t::number_unsigned:
        return PyLong_FromUnsignedLongLong(j.get<uint64_t>());
    case json::value_t::number_float: // NaN and infinities are null in the JSON text, so None here
        if (!std::isfinite(j.get<double>())) Py_RETURN_NONE;
        return PyFloat_FromDouble(j.get<double>());
    default:
        Py_RETURN_NONE;
    }
}

// sphere_fields into a dict through the C API.
struct PyOut {
    std::vector<PyObject *> at; // borrowed: the top is owned by the one below (or the caller)
    bool ok = true;
    void put(const char *k, PyObject *v)
    {
        if (!v || PyDict_SetItemString(at.back(), k, v) != 0) ok = false;
        Py_XDECREF(v);
    }
    void num(const char *k, double v) { put(k, PyFloat_FromDouble(v)); }
    void integer(const char *k, long long v) { put(k, PyLong_FromLongLong(v)); }
    void begin(const char *k)
    {
        PyObject *d = PyDict_New();
        if (d) PyDict_SetItemString(at.back(), k, d);
        Py_XDECREF(d); // the parent holds it
        at.push_back(d ? d : at.back());
        ok = ok && d;
    }
    void end() { at.pop_back(); }
    void names(const char *k, const std::vector<std::string> &v)
    {
        PyObject *l = PyList_New(Py_ssize_t(v.size()));
        for (size_t i = 0; l && i < v.size(); i++)
            PyList_SET_ITEM(l, Py_ssize_t(i),
                            PyUnicode_FromStringAndSize(v[i].data(), Py_ssize_t(v[i].size())));
        put(k, l);
    }
    void text(const char *k, const char *v) { put(k, PyUnicode_FromString(v)); }
    void triple(const char *k, const std::array<double, 3> &v)
    {
        PyObject *l = PyList_New(3);
        for (Py_ssize_t i = 0; l && i < 3; i++) PyList_SET_ITEM(l, i, PyFloat_FromDouble(v[size_t(i)]));
        put(k, l);
    }
};

py::object to_py(const json &j)
{
    PyObject *o = to_py_raw(j);
    if (!o) throw py::error_already_set();
    return py::reinterpret_steal<py::object>(o);
}

// A number of a calibration's options in lo..hi, as the command checks its flag (UsageError otherwise).
void check_range(double v, double lo, double hi, const char *name, const char *range)
{
    if (!(v >= lo && v <= hi)) throw ballcal::UsageError(std::string(name) + " must be in " + range);
}

// A Python value as JSON, through Python's own json module (every type it accepts); NaN and infinities are
// refused, since a JSON file cannot hold them (ValueError naming `name`).
json from_py(const py::handle &o, const std::string &name)
{
    std::string s;
    try {
        s = py::module_::import("json").attr("dumps")(o, py::arg("allow_nan") = false).cast<std::string>();
    } catch (py::error_already_set &e) {
        const std::string why = py::str(e.value());
        throw py::value_error(name + ": " + why +
                              (why.find("Out of range float") != std::string::npos
                                   ? " (it holds a NaN or an infinity, which a JSON file cannot: give a number)"
                                   : ""));
    }
    return json::parse(s);
}

// A whole-number argument as Python gives it (int, float, a NumPy scalar), through the C API's range check
// (check_detect_number): bits=12.7 is "bits: 12.7 is not a whole number in [8, 16] (0: from the data)", as
// the C API says, not pybind11's "incompatible constructor arguments". None gives `none_value`.
int whole_arg(const py::handle &o, const std::string &key, int none_value)
{
    if (o.is_none()) return none_value;
    if (py::isinstance<py::bool_>(o) || !(py::isinstance<py::int_>(o) || py::isinstance<py::float_>(o) ||
                                          py::hasattr(o, "__index__") || py::hasattr(o, "__float__")))
        throw ballcal::UsageError(key + ": must be a number, not " +
                                  std::string(py::str(o.get_type().attr("__name__"))));
    const double v = py::float_(py::reinterpret_borrow<py::object>(o)).cast<double>();
    ballcal::DetectSettings s;
    s.words = ballcal::OptionWords::keys;
    ballcal::check_detect_number(s, key, v);
    return int(v);
}

// A frame's array checks (2-D, uint8 or uint16, within the core's sizes, rows contiguous and their stride
// within the core's 32 bits), `what` naming it in messages. Returns whether it is uint8.
bool check_frame_array(const py::array &image, const std::string &what)
{
    if (image.ndim() != 2)
        throw py::value_error(what + ": a 2-D array (rows, columns) of uint8 or uint16 is expected, not " +
                              std::to_string(image.ndim()) + "-D");
    const bool u8 = py::isinstance<py::array_t<uint8_t>>(image),
               u16 = py::isinstance<py::array_t<uint16_t>>(image);
    if (!u8 && !u16)
        throw py::value_error(what + ": dtype " + std::string(py::str(image.dtype())) +
                              " is not measured (uint8, or uint16 holding 9..16 bits)");
    const size_t item = u8 ? 1 : 2;
    const auto h = size_t(image.shape(0)), w = size_t(image.shape(1));
    if (!w || !h)
        throw py::value_error(what + ": the array is empty (" + std::to_string(w) + "x" + std::to_string(h) +
                              ")");
    if (w < 8 || h < 8 || w > BC_MAX_WIDTH || h > BC_MAX_HEIGHT)
        throw py::value_error(what + ": " + std::to_string(w) + "x" + std::to_string(h) + " is outside 8x8.." +
                              std::to_string(BC_MAX_WIDTH) + "x" + std::to_string(BC_MAX_HEIGHT));
    if (image.strides(1) != ssize_t(item))
        throw py::value_error(what + ": rows must be contiguous (its columns are " + std::to_string(image.strides(1)) +
                              " bytes apart, not " + std::to_string(item) + "; use numpy.ascontiguousarray)");
    if (image.strides(0) < ssize_t(w * item))
        throw py::value_error(what + ": rows must follow one another top to bottom, at least a row apart (its rows "
                                     "are " +
                              std::to_string(image.strides(0)) + " bytes apart, a row is " + std::to_string(w * item) +
                              "; use numpy.ascontiguousarray)");
    if (size_t(image.strides(0)) > UINT32_MAX) // the core's bc_frame.stride is 32 bits: never truncated
        throw py::value_error(what + ": rows " + std::to_string(image.strides(0)) +
                              " bytes apart, above 4294967295, the most the core's 32-bit row stride "
                              "holds (use numpy.ascontiguousarray)");
    return u8;
}

// A frame in memory as an Image, its rows copied: 8-bit, or 16-bit words holding the bits the data holds
// (as a 16-bit file is read).
ballcal::Image image_from_array(const py::array &a, const std::string &what)
{
    const bool u8 = check_frame_array(a, what);
    ballcal::Image img;
    img.width = uint32_t(a.shape(1));
    img.height = uint32_t(a.shape(0));
    const size_t row = size_t(img.width) * (u8 ? 1 : 2);
    img.data.resize(row * img.height);
    for (size_t y = 0; y < img.height; y++)
        std::memcpy(img.data.data() + y * row, static_cast<const uint8_t *>(a.data()) + y * size_t(a.strides(0)),
                    row);
    img.bits = u8 ? 8 : 16; // the storage, then the bits its largest pixel needs
    if (!u8) img.bits = ballcal::significant_bits(img);
    return img;
}

// A calibration's input: its file (a str or os.PathLike), or the file's content as a dict (then named `key`
// in messages and the report); and its frames: None (the files it names) or a dict of name -> 2-D array,
// by the names it gives them.
struct CalibrationInput {
    std::string name, text;
    ballcal::ImageSource images;
};

CalibrationInput calibration_input(const py::object &in, const char *key, const py::object &images)
{
    CalibrationInput c;
    if (py::isinstance<py::dict>(in)) {
        c.name = key;
        c.text = from_py(in, key).dump();
    } else {
        c.name = py::str(py::module_::import("os").attr("fspath")(in)).cast<std::string>();
        if (c.name.empty()) throw ballcal::UsageError(std::string(key) + ": the path is empty");
        if (c.name.find('\0') != std::string::npos)
            throw ballcal::UsageError(std::string(key) + ": the path holds a NUL byte");
    }
    if (images.is_none()) return c;
    if (!py::isinstance<py::dict>(images))
        throw py::value_error("images: a dict of image name -> 2-D array is expected, not " +
                              std::string(py::str(images.get_type().attr("__name__"))));
    for (const auto &kv : images.cast<py::dict>()) {
        if (!py::isinstance<py::str>(kv.first)) throw py::value_error("images: every key must be a name (str)");
        const std::string n = kv.first.cast<std::string>();
        const std::string what = "images['" + n + "']";
        if (!py::isinstance<py::array>(kv.second))
            throw py::value_error(what + ": a 2-D uint8 or uint16 array is expected");
        c.images.add(n, image_from_array(kv.second.cast<py::array>(), what));
    }
    if (!c.images.in_memory()) throw py::value_error("images: the dict is empty (None: the files)");
    return c;
}

// The report as a dict; with `arrays`, every list of numbers in it a NumPy array, and every list of equal
// lists of numbers a 2-D one (K, distortion, rvec, tvec, covariances): numpy.asarray(json.loads(...)) of each,
// float64 with NaN where the JSON has null (a NaN: an empty cell of the coverage grid).
bool numbers(const json &j)
{
    if (!j.is_array() || j.empty()) return false;
    bool any = false;
    for (const auto &v : j) {
        if (!v.is_number() && !v.is_null()) return false;
        any = any || v.is_number();
    }
    return any;
}
bool has_null(const json &j)
{
    for (const auto &v : j)
        if (v.is_null() || (v.is_array() && has_null(v))) return true;
    return false;
}
bool table(const json &j)
{
    if (!j.is_array() || j.empty() || !numbers(j[0])) return false;
    for (const auto &v : j)
        if (!numbers(v) || v.size() != j[0].size()) return false;
    return true;
}
py::object to_py_arrays(const json &j)
{
    // a NaN is null in the JSON (None in the dict): NaN in a float array
    if (numbers(j) || table(j))
        return has_null(j) ? py::module_::import("numpy").attr("asarray")(to_py(j), py::arg("dtype") = "float64")
                           : py::module_::import("numpy").attr("asarray")(to_py(j));
    if (j.is_object()) {
        py::dict d;
        for (const auto &kv : j.items()) d[py::str(kv.key())] = to_py_arrays(kv.value());
        return std::move(d);
    }
    if (j.is_array()) {
        py::list l;
        for (const auto &v : j) l.append(to_py_arrays(v));
        return std::move(l);
    }
    return to_py(j);
}

// With `arrays`, each camera of a report (fx, fy, cx, cy, dist) gains OpenCV's camera_matrix (3x3) and
// distortion_coefficients beside them, the forms cv2 functions take.
void add_camera_matrices(json &report)
{
    if (!report.contains("cameras") || !report["cameras"].is_array()) return;
    for (json &c : report["cameras"]) {
        bool whole = c.is_object() && c.contains("dist");
        for (const char *k : {"fx", "fy", "cx", "cy"}) whole = whole && c.contains(k) && c[k].is_number();
        if (!whole) continue;
        c["camera_matrix"] = {{c["fx"], 0.0, c["cx"]}, {0.0, c["fy"], c["cy"]}, {0.0, 0.0, 1.0}};
        c["distortion_coefficients"] = c["dist"];
    }
}

// A calibration's report, computed without the GIL, as a dict (with `arrays`, its numbers as NumPy arrays).
template <class F> py::object without_gil(F f, bool arrays = false)
{
    json r;
    {
        py::gil_scoped_release nogil;
        r = f();
    }
    if (!arrays) return to_py(r);
    add_camera_matrices(r);
    return to_py_arrays(r);
}
} // namespace
