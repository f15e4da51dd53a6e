#include "common/camera.h"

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

namespace
{
[[noreturn]] void bad(const std::string &name, const std::string &what)
{
    input_error(name, what);
}

int32_t q(double v, int frac, const std::string &name, const std::string &field)
{
    if (!std::isfinite(v)) bad(name, field + " is not a finite number");
    double s = std::ldexp(v, frac);
    if (s >= 2147483647.0 || s <= -2147483647.0)
        bad(name, field + " = " + std::to_string(v) + " is outside the fixed-point range +-" +
                      std::to_string(std::ldexp(1.0, 31 - frac)));
    return int32_t(std::llround(s));
}
} // namespace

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
static bool is_number(const std::string &t)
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

static void check_yaml_subset(const std::string &text, const std::string &path)
{
    std::istringstream in(text);
    std::string line;
    int ln = 0;
    bool in_array = false;
    // the line each key was first seen on: top-level keys, and the keys of the current top-level map
    std::map<std::string, int> top, inner;
    auto fail_at = [&](const char *what) {
        bad(path, "line " + std::to_string(ln) + ": " + what + " (only OpenCV FileStorage YAML is read)");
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
                bad(path, "line " + std::to_string(ln) + ": " + key + " appears twice (first on line " +
                              std::to_string(it->second) + ")");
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
    if (text.find_first_not_of(" \t\r\n") == std::string::npos) bad(path, "empty file");
    check_yaml_subset(text, path);
    try {
        if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY))
            bad(path, "cannot parse the file");
    } catch (const cv::Exception &e) {
        bad(path, std::string("not a valid OpenCV YAML file: ") + e.err);
    } catch (const std::exception &e) { // OpenCV's parser also lets std::length_error etc. through
        bad(path, std::string("not a valid OpenCV YAML file (") + e.what() + ")");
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
        if (!r.isInt() || !c.isInt()) bad(path, std::string(key) + ": rows and cols must be integers");
        const long rr = int(r), cc = int(c);
        if (rr < 0 || cc < 0 || rr * cc > max_elems)
            bad(path, std::string(key) + " is " + std::to_string(rr) + "x" + std::to_string(cc) +
                          ", at most " + std::to_string(max_elems) + " elements");
    } else if (n.isSeq()) {
        if (long(n.size()) > max_elems)
            bad(path, std::string(key) + " has more than " + std::to_string(max_elems) + " elements");
        cv::Mat m(1, int(n.size()), CV_64F); // a plain list: [ a, b, c ]
        for (int k = 0; k < m.cols; k++) {
            const cv::FileNode e = n[k];
            if (!e.isReal() && !e.isInt()) bad(path, std::string(key) + " must hold numbers");
            m.at<double>(0, k) = double(e);
        }
        return m;
    }
    cv::Mat m;
    try {
        n >> m;
    } catch (const cv::Exception &e) {
        bad(path, std::string(key) + ": malformed matrix: " + e.err);
    } catch (const std::exception &e) {
        bad(path, std::string(key) + ": malformed matrix (" + e.what() + ")");
    }
    // an integer type saturates (dt: u holds 800 as 255), so only d and f carry real values
    if (!m.empty() && m.depth() != CV_64F && m.depth() != CV_32F)
        bad(path, std::string(key) + ": dt must be d or f (an integer type clips the values)");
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
            bad(path, k + (a.is_array() ? " has more than " + std::to_string(max_elems) + " elements"
                                        : ": data must be an array"));
        if (long(a.size()) != long(rows) * cols)
            bad(path, k + ": data has " + std::to_string(a.size()) + " values, rows x cols is " +
                          std::to_string(long(rows) * cols));
        cv::Mat m(rows, cols, CV_64F);
        for (size_t i = 0; i < a.size(); i++) {
            if (!a[i].is_number()) bad(path, k + " must hold numbers");
            m.at<double>(int(i) / cols, int(i) % cols) = a[i].get<double>();
        }
        return m;
    };
    if (v.is_array()) return numbers(v, 1, std::max(1, int(v.size())));
    if (!v.is_object() || v.value("type_id", "") != "opencv-matrix")
        bad(path, k + " must be an opencv-matrix or an array of numbers");
    if (!v.contains("rows") || !v["rows"].is_number_integer() || !v.contains("cols") ||
        !v["cols"].is_number_integer())
        bad(path, k + ": rows and cols must be integers");
    const long rr = v["rows"].get<long>(), cc = v["cols"].get<long>();
    if (rr < 0 || cc < 0 || rr * cc > max_elems)
        bad(path, k + " is " + std::to_string(rr) + "x" + std::to_string(cc) + ", at most " +
                      std::to_string(max_elems) + " elements");
    const std::string dt = v.value("dt", "");
    if (dt != "d" && dt != "f") bad(path, k + ": dt must be d or f (an integer type clips the values)");
    if (rr * cc == 0) return {};
    return numbers(v.value("data", nlohmann::json()), int(rr), int(cc));
}

