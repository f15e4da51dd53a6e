// Shared helpers for the host's readers of untrusted files: one message form
// ("NAME: what is wrong", std::runtime_error, exit 3), bounded file reads,
// range-checked JSON numbers.
#pragma once
#include <cstddef>
#include <string>

#include <nlohmann/json.hpp>

namespace ballcal
{

[[noreturn]] void input_error(const std::string &name, const std::string &what);
// A regular file of at most max_bytes (default 4 MiB), whole.
std::string read_input_file(const std::string &path, size_t max_bytes = size_t(4) << 20);
// Parses JSON text (at most 4 MiB), naming `name` in the error.
nlohmann::json parse_json_input(const std::string &text, const std::string &name);
// o[k]: present, a number, finite, within lo..hi.
double json_number(const nlohmann::json &o, const char *k, const std::string &name, double lo, double hi);

} // namespace ballcal
