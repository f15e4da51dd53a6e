#include "common/camera.h"

#include "common/camera_raw.h"
#include "common/input.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <sstream>

#include <cmath>
#include <fstream>
#include <map>
#include <stdexcept>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/calib3d.hpp>

namespace ballcal
{

Camera load_camera_yaml(const std::string &path)
{
    return parse_camera_yaml(read_input_file(path, size_t(1) << 20), path);
}

// OpenCV 4.6's YAML reader loops forever on some malformed inputs (found by
// fuzz_camera: a "%YAML:1. " directive; stray "---%YAML:-1" and "0-.-"
// lines). Camera files are untrusted, so only the subset of YAML that
// OpenCV's FileStorage writes for a camera passes to the parser: the
// "%YAML:1.0" line, "---", comments, "key: value" lines whose value is empty,
// a number, a quoted string ("..." or '...'), "!!opencv-matrix", plain text
// that starts with a letter (`camera_name: left camera (bench 2)`, as people
// write by hand; none of YAML's indicator characters, no ':'), and arrays
// of numbers, possibly over several lines.
bool is_number(const std::string &t)
{
    // [-+]? (digits [. digits*] | . digits) ([eE] [-+]? digits)?
    size_t i = 0, d = 0;
    if (i < t.size() && (t[i] == '-' || t[i] == '+')) i++;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) i++, d++;
    if (i < t.size() && t[i] == '.') {
        i++;
        while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) i++, d++;
    }
    if (!d) return false;
    if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
        size_t e = 0;
        i++;
        if (i < t.size() && (t[i] == '-' || t[i] == '+')) i++;
        while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) i++, e++;
        if (!e) return false;
    }
    return i == t.size();
}

static bool is_ident(const std::string &t, size_t from = 0, size_t to = std::string::npos)
{
    if (to == std::string::npos) to = t.size();
    if (from >= to || !(std::isalpha(static_cast<unsigned char>(t[from])) || t[from] == '_')) return false;
    for (size_t i = from; i < to; i++)
        if (!(std::isalnum(static_cast<unsigned char>(t[i])) || t[i] == '_')) return false;
    return true;
}

// Plain (unquoted) text: a letter first, then letters, digits, spaces and the punctuation of dates,
// names and paths; no YAML indicator (# [ ] { } , & * ! | > ' " % @ `) and no ':'.
static bool is_plain_text(const std::string &t)
{
    if (t.empty() || !std::isalpha(static_cast<unsigned char>(t[0]))) return false;
    for (size_t i = 0; i < t.size(); i++) {
        const unsigned char c = static_cast<unsigned char>(t[i]);
        if (std::isalnum(c) || c == ' ' || c == '_' || c == '-' || c == '.' || c == '/' || c == '+' ||
            c == '(' || c == ')' || c == '=')
            continue;
        return false; // ':' too: OpenCV's reader refuses "Mon Dec 21 10:00:00" unquoted (parseValue)
    }
    return true;
}

