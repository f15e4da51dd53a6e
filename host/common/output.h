// Files the tools write: whole or not at all. A command that fails half-way leaves no torn or invalid file
// where a user (or the next command) would read one, and an existing file is replaced only by a complete one.
#pragma once
#include <string>

namespace ballcal
{

// Writes `text` to `path` through a temporary file in the same directory, flushed and renamed over `path`
// (atomic on POSIX file systems). Throws std::runtime_error "PATH: cannot write the WHAT (reason)".
void write_text_file(const std::string &path, const std::string &text, const std::string &what);

} // namespace ballcal
