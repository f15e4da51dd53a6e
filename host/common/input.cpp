#include "common/input.h"
#include "common/printable.h"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace ballcal
{

namespace
{
// The code point of the UTF-8 sequence at s[i] and its length; 0 when it is not one (a stray
// continuation byte, a truncated or overlong sequence, a surrogate, beyond U+10FFFF).
size_t utf8_at(const std::string &s, size_t i, uint32_t &cp)
{
    const auto b = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
    const unsigned char c = b(i);
    size_t n;
    uint32_t min;
    if (c < 0x80) {
        cp = c;
        return 1;
    } else if (c >= 0xC2 && c <= 0xDF) {
        n = 2, cp = c & 0x1Fu, min = 0x80;
    } else if (c >= 0xE0 && c <= 0xEF) {
        n = 3, cp = c & 0x0Fu, min = 0x800;
    } else if (c >= 0xF0 && c <= 0xF4) {
        n = 4, cp = c & 0x07u, min = 0x10000;
    } else
        return 0;
    if (i + n > s.size()) return 0;
    for (size_t k = 1; k < n; k++) {
        if ((b(i + k) & 0xC0) != 0x80) return 0;
        cp = (cp << 6) | (b(i + k) & 0x3Fu);
    }
    if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
    return n;
}
} // namespace

std::string printable(const std::string &s, bool escape_backslash)
{
    static const char hex[] = "0123456789abcdef";
    std::string out;
    out.reserve(s.size());
    auto byte = [&](unsigned char c) {
        out += "\\x";
        out += hex[c >> 4];
        out += hex[c & 15];
    };
    for (size_t i = 0; i < s.size();) {
        const unsigned char c = static_cast<unsigned char>(s[i]);
        uint32_t cp = 0;
        const size_t n = utf8_at(s, i, cp);
        if (c == '\\') {
            out += escape_backslash ? "\\\\" : "\\";
        } else if (c == '\n') {
            out += "\\n";
        } else if (c == '\r') {
            out += "\\r";
        } else if (c == '\t') {
            out += "\\t";
        } else if (c < 0x20 || c == 0x7f || n == 0) {
            byte(c);
            i++;
            continue;
        } else if (cp >= 0x80 && cp <= 0x9F) { // C1 controls: CSI, OSC, ... on some terminals
            for (size_t k = 0; k < n; k++) byte(static_cast<unsigned char>(s[i + k]));
        } else if (cp == 0x2028 || cp == 0x2029 || (cp >= 0x202A && cp <= 0x202E) ||
                   (cp >= 0x2066 && cp <= 0x2069)) { // line breaks and bidi overrides
            out += "\\u";
            for (int sh = 12; sh >= 0; sh -= 4) out += hex[(cp >> sh) & 15];
        } else {
            out.append(s, i, n);
        }
        i += n == 0 ? 1 : n;
    }
    return out;
}

bool valid_utf8(const std::string &s)
{
    for (size_t i = 0; i < s.size();) {
        uint32_t cp;
        const size_t n = utf8_at(s, i, cp);
        if (n == 0) return false;
        i += n;
    }
    return true;
}

void input_error(const std::string &name, const std::string &what)
{
    // the name is outside text (a file name can hold ESC, BEL or a newline): escaped once, here
    throw std::runtime_error(printable(name) + ": " + what);
}

std::string nearest_name(const std::string &s, const std::vector<std::string> &names, size_t *distance)
{
    std::string best;
    size_t bd = SIZE_MAX;
    if (distance) *distance = 0;
    for (const auto &n : names) // a known name that the word begins (stage -> stage_mm), or that begins it
        if (!s.empty() && (n.compare(0, s.size(), s) == 0 || s.compare(0, n.size(), n) == 0)) return n;
    for (const auto &n : names) {
        std::vector<size_t> d(n.size() + 1);
        for (size_t j = 0; j <= n.size(); j++) d[j] = j;
        for (size_t i = 1; i <= s.size(); i++) {
            size_t diag = d[0];
            d[0] = i;
            for (size_t j = 1; j <= n.size(); j++) {
                const size_t up = d[j];
                d[j] = std::min({d[j] + 1, d[j - 1] + 1, diag + (s[i - 1] == n[j - 1] ? 0 : 1)});
                diag = up;
            }
        }
        if (d[n.size()] < bd) bd = d[n.size()], best = n;
    }
    if (distance) *distance = bd;
    return best;
}

void check_keys(const nlohmann::json &o, const std::vector<std::string> &known, const std::string &name,
                const std::string &where)
{
    if (!o.is_object()) return;
    for (const auto &kv : o.items())
        if (std::find(known.begin(), known.end(), kv.key()) == known.end()) {
            std::string k = printable(kv.key().substr(0, 64)) + (kv.key().size() > 64 ? "..." : "");
            input_error(name, "unknown key '" + where + k + "' (did you mean '" + where +
                                  nearest_name(kv.key().substr(0, 64), known) + "'?)");
        }
}

InputFile::InputFile(const std::string &path, size_t max_bytes) : path_(path)
{
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd_ < 0) {
        const int e = errno;
        input_error(path, e == ENOENT ? "cannot open (no such file)"
                                      : std::string("cannot open (") + std::strerror(e) + ")");
    }
    struct stat st;
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
        ::close(fd_);
        input_error(path, "cannot open (not a regular file: a directory, device or pipe)");
    }
    size_ = size_t(st.st_size);
    if (size_ > max_bytes) {
        ::close(fd_);
        input_error(path, "larger than " + std::to_string(max_bytes >> 20) + " MiB");
    }
}