// Over 80 lines: one pass over the lines with the state of an open matrix or list between them.
static void check_yaml_subset(const std::string &text, const std::string &path)
{
    std::istringstream in(text);
    std::string line;
    int ln = 0;
    bool in_array = false;
    // the line each key was first seen on: top-level keys, and the keys of the current top-level map
    std::map<std::string, int> top, inner;
    auto fail_at = [&](const char *what) {
        input_error(path,
                    "line " + std::to_string(ln) + ": " + what + " (only OpenCV FileStorage YAML is read)");
    };
    // numbers separated by commas and spaces, up to an optional closing ']'
    auto numbers = [&](std::string t) {
        bool closed = false;
        while (!t.empty() && t.back() == ' ') t.pop_back();
        if (!t.empty() && t.back() == ']') {
            closed = true;
            t.pop_back();
        }
        std::string tok;
        std::istringstream ts(t);
        while (std::getline(ts, tok, ',')) {
            const size_t a = tok.find_first_not_of(' '), b = tok.find_last_not_of(' ');
            if (a == std::string::npos) continue;
            if (!is_number(tok.substr(a, b - a + 1))) fail_at("not a number in an array");
        }
        return closed;
    };
    while (std::getline(in, line)) {
        ln++;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.size() > 4096) fail_at("line longer than 4096 characters");
        if (ln == 1) {
            if (line != "%YAML:1.0" && line != "%YAML 1.0") fail_at("the first line must be %YAML:1.0");
            continue;
        }
        const size_t a = line.find_first_not_of(' ');
        if (a == std::string::npos || line[a] == '#') continue;
        if (line == "---" && ln == 2) continue;
        if (in_array) {
            in_array = !numbers(line.substr(a));
            continue;
        }
        if (line[a] == '{')
            fail_at(
                "a flow-style mapping ('{ ... }') is not read: write a matrix as OpenCV's FileStorage does, "
                "'camera_matrix: !!opencv-matrix' and then rows, cols, dt and data on lines of their own, "
                "indented");
        const size_t colon = line.find(':', a);
        if (colon == std::string::npos || !is_ident(line, a, colon)) fail_at("expected 'key: value'");
        if (colon + 1 < line.size() && line[colon + 1] != ' ') fail_at("expected a space after ':'");
        {
            const std::string key = line.substr(a, colon - a);
            std::map<std::string, int> &seen = a == 0 ? top : inner;
            if (a == 0) inner.clear();
            const auto it = seen.find(key);
            if (it != seen.end())
                input_error(path, "line " + std::to_string(ln) + ": " + key +
                                      " appears twice (first on line " + std::to_string(it->second) + ")");
            seen.emplace(key, ln);
        }
        std::string v = colon + 1 < line.size() ? line.substr(colon + 1) : "";
        const size_t va = v.find_first_not_of(' ');
        v = va == std::string::npos ? "" : v.substr(va);
        while (!v.empty() && v.back() == ' ') v.pop_back();
        if (v.empty() || is_number(v) || is_ident(v) || is_plain_text(v) || v == "!!opencv-matrix") continue;
        if (v.size() >= 2 && v.front() == '"' && v.back() == '"' && v.find('"', 1) == v.size() - 1) continue;
        if (v.size() >= 2 && v.front() == '\'' && v.back() == '\'' && v.find('\'', 1) == v.size() - 1)
            continue;
        if (v[0] == '[') {
            in_array = !numbers(v.substr(1));
            continue;
        }
        // a flow-style mapping: what a YAML library writes for a matrix, not what FileStorage writes
        if (v[0] == '{' || v.rfind("!!opencv-matrix", 0) == 0 || v.rfind("!!", 0) == 0)
            fail_at(
                v[0] == '{' || v.find('{') != std::string::npos
                    ? "a flow-style mapping ('{ ... }') is not read: write a matrix as OpenCV's FileStorage "
                      "does, 'camera_matrix: !!opencv-matrix' and then rows, cols, dt and data on lines of "
                      "their own, indented"
                    : "unsupported tag: only !!opencv-matrix is read");
        fail_at("unsupported value: quote text that holds ':', ',', '#' or brackets, as OpenCV writes it");
    }
    if (in_array) fail_at("an array is not closed");
}

// Opens FileStorage YAML text that passed check_yaml_subset.
static void open_yaml(cv::FileStorage &fs, const std::string &text, const std::string &path)
{
    if (text.find_first_not_of(" \t\r\n") == std::string::npos) input_error(path, "empty file");
    check_yaml_subset(text, path);
    try {
        if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY))
            input_error(path, "cannot parse the file");
    } catch (const cv::Exception &e) {
        input_error(path, std::string("not a valid OpenCV YAML file: ") + e.err);
    } catch (const std::exception &e) { // OpenCV's parser also lets std::length_error etc. through
        input_error(path, std::string("not a valid OpenCV YAML file (") + e.what() + ")");
    }
}

