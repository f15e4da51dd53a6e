// Files the tools write: whole or not at all. A command that fails half-way leaves no torn or invalid file
// where a user (or the next command) would read one, and an existing file is replaced only by a complete one.
#pragma once
#include <string>
#include <vector>

namespace ballcal
{

// Writes `text` to `path` through a temporary file in the same directory, flushed and renamed over `path`
// (atomic on POSIX file systems). Throws std::runtime_error "PATH: cannot write the WHAT (reason)".
void write_text_file(const std::string &path, const std::string &text, const std::string &what);

// One CSV field as RFC 4180 writes it: quoted, with its quotes doubled, when it holds a comma, a quote or a
// line break; as it is otherwise.
std::string csv_field(const std::string &x);

// The output folder (-o) of a calibration, written whole or not at all: the caller checks every option and
// input and solves first; only then are the files written, into a staging folder beside DIR, and moved
// into DIR together (each rename atomic). A command that fails leaves DIR as it was. An empty DIR is "no
// output folder" (on() is false).
class OutDir
{
  public:
    // Refuses (input_error, naming DIR) a DIR that exists and is not a folder.
    explicit OutDir(const std::string &dir);
    OutDir(const OutDir &) = delete;
    OutDir &operator=(const OutDir &) = delete;
    ~OutDir();
    bool on() const { return !dir_.empty(); }
    // where `name` will be once written (what the outputs name)
    std::string final_path(const std::string &name) const { return dir_ + "/" + name; }
    // where to write `name` now: the staging folder (created on first use)
    std::string stage(const std::string &name);
    // moves every staged file into DIR
    void commit();

  private:
    std::string dir_, tmp_;
    std::vector<std::string> names_;
};

} // namespace ballcal