InputFile::~InputFile()
{
    ::close(fd_);
}

void InputFile::read(uint8_t *dst, size_t n)
{
    size_t got = 0;
    while (got < n) {
        const ssize_t r = ::read(fd_, dst + got, n - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += size_t(r);
    }
    done_ += got;
    if (got != n)
        input_error(path_, "read error (" + std::to_string(done_) + " of " + std::to_string(size_) +
                               " bytes: the file shrank while it was read?)");
}

void read_input_into(const std::string &path, size_t max_bytes, std::vector<uint8_t> &buf)
{
    // One open, one fstat and bulk reads into a buffer the caller keeps: a batch of frames pays no
    // allocation, zero-fill or page fault per file once the buffer has grown to the largest.
    InputFile f(path, max_bytes);
    buf.resize(f.size());
    f.read(buf.data(), f.size());
}

std::string read_input_file(const std::string &path, size_t max_bytes)
{
    std::vector<uint8_t> b;
    read_input_into(path, max_bytes, b);
    return std::string(b.begin(), b.end());
}

namespace
{
// A key that an object holds twice: nlohmann keeps the last silently; every format here refuses it.
struct DuplicateKey {
    std::string path;
};

// What is wrong with text that is not UTF-8 JSON, before the parser says it in its own words.
std::string json_encoding_problem(const std::string &t)
{
    const auto b = [&](size_t i) { return i < t.size() ? uint8_t(t[i]) : 0xFFu; };
    if ((b(0) == 0xFF && b(1) == 0xFE) || (b(0) == 0xFE && b(1) == 0xFF) ||
        (t.size() >= 2 && (!b(0) || !b(1))))
        return "is UTF-16 or UTF-32 text: save it as UTF-8";
    if (t.find('\0') != std::string::npos) return "holds a NUL byte: not a text file";
    return "";
}
} // namespace

nlohmann::json parse_json_input(const std::string &text, const std::string &name, bool comments)
{
    if (text.size() > (size_t(4) << 20)) input_error(name, "larger than 4 MiB");
    const std::string enc = json_encoding_problem(text);
    if (!enc.empty()) input_error(name, enc);
    // Each open container: its name in its parent ("camera", "[3]"), whether it is an array and how many
    // elements it has had, an object's keys so far. A key met twice is refused by its path
    // (`frames[3].images.cam0`): the last one would win, silently, in nlohmann and in most readers.
    struct Open {
        std::string name;
        bool array = false;
        size_t count = 0;
        std::vector<std::string> keys;
    };
    std::vector<Open> open;
    std::string last_key;
    const auto path = [&](const std::string &key) {
        std::string p;
        for (size_t i = 1; i < open.size(); i++)
            p += (p.empty() || open[i].name[0] == '[' ? "" : ".") + open[i].name;
        return p + (p.empty() ? "" : ".") + key;
    };
    auto cb = [&](int, nlohmann::json::parse_event_t ev, nlohmann::json &parsed) {
        using E = nlohmann::json::parse_event_t;
        switch (ev) {
        case E::object_start:
        case E::array_start: {
            Open o;
            if (!open.empty())
                o.name = open.back().array ? "[" + std::to_string(open.back().count) + "]" : last_key;
            o.array = ev == E::array_start;
            open.push_back(std::move(o));
            break;
        }
        case E::object_end:
        case E::array_end:
            if (!open.empty()) open.pop_back();
            if (!open.empty() && open.back().array) open.back().count++;
            break;
        case E::key: {
            last_key = parsed.get<std::string>();
            auto &k = open.back().keys;
            if (std::find(k.begin(), k.end(), last_key) != k.end()) throw DuplicateKey{path(last_key)};
            k.push_back(last_key);
            break;
        }
        case E::value:
            if (!open.empty() && open.back().array) open.back().count++;
            break;
        }
        return true;
    };
    try {
        return nlohmann::json::parse(text, cb, true, comments);
    } catch (const DuplicateKey &d) {
        std::string p = printable(d.path.substr(0, 120)) + (d.path.size() > 120 ? "..." : "");
        input_error(name, "key '" + p + "' appears twice (which one is meant? give each key once)");
    } catch (const nlohmann::json::parse_error &e) {
        // "[json.exception.parse_error.101] parse error at line 1, column 5: syntax error ..." without the
        // library's tag
        std::string w = e.what();
        const size_t k = w.find("parse error ");
        if (k != std::string::npos) w = w.substr(k + 12);
        input_error(name, "not valid JSON " + printable(w)); // "last read: '...'" echoes the input
    } catch (const nlohmann::json::exception &e) {
        std::string w = e.what();
        const size_t k = w.find("] ");
        input_error(name, "not valid JSON: " + printable(k == std::string::npos ? w : w.substr(k + 2)));
    }
}

double json_number(const nlohmann::json &o, const char *k, const std::string &name, double lo, double hi)
{
    if (!o.is_object() || !o.contains(k)) input_error(name, std::string("missing ") + k);
    if (!o[k].is_number()) input_error(name, std::string(k) + " must be a number");
    const double v = o[k].get<double>();
    if (!std::isfinite(v) || v < lo || v > hi)
        input_error(name, std::string(k) + " = " + std::to_string(v) + " is outside " + std::to_string(lo) +
                              ".." + std::to_string(hi));
    return v;
}

void CsvTable::error(const CsvRow &row, const std::string &what) const
{
    input_error(name, "line " + std::to_string(row.line) + ": " + what);
}

double CsvTable::number(const CsvRow &row, size_t k, double lo, double hi) const
{
    const std::string &c = row.cells.at(k);
    const std::string col = k < header.size() ? header[k] : "field " + std::to_string(k + 1);
    char *end = nullptr;
    const double v = std::strtod(c.c_str(), &end);
    if (c.empty() || end != c.c_str() + c.size()) error(row, col + " ('" + c + "') is not a number");
    if (!std::isfinite(v)) error(row, col + " is not finite");
    if (v < lo || v > hi)
        error(row, col + " = " + c + " is outside " + std::to_string(lo) + ".." + std::to_string(hi));
    return v;
}

CsvTable parse_csv(const std::string &text, const std::string &name, size_t max_rows)
{
    CsvTable t;
    t.name = name;
    if (text.size() >= 2 && (uint8_t(text[0]) == 0xFF || uint8_t(text[0]) == 0xFE || !text[0] || !text[1]))
        input_error(name, "is UTF-16 or UTF-32 text: save it as UTF-8");
    size_t pos = text.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0; // a UTF-8 byte order mark is skipped
    int ln = 0;
    bool have_header = false;
    while (pos < text.size()) {
        size_t eol = text.find('\n', pos);
        if (eol == std::string::npos) eol = text.size();
        std::string line = text.substr(pos, eol - pos);
        pos = eol + 1;
        ln++;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty() || line[0] == '#') continue;
        CsvRow r;
        r.line = ln;
        size_t a = 0;
        for (;;) {
            const size_t b = line.find(',', a);
            r.cells.push_back(line.substr(a, b == std::string::npos ? std::string::npos : b - a));
            if (b == std::string::npos) break;
            a = b + 1;
        }
        if (!have_header) {
            t.header = r.cells;
            t.header_line = ln;
            have_header = true;
            continue;
        }
        if (t.rows.size() >= max_rows) input_error(name, "more than " + std::to_string(max_rows) + " rows");
        t.rows.push_back(std::move(r));
    }
    if (!have_header) input_error(name, "empty file (expected a header line)");
    return t;
}