// fs[key] as a matrix of at most max_elems elements, bounded before OpenCV allocates what the file
// claims (found by fuzz_camera: rows x cols of 10^10 made it allocate 80 GB). Empty when absent.
static cv::Mat read_matrix(const cv::FileStorage &fs, const char *key, long max_elems,
                           const std::string &path)
{
    const cv::FileNode n = fs[key];
    if (n.empty()) return {};
    if (n.isMap()) {
        const cv::FileNode r = n["rows"], c = n["cols"];
        if (!r.isInt() || !c.isInt())
            input_error(path, std::string(key) + ": rows and cols must be integers");
        const long rr = int(r), cc = int(c);
        if (rr < 0 || cc < 0 || rr * cc > max_elems)
            input_error(path, std::string(key) + " is " + std::to_string(rr) + "x" + std::to_string(cc) +
                                  ", at most " + std::to_string(max_elems) + " elements");
    } else if (n.isSeq()) {
        if (long(n.size()) > max_elems)
            input_error(path, std::string(key) + " has more than " + std::to_string(max_elems) + " elements");
        cv::Mat m(1, int(n.size()), CV_64F); // a plain list: [ a, b, c ]
        for (int k = 0; k < m.cols; k++) {
            const cv::FileNode e = n[k];
            if (!e.isReal() && !e.isInt()) input_error(path, std::string(key) + " must hold numbers");
            m.at<double>(0, k) = double(e);
        }
        return m;
    }
    cv::Mat m;
    try {
        n >> m;
    } catch (const cv::Exception &e) {
        input_error(path, std::string(key) + ": malformed matrix: " + e.err);
    } catch (const std::exception &e) {
        input_error(path, std::string(key) + ": malformed matrix (" + e.what() + ")");
    }
    // an integer type saturates (dt: u holds 800 as 255), so only d and f carry real values
    if (!m.empty() && m.depth() != CV_64F && m.depth() != CV_32F)
        input_error(path, std::string(key) + ": dt must be d or f (an integer type clips the values)");
    return m;
}

// A matrix of OpenCV's FileStorage JSON ({"type_id": "opencv-matrix", "rows", "cols", "dt", "data"}, as
// FileStorage writes one) or a plain array of numbers, checked as read_matrix checks YAML's. Empty when
// absent.
static cv::Mat json_matrix(const nlohmann::json &j, const char *key, long max_elems, const std::string &path)
{
    if (!j.contains(key)) return {};
    const nlohmann::json &v = j[key];
    const std::string k = key;
    auto numbers = [&](const nlohmann::json &a, int rows, int cols) {
        if (!a.is_array() || long(a.size()) > max_elems)
            input_error(path, k + (a.is_array() ? " has more than " + std::to_string(max_elems) + " elements"
                                                : ": data must be an array"));
        if (long(a.size()) != long(rows) * cols)
            input_error(path, k + ": data has " + std::to_string(a.size()) + " values, rows x cols is " +
                                  std::to_string(long(rows) * cols));
        cv::Mat m(rows, cols, CV_64F);
        for (size_t i = 0; i < a.size(); i++) {
            if (!a[i].is_number()) input_error(path, k + " must hold numbers");
            m.at<double>(int(i) / cols, int(i) % cols) = a[i].get<double>();
        }
        return m;
    };
    if (v.is_array()) return numbers(v, 1, std::max(1, int(v.size())));
    if (!v.is_object() || v.value("type_id", "") != "opencv-matrix")
        input_error(path, k + " must be an opencv-matrix or an array of numbers");
    if (!v.contains("rows") || !v["rows"].is_number_integer() || !v.contains("cols") ||
        !v["cols"].is_number_integer())
        input_error(path, k + ": rows and cols must be integers");
    const long rr = v["rows"].get<long>(), cc = v["cols"].get<long>();
    if (rr < 0 || cc < 0 || rr * cc > max_elems)
        input_error(path, k + " is " + std::to_string(rr) + "x" + std::to_string(cc) + ", at most " +
                              std::to_string(max_elems) + " elements");
    const std::string dt = v.value("dt", "");
    if (dt != "d" && dt != "f")
        input_error(path, k + ": dt must be d or f (an integer type clips the values)");
    if (rr * cc == 0) return {};
    return numbers(v.value("data", nlohmann::json()), int(rr), int(cc));
}