// What a camera file holds, before the checks: from FileStorage YAML, JSON or XML.
struct RawCamera {
    cv::Mat K, D;
    int width = 0, height = 0;
};

// image_width / image_height as given: 1..65535 (a key left out means the size is not known). A 0 would
// switch the size check off without a word, so it is refused.
static int check_image_size(long v, const char *key, const std::string &path)
{
    if (v < 1 || v > 65535)
        bad(path,
            std::string(key) + " is " + std::to_string(v) +
                ": a camera's size is 1..65535 px (leave image_width and image_height out when it is not "
                "known)");
    return int(v);
}

// ---- FileStorage XML -------------------------------------------------------------------------------------
// What `cv::FileStorage fs("cam.xml", WRITE)` writes, read by a small bounded parser rather than OpenCV's
// (as JSON is read with nlohmann-json): the <?xml?> declaration, comments, and elements with attributes,
// text and child elements, under <opencv_storage>. DOCTYPE, CDATA and processing instructions inside are
// refused. Matrices: <key type_id="opencv-matrix"><rows>, <cols>, <dt>, <data> (numbers separated by
// white space); a plain list: <key>numbers</key>. Other keys are ignored, as in YAML.
namespace xml
{
struct Node {
    std::string name, text;
    std::map<std::string, std::string> attrs;
    std::vector<Node> kids;
    int line = 0;
};

class Parser
{
  public:
    Parser(const std::string &t, const std::string &path) : t_(t), path_(path) {}
    Node document()
    {
        skip_misc(true);
        if (!at("<")) fail("expected the <opencv_storage> element");
        Node root = element(0);
        if (root.name != "opencv_storage")
            fail_at(root.line, "the root element is <" + root.name + ">, not <opencv_storage>");
        skip_misc(false);
        if (i_ < t_.size()) fail("text after </opencv_storage>");
        return root;
    }

  private:
    const std::string &t_;
    const std::string &path_;
    size_t i_ = 0;
    int line_ = 1;
    size_t nodes_ = 0;