std::string csv_header_text(const std::vector<std::string> &header)
{
    std::string s;
    for (const auto &h : header) s += (s.empty() ? "" : ",") + h;
    return s;
}

std::string sig3(double v)
{
    char b[32];
    // 3 significant digits, but whole numbers from 1000 up (2878, not 2.88e+03)
    std::snprintf(b, sizeof b, std::fabs(v) >= 1000 && std::fabs(v) < 1e15 ? "%.0f" : "%.3g", v);
    return b;
}

std::string value_pm(double v, double sigma)
{
    char b[80];
    if (!(sigma > 0) || !std::isfinite(sigma) || !std::isfinite(v)) {
        std::snprintf(b, sizeof b, "%.6g", v);
        return b;
    }
    // two significant digits of the 1 sigma, and the value to the same decimal place
    const int decimals = std::clamp(1 - int(std::floor(std::log10(sigma))), 0, 15);
    if (std::fabs(v) < 0.5 * std::pow(10.0, -decimals)) v = 0; // "0.0000", not "-0.0000"
    std::snprintf(b, sizeof b, "%.*f +- %.*f", decimals, v, decimals, sigma);
    return b;
}

CameraEntry parse_camera_entry(const nlohmann::json &c, const std::string &where,
                               const std::vector<std::string> &more_keys,
                               const std::vector<std::string> &taken)
{
    if (!c.is_object() || !c.contains("name") || !c["name"].is_string()) input_error(where, "needs a name");
    std::vector<std::string> keys = {"name", "width", "height"};
    keys.insert(keys.end(), more_keys.begin(), more_keys.end());
    keys.push_back("f_guess");
    check_keys(c, keys, where, "");
    CameraEntry e;
    e.name = c["name"].get<std::string>();
    check_camera_name(e.name, where);
    for (const std::string &t : taken)
        if (t == e.name) input_error(where, "the name '" + e.name + "' is used twice");
    for (const char *k : {"width", "height"}) // pixels: whole numbers (1392.5 is not a sensor's width)
        if (c.is_object() && c.contains(k) && c[k].is_number() &&
            c[k].get<double>() != std::floor(c[k].get<double>())) {
            char v[32];
            std::snprintf(v, sizeof v, "%.10g", c[k].get<double>());
            input_error(where, std::string(k) + " = " + v + " is not a whole number of pixels");
        }
    e.width = int(json_number(c, "width", where, 16, 65535));
    e.height = int(json_number(c, "height", where, 16, 65535));
    e.f_guess = c.contains("f_guess") ? json_number(c, "f_guess", where, 10, 1e6) : 0;
    return e;
}

std::string depth_text(double mm)
{
    char b[40];
    std::snprintf(b, sizeof b, "%.1f mm", mm);
    return b;
}

void check_camera_name(const std::string &name, const std::string &where)
{
    // the name becomes <name>.yaml in the output folder: a plain file name
    const bool plain =
        !name.empty() && name.size() <= 64 && name[0] != '.' &&
        std::all_of(name.begin(), name.end(), [](char ch) {
            return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.';
        });
    if (!plain)
        input_error(where, "name must be 1-64 letters, digits, '_', '-' or '.', not starting with '.' (it "
                           "names the camera's .yaml file)");
}

} // namespace ballcal