// What a camera file holds, before the checks: from FileStorage YAML, JSON or XML.
int check_image_size(long v, const char *key, const std::string &path)
{
    if (v < 1 || v > 65535)
        input_error(
            path,
            std::string(key) + " is " + std::to_string(v) +
                ": a camera's size is 1..65535 px (leave image_width and image_height out when it is not "
                "known)");
    return int(v);
}

static RawCamera raw_camera_yaml(const std::string &text, const std::string &path)
{
    RawCamera r;
    cv::FileStorage fs;
    open_yaml(fs, text, path);
    r.K = read_matrix(fs, "camera_matrix", 9, path);
    r.D = read_matrix(fs, "distortion_coefficients", 14, path);
    auto size_of = [&](const char *key) {
        const cv::FileNode n = fs[key];
        if (n.empty()) return 0;
        if (!n.isInt()) input_error(path, std::string(key) + " must be an integer");
        return check_image_size(int(n), key, path);
    };
    r.width = size_of("image_width");
    r.height = size_of("image_height");
    return r;
}

// OpenCV's FileStorage JSON (what `cv::FileStorage fs("cam.json", WRITE)` writes), read with nlohmann-json
// (bounded, fuzzed) rather than OpenCV's own parser. Other keys are ignored, as in YAML.
static RawCamera raw_camera_json(const std::string &text, const std::string &path)
{
    const nlohmann::json j = parse_json_input(text, path, true);
    if (!j.is_object()) input_error(path, "a JSON camera file is an object (OpenCV FileStorage JSON)");
    RawCamera r;
    r.K = json_matrix(j, "camera_matrix", 9, path);
    r.D = json_matrix(j, "distortion_coefficients", 14, path);
    auto size_of = [&](const char *key) {
        if (!j.contains(key)) return 0;
        if (!j[key].is_number_integer()) input_error(path, std::string(key) + " must be an integer");
        const long v = j[key].get<long>();
        return check_image_size(v, key, path);
    };
    r.width = size_of("image_width");
    r.height = size_of("image_height");
    return r;
}

static bool starts_with_brace(const std::string &text)
{
    // a UTF-8 byte order mark first is skipped (the JSON reader skips it too); UTF-16 text is JSON's to name
    if (text.size() >= 2 && (uint8_t(text[0]) == 0xFF || uint8_t(text[0]) == 0xFE || !text[0] || !text[1]))
        return true;
    const size_t first = text.find_first_not_of(" \t\r\n", text.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0);
    return first != std::string::npos && text[first] == '{';
}

static bool starts_with_angle(const std::string &text)
{
    const size_t first = text.find_first_not_of(" \t\r\n");
    return first != std::string::npos && text[first] == '<';
}