    [[noreturn]] void fail_at(int line, const std::string &what) const
    {
        bad(path_, "line " + std::to_string(line) + ": " + what + " (only OpenCV FileStorage XML is read)");
    }
    [[noreturn]] void fail(const std::string &what) const { fail_at(line_, what); }
    bool at(const char *s) const { return t_.compare(i_, std::strlen(s), s) == 0; }
    void advance(size_t n)
    {
        for (size_t k = 0; k < n && i_ < t_.size(); k++, i_++)
            if (t_[i_] == '\n') line_++;
    }
    void skip_space()
    {
        while (i_ < t_.size() && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\r' || t_[i_] == '\n'))
            advance(1);
    }
    void skip_past(const char *end, const char *what)
    {
        const size_t e = t_.find(end, i_);
        if (e == std::string::npos) fail(std::string(what) + " is not closed");
        advance(e + std::strlen(end) - i_);
    }
    // white space, comments and (before the root only) the <?xml ...?> declaration
    void skip_misc(bool prolog)
    {
        for (;;) {
            skip_space();
            if (at("<!--"))
                skip_past("-->", "a comment");
            else if (prolog && at("<?xml"))
                skip_past("?>", "the <?xml ?> declaration");
            else if (at("<!") || at("<?"))
                fail("DOCTYPE, CDATA and processing instructions are not read");
            else
                return;
        }
    }
    std::string name()
    {
        const size_t a = i_;
        while (i_ < t_.size() && (std::isalnum(static_cast<unsigned char>(t_[i_])) || t_[i_] == '_' ||
                                  t_[i_] == '-' || t_[i_] == '.'))
            advance(1);
        if (i_ == a || !(std::isalpha(static_cast<unsigned char>(t_[a])) || t_[a] == '_'))
            fail("expected an element or attribute name");
        if (i_ - a > 256) fail("a name longer than 256 characters");
        return t_.substr(a, i_ - a);
    }
    // text up to the next '<', with the five predefined entities
    std::string text(char stop)
    {
        std::string out;
        while (i_ < t_.size() && t_[i_] != stop) {
            if (t_[i_] == '&') {
                static const std::pair<const char *, char> ent[] = {
                    {"&lt;", '<'}, {"&gt;", '>'}, {"&amp;", '&'}, {"&quot;", '"'}, {"&apos;", '\''}};
                bool found = false;
                for (const auto &e : ent)
                    if (at(e.first)) {
                        out += e.second;
                        advance(std::strlen(e.first));
                        found = true;
                        break;
                    }
                if (!found) fail("an entity other than &lt; &gt; &amp; &quot; &apos;");
                continue;
            }
            if (stop != '<' && t_[i_] == '<') fail("'<' in an attribute value");
            out += t_[i_];
            advance(1);
        }
        return out;
    }
    Node element(int depth)
    {
        if (depth > 16) fail("elements nested more than 16 deep");
        if (++nodes_ > 100000) fail("more than 100000 elements");
        Node n;
        n.line = line_;
        advance(1); // '<'
        n.name = name();
        for (;;) {
            skip_space();
            if (at("/>")) {
                advance(2);
                return n;
            }
            if (at(">")) {
                advance(1);
                break;
            }
            const std::string a = name();
            skip_space();
            if (!at("=")) fail("attribute " + a + " has no value");
            advance(1);
            skip_space();
            if (i_ >= t_.size() || (t_[i_] != '"' && t_[i_] != '\''))
                fail("attribute " + a + "'s value is not quoted");
            const char q = t_[i_];
            advance(1);
            std::string v = text(q);
            if (i_ >= t_.size()) fail("attribute " + a + "'s value is not closed");
            advance(1);
            if (!n.attrs.emplace(a, v).second) fail("attribute " + a + " appears twice");
        }
        for (;;) {
            n.text += text('<');
            if (i_ >= t_.size()) fail_at(n.line, "<" + n.name + "> is not closed");
            if (at("<!--")) {
                skip_past("-->", "a comment");
            } else if (at("</")) {
                advance(2);
                const std::string e = name();
                skip_space();
                if (!at(">")) fail("expected '>' after </" + e);
                advance(1);
                if (e != n.name)
                    fail("</" + e + "> closes <" + n.name + "> (opened on line " + std::to_string(n.line) +
                         ")");
                return n;
            } else if (at("<!") || at("<?")) {
                fail("DOCTYPE, CDATA and processing instructions are not read");
            } else {
                n.kids.push_back(element(depth + 1));
            }
        }
    }
};

bool blank(const std::string &s)
{
    return s.find_first_not_of(" \t\r\n") == std::string::npos;
}

// numbers separated by white space, at most max_elems
std::vector<double> numbers(const Node &n, const std::string &what, long max_elems, const std::string &path)
{
    if (!n.kids.empty()) bad(path, what + " must hold numbers separated by spaces");
    std::vector<double> v;
    std::istringstream in(n.text);
    for (std::string tok; in >> tok;) {
        if (!is_number(tok)) bad(path, what + ": '" + tok.substr(0, 32) + "' is not a number");
        if (long(v.size()) >= max_elems)
            bad(path, what + " has more than " + std::to_string(max_elems) + " elements");
        v.push_back(std::strtod(tok.c_str(), nullptr));
    }
    return v;
}

const Node *child(const Node &n, const char *name)
{
    for (const auto &k : n.kids)
        if (k.name == name) return &k;
    return nullptr;
}

long integer(const Node *n, const std::string &what, const std::string &path)
{
    if (!n || !n->kids.empty()) bad(path, what + " must be an integer");
    std::string t = n->text;
    const size_t a = t.find_first_not_of(" \t\r\n"), b = t.find_last_not_of(" \t\r\n");
    t = a == std::string::npos ? "" : t.substr(a, b - a + 1);
    if (t.empty() || t.size() > 9 || t.find_first_not_of("-0123456789") != std::string::npos ||
        t.find('-', 1) != std::string::npos || t == "-")
        bad(path, what + " must be an integer");
    return std::stol(t);
}

cv::Mat matrix(const Node &root, const char *key, long max_elems, const std::string &path)
{
    const Node *n = child(root, key);
    if (!n) return {};
    const std::string k = key;
    const auto type = n->attrs.find("type_id");
    if (type == n->attrs.end()) { // a plain list
        const std::vector<double> v = numbers(*n, k, max_elems, path);
        if (v.empty()) return {};
        cv::Mat m(1, int(v.size()), CV_64F);
        for (size_t i = 0; i < v.size(); i++) m.at<double>(0, int(i)) = v[i];
        return m;
    }
    if (type->second != "opencv-matrix")
        bad(path, k + ": type_id must be opencv-matrix, not '" + type->second.substr(0, 32) + "'");
    const long rr = integer(child(*n, "rows"), k + ": rows", path),
               cc = integer(child(*n, "cols"), k + ": cols", path);
    if (rr < 0 || cc < 0 || rr * cc > max_elems)
        bad(path, k + " is " + std::to_string(rr) + "x" + std::to_string(cc) + ", at most " +
                      std::to_string(max_elems) + " elements");
    const Node *dt = child(*n, "dt");
    std::string d = dt && dt->kids.empty() ? dt->text : "";
    d.erase(std::remove_if(d.begin(), d.end(),
                           [](char c) { return std::isspace(static_cast<unsigned char>(c)); }),
            d.end());
    if (d != "d" && d != "f") bad(path, k + ": dt must be d or f (an integer type clips the values)");
    const Node *data = child(*n, "data");
    if (!data) bad(path, k + ": no data");
    const std::vector<double> v = numbers(*data, k + ": data", max_elems, path);
    if (long(v.size()) != rr * cc)
        bad(path, k + ": data has " + std::to_string(v.size()) + " values, rows x cols is " +
                      std::to_string(rr * cc));
    if (rr * cc == 0) return {};
    cv::Mat m(int(rr), int(cc), CV_64F);
    for (size_t i = 0; i < v.size(); i++) m.at<double>(int(i / size_t(cc)), int(i % size_t(cc))) = v[i];
    return m;
}
} // namespace xml

static RawCamera raw_camera_xml(const std::string &text, const std::string &path)
{
    const xml::Node root = xml::Parser(text, path).document();
    std::map<std::string, int> seen;
    for (const auto &k : root.kids) {
        const auto [it, fresh] = seen.emplace(k.name, k.line);
        if (!fresh)
            bad(path, "line " + std::to_string(k.line) + ": " + k.name + " appears twice (first on line " +
                          std::to_string(it->second) + ")");
    }
    RawCamera r;
    r.K = xml::matrix(root, "camera_matrix", 9, path);
    r.D = xml::matrix(root, "distortion_coefficients", 14, path);
    auto size_of = [&](const char *key) {
        const xml::Node *n = xml::child(root, key);
        if (!n) return 0;
        return check_image_size(xml::integer(n, key, path), key, path);
    };
    r.width = size_of("image_width");
    r.height = size_of("image_height");
    return r;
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
        if (!n.isInt()) bad(path, std::string(key) + " must be an integer");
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
    if (!j.is_object()) bad(path, "a JSON camera file is an object (OpenCV FileStorage JSON)");
    RawCamera r;
    r.K = json_matrix(j, "camera_matrix", 9, path);
    r.D = json_matrix(j, "distortion_coefficients", 14, path);
    auto size_of = [&](const char *key) {
        if (!j.contains(key)) return 0;
        if (!j[key].is_number_integer()) bad(path, std::string(key) + " must be an integer");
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
        bad(path,
            std::string(raw.width ? "image_width without image_height" : "image_height without image_width") +
                ": give both (the camera's size is checked against each image) or neither");
    cv::Mat &K = raw.K, &D = raw.D;
    if (K.empty()) bad(path, "missing camera_matrix");
    if (K.rows != 3 || K.cols != 3) bad(path, "camera_matrix must be 3x3");
    K.convertTo(K, CV_64F);
    // K = [fx 0 cx; 0 fy cy; 0 0 1]: the other entries are named when they are not what they must be
    for (const auto &e : {std::array<int, 3>{1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {2, 2, 1}}) {
        const double v = K.at<double>(e[0], e[1]);
        if (v != e[2])
            bad(path, "camera_matrix[" + std::to_string(e[0]) + "][" + std::to_string(e[1]) + "] is " +
                          std::to_string(v) + ", must be " + std::to_string(e[2]) +
                          " (a camera matrix is [fx 0 cx; 0 fy cy; 0 0 1])");
    }
    Camera c;
    c.fx = K.at<double>(0, 0);
    c.fy = K.at<double>(1, 1);
    c.cx = K.at<double>(0, 2);
    c.cy = K.at<double>(1, 2);
    if (K.at<double>(0, 1) != 0) bad(path, "camera_matrix has skew; ballcal supports zero skew only");
    for (double v : {c.fx, c.fy, c.cx, c.cy})
        if (!std::isfinite(v)) bad(path, "camera_matrix has a non-finite entry");
    if (c.fx < 16 || c.fy < 16 || c.fx > 32767 || c.fy > 32767)
        bad(path, "focal length outside 16..32767 px");
    // the principal point where a camera can have it: within the board's Q16 range, and within a frame's size
    // of the frame when the size is known (before, cx 1e9 was read and refused later as "camera: ... outside
    // the fixed-point range", naming no file)
    for (const auto &pc : {std::make_pair("cx", c.cx), std::make_pair("cy", c.cy)}) {
        const int size = pc.first[1] == 'x' ? raw.width : raw.height;
        const double lo = size ? -double(size) : -32767, hi = size ? 2.0 * size : 32767;
        if (pc.second < lo || pc.second > hi)
            bad(path,
                std::string("camera_matrix ") + pc.first + " " + sig3(pc.second) + " px is outside " +
                    sig3(lo) + ".." + sig3(hi) + " px" +
                    (size ? std::string(" (the image is ") + std::to_string(size) + " px across)" : ""));
    }
    if (!D.empty()) {
        D.convertTo(D, CV_64F);
        D = D.reshape(1, 1);
        for (int i = 0; i < D.cols; i++) {
            double v = D.at<double>(0, i);
            if (!std::isfinite(v)) bad(path, "distortion_coefficients has a non-finite entry");
            if (i < 5)
                c.dist[size_t(i)] = v;
            else if (v != 0)
                bad(path, "distortion_coefficients beyond k3 (rational/thin-prism) are not supported");
        }
        for (double v : c.dist)
            if (std::fabs(v) >= 8) bad(path, "distortion coefficient outside +-8");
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
        bad(path, std::string("not a valid OpenCV YAML camera file (") + e.what() + ")");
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
        if (!a.is_array() || a.size() != 3) bad(path, what + " must be 3 numbers");
        for (size_t k = 0; k < 3; k++) {
            if (!a[k].is_number()) bad(path, what + " must be 3 numbers");
            out[k] = a[k].get<double>();
        }
    };
    if (starts_with_brace(text)) {
        const nlohmann::json j = parse_json_input(text, path);
        if (j.contains("cameras")) { // calibrate-camera's calibration.json
            const nlohmann::json &c = j["cameras"];
            if (!c.is_array() || c.size() != 1 || !c[0].is_object())
                bad(path, "holds " + std::to_string(c.is_array() ? c.size() : 0) +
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
            if (m.total() != 3) bad(path, std::string("needs ") + key + " (3 values)");
            m.convertTo(m, CV_64F);
            for (int k = 0; k < 3; k++) (key[0] == 'r' ? p.rvec : p.tvec)[size_t(k)] = m.at<double>(k);
        }
    }
    for (int k = 0; k < 3; k++)
        if (!std::isfinite(p.rvec[size_t(k)]) || !std::isfinite(p.tvec[size_t(k)]))
            bad(path, "rvec and tvec must be finite");
    if (std::hypot(p.rvec[0], p.rvec[1], p.rvec[2]) > 4 * M_PI)
        bad(path, "rvec is a rotation of more than 720 deg: not a Rodrigues vector");
    return p;
}

void save_stereo_yaml(const std::string &path, const std::string &name1, const Camera &c1,
                      const std::string &name2, const Camera &c2, const std::array<double, 3> &rvec,
                      const std::array<double, 3> &tvec)
{
    cv::Mat R;
    cv::Rodrigues(cv::Mat(cv::Vec3d(rvec[0], rvec[1], rvec[2])), R);
    auto K = [](const Camera &c) { return cv::Mat(cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1)); };
    auto D = [](const Camera &c) {
        return cv::Mat(cv::Matx<double, 1, 5>(c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]));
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

void save_camera_yaml(const std::string &path, const Camera &c)
{
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) bad(path, "cannot create camera file");
    if (c.width > 0 && c.height > 0)
        fs << "image_width" << c.width << "image_height" << c.height; // 0: unknown
    cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
    cv::Mat D = (cv::Mat_<double>(1, 5) << c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]);
    fs << "camera_matrix" << K << "distortion_coefficients" << D;
}

namespace
{
// PARAMS.json's numbers: present, a number, finite; integers whole within [0, 1e6] before any conversion.
double json_num(const nlohmann::json &o, const char *k, const std::string &path, const std::string &name)
{
    if (!o.contains(k)) bad(name, "missing " + path + k);
    if (!o[k].is_number()) bad(name, path + k + " must be a number");
    double v = o[k].get<double>();
    if (!std::isfinite(v)) bad(name, path + k + " is not finite");
    return v;
}
int json_int(const nlohmann::json &o, const char *k, const std::string &path, const std::string &name)
{
    const double v = json_num(o, k, path, name);
    if (v < 0 || v > 1e6 || v != std::floor(v)) bad(name, path + k + " must be a whole number in 0..1000000");
    return int(v);
}

// "poly": {principal [u0, v0], a [6], b [6]}
Poly parse_poly_json(const nlohmann::json &o, const std::string &name)
{
    if (!o.is_object()) bad(name, "poly must be an object");
    check_keys(o, {"principal", "a", "b"}, name, "poly.");
    Poly pl;
    if (!o.contains("principal") || !o["principal"].is_array() || o["principal"].size() != 2)
        bad(name, "poly.principal must be [u0, v0]");
    for (int k = 0; k < 2; k++) {
        if (!o["principal"][size_t(k)].is_number()) bad(name, "poly.principal must hold numbers");
    }
    pl.u0 = o["principal"][0].get<double>();
    pl.v0 = o["principal"][1].get<double>();
    for (const char *key : {"a", "b"}) {
        if (!o.contains(key) || !o[key].is_array() || o[key].size() != 6)
            bad(name, std::string("poly.") + key + " must be an array of 6 numbers");
        for (size_t k = 0; k < 6; k++) {
            if (!o[key][k].is_number()) bad(name, std::string("poly.") + key + " must hold numbers");
            double v = o[key][k].get<double>();
            if (!std::isfinite(v))
                bad(name, std::string("poly.") + key + "[" + std::to_string(k) + "] is not finite");
            (key[0] == 'a' ? pl.a : pl.b)[k] = v;
        }
    }
    return pl;
}

// "camera": {fx, fy, cx, cy, width, height, distortion [<= 5]}
Camera parse_camera_json(const nlohmann::json &o, const std::string &name)
{
    if (!o.is_object()) bad(name, "camera must be an object");
    check_keys(o, {"fx", "fy", "cx", "cy", "width", "height", "distortion"}, name, "camera.");
    Camera c;
    c.fx = json_num(o, "fx", "camera.", name);
    c.fy = json_num(o, "fy", "camera.", name);
    c.cx = json_num(o, "cx", "camera.", name);
    c.cy = json_num(o, "cy", "camera.", name);
    if (o.contains("width")) c.width = json_int(o, "width", "camera.", name);
    if (o.contains("height")) c.height = json_int(o, "height", "camera.", name);
    if (o.contains("distortion")) {
        const auto &d = o["distortion"];
        if (!d.is_array() || d.size() > 5)
            bad(name, "camera.distortion must be up to 5 numbers (k1 k2 p1 p2 k3)");
        for (size_t k = 0; k < d.size(); k++) {
            if (!d[k].is_number()) bad(name, "camera.distortion must hold numbers");
            c.dist[k] = d[k].get<double>();
            if (!std::isfinite(c.dist[k])) bad(name, "camera.distortion has a non-finite value");
        }
    }
    return c;
}

// "detect": {polarity, threshold, min_contrast, min_radius_px, max_radius_px}, into p
void parse_detect_json(const nlohmann::json &o, const std::string &name, Params &p)
{
    if (!o.is_object()) bad(name, "detect must be an object");
    check_keys(o, {"polarity", "threshold", "min_contrast", "min_radius_px", "max_radius_px"}, name,
               "detect.");
    if (o.contains("polarity")) {
        if (!o["polarity"].is_string()) bad(name, "detect.polarity must be a string");
        p.polarity = o["polarity"];
    }
    if (o.contains("threshold")) p.threshold = json_int(o, "threshold", "detect.", name);
    if (o.contains("min_contrast")) p.min_contrast = json_int(o, "min_contrast", "detect.", name);
    if (o.contains("min_radius_px")) p.min_radius_px = json_int(o, "min_radius_px", "detect.", name);
    if (o.contains("max_radius_px")) p.max_radius_px = json_int(o, "max_radius_px", "detect.", name);
}
} // namespace

// PARAMS.json (docs/formats.md): every key checked (unknown ones named with the nearest known), every value
// type- and range-checked; the ranges are to_fixed's, run here so that a bad file fails at load.
Params parse_params_json(const std::string &text, const std::string &name)
{
    const nlohmann::json j = parse_json_input(text, name);
    if (!j.is_object()) bad(name, "top level must be an object");
    Params p;
    if (!j.contains("format") || j["format"] != "ballcal-params")
        bad(name, "\"format\" must be \"ballcal-params\"");
    check_keys(j, {"format", "version", "correction", "poly", "camera", "sphere_radius_mm", "detect"}, name,
               "");
    p.version = json_int(j, "version", "", name);
    if (p.version != 1)
        bad(name, "unknown params version " + std::to_string(p.version) + " (this build reads 1)");
    if (j.contains("correction")) {
        if (!j["correction"].is_string()) bad(name, "correction must be a string");
        p.correction = j["correction"];
        p.correction_stated = true;
        if (p.correction != "none" && p.correction != "poly" && p.correction != "exact")
            bad(name, "correction must be none, poly or exact");
    }
    if (j.contains("poly") && !j["poly"].is_null()) p.poly = parse_poly_json(j["poly"], name);
    if (j.contains("camera") && !j["camera"].is_null()) p.camera = parse_camera_json(j["camera"], name);
    if (j.contains("sphere_radius_mm")) p.radius_mm = json_num(j, "sphere_radius_mm", "", name);
    if (j.contains("detect")) parse_detect_json(j["detect"], name, p);
    // A file that names no correction gets one rule, whoever reads it (sphere detect, board flash, Python):
    // poly with a poly block, else exact with a camera, else none.
    if (!p.correction_stated) {
        p.correction = p.poly ? "poly" : p.camera ? "exact" : "none";
        p.correction_stated = true;
    }
    (void)to_fixed(p, name);
    return p;
}

Params load_params_json(const std::string &path)
{
    return parse_params_json(read_input_file(path), path);
}

nlohmann::json params_to_json(const Params &p)
{
    nlohmann::json j;
    j["format"] = "ballcal-params";
    j["version"] = p.version;
    j["correction"] = p.correction;
    if (p.poly) { j["poly"] = {{"principal", {p.poly->u0, p.poly->v0}}, {"a", p.poly->a}, {"b", p.poly->b}}; }
    if (p.camera) {
        const Camera &c = *p.camera;
        j["camera"] = {{"fx", c.fx},       {"fy", c.fy},         {"cx", c.cx},          {"cy", c.cy},
                       {"width", c.width}, {"height", c.height}, {"distortion", c.dist}};
    }
    j["sphere_radius_mm"] = p.radius_mm;
    j["detect"] = {{"polarity", p.polarity},
                   {"threshold", p.threshold},
                   {"min_contrast", p.min_contrast},
                   {"min_radius_px", p.min_radius_px},
                   {"max_radius_px", p.max_radius_px}};
    return j;
}

bc_camera camera_to_fixed(const Camera &c)
{
    bc_camera b{};
    const std::string n = "camera";
    b.fx = q(c.fx, 16, n, "fx");
    b.fy = q(c.fy, 16, n, "fy");
    b.cx = q(c.cx, 16, n, "cx");
    b.cy = q(c.cy, 16, n, "cy");
    for (size_t i = 0; i < 5; i++) b.dist[i] = q(c.dist[i], 28, n, "distortion[" + std::to_string(i) + "]");
    return b;
}

// Poly coefficients are stored for offsets in units of 1024 px (bc_poly):
// a'[0..2] = a * 1024^2, a'[3..4] = a * 1024, a'[5] = a, all in Q16 px.
static const double kPolyScale[6] = {1048576.0, 1048576.0, 1048576.0, 1024.0, 1024.0, 1.0};

bc_params to_fixed(const Params &p, const std::string &name)
{
    bc_params b;
    bc_params_default(&b);
    if (p.polarity == "auto")
        b.det.polarity = BC_POL_AUTO;
    else if (p.polarity == "bright")
        b.det.polarity = BC_POL_BRIGHT;
    else if (p.polarity == "dark")
        b.det.polarity = BC_POL_DARK;
    else
        bad(name, "detect.polarity must be auto, bright or dark");
    if (p.threshold < 0 || p.threshold > 65535) bad(name, "detect.threshold outside 0..65535");
    if (p.min_contrast < 0 || p.min_contrast > 255) bad(name, "detect.min_contrast outside 0..255");
    if (p.min_radius_px < int(BC_MIN_RADIUS_PX) || p.max_radius_px > int(BC_MAX_RADIUS_PX) ||
        p.min_radius_px > p.max_radius_px)
        bad(name, "detect radii must satisfy " + std::to_string(BC_MIN_RADIUS_PX) +
                      " <= min_radius_px <= max_radius_px <= " + std::to_string(BC_MAX_RADIUS_PX));
    b.det.threshold = uint16_t(p.threshold);
    b.det.min_contrast = uint16_t(p.min_contrast);
    b.det.min_radius_px = uint16_t(p.min_radius_px);
    b.det.max_radius_px = uint16_t(p.max_radius_px);
    if (p.correction == "none")
        b.correction = BC_CORR_NONE;
    else if (p.correction == "poly")
        b.correction = BC_CORR_POLY;
    else if (p.correction == "exact")
        b.correction = BC_CORR_EXACT;
    else
        bad(name, "correction must be none, poly or exact");
    if (p.camera) {
        if (p.camera->fx < 16 || p.camera->fy < 16 || p.camera->fx > 32767 || p.camera->fy > 32767)
            bad(name, "camera focal length outside 16..32767 px");
        for (size_t i = 0; i < 5; i++)
            if (!(std::fabs(p.camera->dist[i]) < 8))
                bad(name, "camera.distortion[" + std::to_string(i) + "] outside +-8");
        b.cam = camera_to_fixed(*p.camera);
        b.has_camera = 1;
    }
    if (p.poly) {
        b.poly.u0 = q(p.poly->u0, 16, name, "poly.principal[0]");
        b.poly.v0 = q(p.poly->v0, 16, name, "poly.principal[1]");
        for (size_t i = 0; i < 6; i++) {
            b.poly.a[i] = q(p.poly->a[i] * kPolyScale[i], 16, name, "poly.a[" + std::to_string(i) + "]");
            b.poly.b[i] = q(p.poly->b[i] * kPolyScale[i], 16, name, "poly.b[" + std::to_string(i) + "]");
        }
        b.has_poly = 1;
    }
    if (!(p.radius_mm >= 0) || p.radius_mm > 30000) bad(name, "sphere_radius_mm outside 0..30000");
    b.radius_mm = q(p.radius_mm, 16, name, "sphere_radius_mm");
    if (b.correction == BC_CORR_POLY && !b.has_poly)
        bad(name, "correction is poly but there is no poly block");
    if (b.correction == BC_CORR_EXACT && !b.has_camera)
        bad(name, "correction is exact but there is no camera");
    int err = bc_params_check(&b);
    if (err) bad(name, std::string("parameters rejected by the core: ") + bc_strerror(err));
    return b;
}

Params from_fixed(const bc_params &b)
{
    Params p;
    p.polarity = b.det.polarity == BC_POL_BRIGHT ? "bright" : b.det.polarity == BC_POL_DARK ? "dark" : "auto";
    p.threshold = b.det.threshold;
    p.min_contrast = b.det.min_contrast;
    p.min_radius_px = b.det.min_radius_px;
    p.max_radius_px = b.det.max_radius_px;
    p.correction = b.correction == BC_CORR_POLY ? "poly" : b.correction == BC_CORR_EXACT ? "exact" : "none";
    if (b.has_camera) {
        Camera c;
        c.fx = std::ldexp(double(b.cam.fx), -16);
        c.fy = std::ldexp(double(b.cam.fy), -16);
        c.cx = std::ldexp(double(b.cam.cx), -16);
        c.cy = std::ldexp(double(b.cam.cy), -16);
        for (size_t i = 0; i < 5; i++) c.dist[i] = std::ldexp(double(b.cam.dist[i]), -28);
        p.camera = c;
    }
    if (b.has_poly) {
        Poly pl;
        pl.u0 = std::ldexp(double(b.poly.u0), -16);
        pl.v0 = std::ldexp(double(b.poly.v0), -16);
        for (size_t i = 0; i < 6; i++) {
            pl.a[i] = std::ldexp(double(b.poly.a[i]), -16) / kPolyScale[i];
            pl.b[i] = std::ldexp(double(b.poly.b[i]), -16) / kPolyScale[i];
        }
        p.poly = pl;
    }
    p.radius_mm = std::ldexp(double(b.radius_mm), -16);
    return p;
}

} // namespace ballcal
