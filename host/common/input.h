// Shared helpers for the host's readers of untrusted files: one message form
// ("NAME: what is wrong", std::runtime_error, exit 3), bounded file reads,
// range-checked JSON numbers.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace ballcal
{

[[noreturn]] void input_error(const std::string &name, const std::string &what);
// A measured number for a message, to the digits it supports: 3 significant ("%.3g"; whole from 1000 up), not
// std::to_string's 6 decimals ("0.023800", "41.896126 times").
std::string sig3(double v);
// "v +- sigma" with the 1 sigma to two significant digits and v to the same decimal place
// (1500.123 +- 0.012), as far as the 1 sigma supports them; v alone to 6 digits without a 1 sigma.
std::string value_pm(double v, double sigma);
// A depth for a plot's title or a line of text, to the digits it has: "780.5 mm", not "780".
std::string depth_text(double mm);
// A regular file of at most max_bytes (default 4 MiB), whole.
std::string read_input_file(const std::string &path, size_t max_bytes = size_t(4) << 20);
// A regular file open for reading, at most max_bytes long: the checks of read_input_file (named
// messages), then reads in order.
class InputFile
{
  public:
    InputFile(const std::string &path, size_t max_bytes);
    ~InputFile();
    InputFile(const InputFile &) = delete;
    InputFile &operator=(const InputFile &) = delete;
    size_t size() const { return size_; }
    // The next n bytes; throws naming the file when fewer are there.
    void read(uint8_t *dst, size_t n);

  private:
    std::string path_;
    int fd_ = -1;
    size_t size_ = 0, done_ = 0;
};
// The same into `buf`, which keeps its capacity across calls (frames of a batch).
void read_input_into(const std::string &path, size_t max_bytes, std::vector<uint8_t> &buf);
// Parses JSON text (at most 4 MiB), naming `name` in the error.
// comments: // and /* */ comments are allowed (OpenCV's FileStorage JSON writes them).
nlohmann::json parse_json_input(const std::string &text, const std::string &name, bool comments = false);
// o[k]: present, a number, finite, within lo..hi.
double json_number(const nlohmann::json &o, const char *k, const std::string &name, double lo, double hi);

// The name in `names` nearest to `s` (edit distance), for "did you mean" (empty when names is).
// distance: its edit distance from s (0 for a prefix match), when asked.
std::string nearest_name(const std::string &s, const std::vector<std::string> &names,
                         size_t *distance = nullptr);
// Refuses a key of object o (at `where`, e.g. "detect." or "" for the top level) that is not in
// `known`: "NAME: unknown key 'detect.treshold' (did you mean 'threshold'?)". Our formats are
// checked this way, so a misspelt key is never silently ignored.
void check_keys(const nlohmann::json &o, const std::vector<std::string> &known, const std::string &name,
                const std::string &where);

// The one CSV reader: comma-separated cells, CR-LF accepted, blank lines and lines that start with
// '#' skipped, the first other line the header. Rows keep their line numbers for messages.
struct CsvRow {
    int line = 0;
    std::vector<std::string> cells;
};
struct CsvTable {
    std::string name; // for messages
    std::vector<std::string> header;
    int header_line = 0;
    std::vector<CsvRow> rows;
    // "NAME: line L: what"
    [[noreturn]] void error(const CsvRow &row, const std::string &what) const;
    // cell k of row r as a finite number within lo..hi
    double number(const CsvRow &row, size_t k, double lo, double hi) const;
};
// Refuses an empty file and more than max_rows rows.
CsvTable parse_csv(const std::string &text, const std::string &name, size_t max_rows = 100000);
// "a,b,c" as a header
std::string csv_header_text(const std::vector<std::string> &header);

// A camera's name names its files (<name>.yaml): 1-64 letters, digits, '_', '-' or '.', not starting with
// '.'; throws naming `where` otherwise.
void check_camera_name(const std::string &name, const std::string &where);

// One camera of a RIG.json or WAND.json: {"name", "width", "height", "f_guess" (optional), and the file's own
// `more_keys`}. Refuses (naming `where`) a missing or bad name, an unknown key, a name among `taken`, a width
// or height outside 16..65535 and an f_guess outside 10..1e6 px (0 when absent).
struct CameraEntry {
    std::string name;
    int width = 0, height = 0;
    double f_guess = 0;
};
CameraEntry parse_camera_entry(const nlohmann::json &c, const std::string &where,
                               const std::vector<std::string> &more_keys, const std::vector<std::string> &taken);

} // namespace ballcal