static Camera parse_camera_yaml_impl(const std::string &text0, const std::string &path)
{
    // a UTF-8 byte order mark (what some Windows editors put first) is not part of the content
    const std::string text = text0.rfind("\xEF\xBB\xBF", 0) == 0 ? text0.substr(3) : text0;
    RawCamera raw = starts_with_brace(text)   ? raw_camera_json(text, path)
                    : starts_with_angle(text) ? raw_camera_xml(text, path)
                                              : raw_camera_yaml(text, path);
    if ((raw.width == 0) != (raw.height == 0))
        input_error(path, std::string(raw.width ? "image_width without image_height"
                                                : "image_height without image_width") +
                              ": give both (the camera's size is checked against each image) or neither");
    cv::Mat &K = raw.K, &D = raw.D;
    if (K.empty()) input_error(path, "missing camera_matrix");
    if (K.rows != 3 || K.cols != 3) input_error(path, "camera_matrix must be 3x3");
    K.convertTo(K, CV_64F);
    // K = [fx 0 cx; 0 fy cy; 0 0 1]: the other entries are named when they are not what they must be
    for (const auto &e : {std::array<int, 3>{1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {2, 2, 1}}) {
        const double v = K.at<double>(e[0], e[1]);
        if (v != e[2])
            input_error(path, "camera_matrix[" + std::to_string(e[0]) + "][" + std::to_string(e[1]) +
                                  "] is " + std::to_string(v) + ", must be " + std::to_string(e[2]) +
                                  " (a camera matrix is [fx 0 cx; 0 fy cy; 0 0 1])");
    }
    Camera c;
    c.fx = K.at<double>(0, 0);
    c.fy = K.at<double>(1, 1);
    c.cx = K.at<double>(0, 2);
    c.cy = K.at<double>(1, 2);
    if (K.at<double>(0, 1) != 0) input_error(path, "camera_matrix has skew; ballcal supports zero skew only");
    for (double v : {c.fx, c.fy, c.cx, c.cy})
        if (!std::isfinite(v)) input_error(path, "camera_matrix has a non-finite entry");
    if (c.fx < 16 || c.fy < 16 || c.fx > 32767 || c.fy > 32767)
        input_error(path, "focal length outside 16..32767 px");
    // the principal point where a camera can have it: within the board's Q16 range, and within a frame's size
    // of the frame when the size is known (before, cx 1e9 was read and refused later as "camera: ... outside
    // the fixed-point range", naming no file)
    for (const auto &pc : {std::make_pair("cx", c.cx), std::make_pair("cy", c.cy)}) {
        const int size = pc.first[1] == 'x' ? raw.width : raw.height;
        const double lo = size ? -double(size) : -32767, hi = size ? 2.0 * size : 32767;
        if (pc.second < lo || pc.second > hi)
            input_error(
                path,
                std::string("camera_matrix ") + pc.first + " " + sig3(pc.second) + " px is outside " +
                    sig3(lo) + ".." + sig3(hi) + " px" +
                    (size ? std::string(" (the image is ") + std::to_string(size) + " px across)" : ""));
    }
    if (!D.empty()) {
        D.convertTo(D, CV_64F);
        D = D.reshape(1, 1);
        for (int i = 0; i < D.cols; i++) {
            double v = D.at<double>(0, i);
            if (!std::isfinite(v)) input_error(path, "distortion_coefficients has a non-finite entry");
            if (i < 5)
                c.dist[size_t(i)] = v;
            else if (v != 0)
                input_error(path,
                            "distortion_coefficients beyond k3 (rational/thin-prism) are not supported");
        }
        for (double v : c.dist)
            if (std::fabs(v) >= 8) input_error(path, "distortion coefficient outside +-8");
    }
    c.width = raw.width;
    c.height = raw.height;
    return c;
}

Camera parse_camera_yaml(const std::string &text, const std::string &path)
{
    try {
        return parse_camera_yaml_impl(text, path);
    } catch (const std::runtime_error &) {
        throw;                          // our own messages, already naming the file
    } catch (const std::exception &e) { // anything OpenCV's FileStorage lets through
        input_error(path, std::string("not a valid OpenCV YAML camera file (") + e.what() + ")");
    }
}

Pose load_pose_file(const std::string &path)
{
    const std::string text = read_input_file(path, size_t(1) << 20);
    Pose p;
    auto three = [&](const nlohmann::json &a0, const std::string &what, std::array<double, 3> &out) {
        nlohmann::json a = a0;
        if (a.is_object() && a.value("type_id", "") == "opencv-matrix") { // FileStorage JSON
            const cv::Mat m = json_matrix(nlohmann::json{{what, a}}, what.c_str(), 3, path);
            a = nlohmann::json::array();
            for (int k = 0; k < int(m.total()); k++) a.push_back(m.at<double>(k));
        }
        if (!a.is_array() || a.size() != 3) input_error(path, what + " must be 3 numbers");
        for (size_t k = 0; k < 3; k++) {
            if (!a[k].is_number()) input_error(path, what + " must be 3 numbers");
            out[k] = a[k].get<double>();
        }
    };
    if (starts_with_brace(text)) {
        const nlohmann::json j = parse_json_input(text, path);
        if (j.contains("cameras")) { // calibrate-camera's calibration.json
            const nlohmann::json &c = j["cameras"];
            if (!c.is_array() || c.size() != 1 || !c[0].is_object())
                input_error(path, "holds " + std::to_string(c.is_array() ? c.size() : 0) +
                                      " cameras; give a pose file of one camera (rvec, tvec)");
            three(c[0].value("rvec_stage_to_camera", nlohmann::json()), "cameras[0].rvec_stage_to_camera",
                  p.rvec);
            three(c[0].value("tvec_stage_to_camera_mm", nlohmann::json()),
                  "cameras[0].tvec_stage_to_camera_mm", p.tvec);
        } else {
            if (!(j.contains("rvec") && j["rvec"].is_object())) check_keys(j, {"rvec", "tvec"}, path, "");
            three(j.value("rvec", nlohmann::json()), "rvec", p.rvec);
            three(j.value("tvec", nlohmann::json()), "tvec", p.tvec);
        }
    } else {
        cv::FileStorage fs;
        open_yaml(fs, text, path);
        for (const char *key : {"rvec", "tvec"}) {
            cv::Mat m = read_matrix(fs, key, 3, path);
            if (m.total() != 3) input_error(path, std::string("needs ") + key + " (3 values)");
            m.convertTo(m, CV_64F);
            for (int k = 0; k < 3; k++) (key[0] == 'r' ? p.rvec : p.tvec)[size_t(k)] = m.at<double>(k);
        }
    }
    for (int k = 0; k < 3; k++)
        if (!std::isfinite(p.rvec[size_t(k)]) || !std::isfinite(p.tvec[size_t(k)]))
            input_error(path, "rvec and tvec must be finite");
    if (std::hypot(p.rvec[0], p.rvec[1], p.rvec[2]) > 4 * M_PI)
        input_error(path, "rvec is a rotation of more than 720 deg: not a Rodrigues vector");
    return p;
}

void save_stereo_yaml(const std::string &path, const std::string &name1, const Camera &c1,
                      const std::string &name2, const Camera &c2, const std::array<double, 3> &rvec,
                      const std::array<double, 3> &tvec)
{
    cv::Mat R;
    cv::Rodrigues(cv::Mat(cv::Vec3d(rvec[0], rvec[1], rvec[2])), R);
    auto K = [](const Camera &cam) {
        return cv::Mat(cv::Matx33d(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1));
    };
    auto D = [](const Camera &cam) {
        return cv::Mat(
            cv::Matx<double, 1, 5>(cam.dist[0], cam.dist[1], cam.dist[2], cam.dist[3], cam.dist[4]));
    };
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) throw std::runtime_error(path + ": cannot write the stereo file");
    fs << "camera1" << name1 << "camera2" << name2 << "image_width" << c1.width << "image_height" << c1.height
       << "K1" << K(c1) << "D1" << D(c1) << "K2" << K(c2) << "D2" << D(c2) << "R" << R << "T"
       << cv::Mat(cv::Vec3d(tvec[0], tvec[1], tvec[2]));
}

void save_pose_yaml(const std::string &path, const Pose &p)
{
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) throw std::runtime_error(path + ": cannot write the pose file");
    fs << "rvec" << cv::Mat(cv::Vec3d(p.rvec[0], p.rvec[1], p.rvec[2])) << "tvec"
       << cv::Mat(cv::Vec3d(p.tvec[0], p.tvec[1], p.tvec[2]));
}

void save_camera_yaml(const std::string &path, const Camera &cam)
{
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) input_error(path, "cannot create camera file");
    if (cam.width > 0 && cam.height > 0)
        fs << "image_width" << cam.width << "image_height" << cam.height; // 0: unknown
    cv::Mat K = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    cv::Mat D = (cv::Mat_<double>(1, 5) << cam.dist[0], cam.dist[1], cam.dist[2], cam.dist[3], cam.dist[4]);
    fs << "camera_matrix" << K << "distortion_coefficients" << D;
}

} // namespace ballcal
