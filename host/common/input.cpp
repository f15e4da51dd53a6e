#include "common/input.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace ballcal
{

void input_error(const std::string &name, const std::string &what)
{
    throw std::runtime_error(name + ": " + what);
}

std::string read_input_file(const std::string &path, size_t max_bytes)
{
    std::error_code ec;
    const auto st = std::filesystem::status(path, ec);
    if (!std::filesystem::exists(st)) input_error(path, "cannot open (no such file)");
    if (!std::filesystem::is_regular_file(st))
        input_error(path, "cannot open (not a regular file: a directory, device or pipe)");
    const auto size = std::filesystem::file_size(path, ec);
    if (ec || size > max_bytes) input_error(path, "larger than " + std::to_string(max_bytes >> 20) + " MiB");
    std::ifstream in(path, std::ios::binary);
    if (!in) input_error(path, "cannot open");
    std::string s(size_t(size), '\0');
    in.read(&s[0], std::streamsize(size));
    if (size_t(in.gcount()) != size) input_error(path, "read error");
    return s;
}

nlohmann::json parse_json_input(const std::string &text, const std::string &name)
{
    if (text.size() > (size_t(4) << 20)) input_error(name, "larger than 4 MiB");
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception &e) {
        input_error(name, std::string("not valid JSON: ") + e.what());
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

} // namespace ballcal
