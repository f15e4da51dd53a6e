#include "common/output.h"
#include "common/input.h"
#include "common/printable.h"

#include <filesystem>
#include <system_error>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include <cstdlib>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace ballcal
{

namespace
{
// Writes to an existing file that is not a regular one (a device, a FIFO: -o /dev/stdout), in place: a rename
// would replace the node itself with a regular file.
// All of text to fd; false (errno set) on a failed write.
bool write_all(int fd, const std::string &text)
{
    size_t done = 0;
    while (done < text.size()) {
        const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            if (n == 0) errno = EIO;
            return false;
        }
        done += size_t(n);
    }
    return true;
}

void write_in_place(const std::string &path, const std::string &text, const std::string &what)
{
    const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
    if (fd < 0 || !write_all(fd, text)) {
        const std::string why = std::strerror(errno);
        if (fd >= 0) ::close(fd);
        throw std::runtime_error(printable(path) + ": cannot write the " + what + " (" + why + ")");
    }
    if (::close(fd) != 0) {
        const std::string why = std::strerror(errno);
        throw std::runtime_error(printable(path) + ": cannot write the " + what + " (" + why + ")");
    }
}
} // namespace

void write_text_file(const std::string &path_in, const std::string &text, const std::string &what)
{
    // A symbolic link is written through (its target replaced whole, the link kept); a device or FIFO in
    // place.
    std::string path = path_in;
    struct stat st;
    if (::stat(path_in.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
        if (S_ISDIR(st.st_mode))
            throw std::runtime_error(printable(path_in) + ": cannot write the " + what +
                                     " (it is a directory)");
        write_in_place(path_in, text, what);
        return;
    }
    if (::lstat(path_in.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) {
        char *real = ::realpath(path_in.c_str(), nullptr);
        if (real) {
            path = real;
            std::free(real);
        }
    }
    const std::string tmp = path + ".tmp." + std::to_string(getpid());
    auto fail = [&](const char *step) {
        const std::string why = std::strerror(errno);
        std::remove(tmp.c_str());
        throw std::runtime_error(printable(path_in) + ": cannot write the " + what + " (" + step + ": " +
                                 why + ")");
    };
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        const std::string why = std::strerror(errno);
        throw std::runtime_error(printable(path_in) + ": cannot write the " + what + " (" + why + ")");
    }
    if (!write_all(fd, text)) {
        ::close(fd);
        fail("write");
    }
    if (::fsync(fd) != 0 && errno != EINVAL) {
        ::close(fd);
        fail("fsync");
    }
    if (::close(fd) != 0) fail("close");
    if (std::rename(tmp.c_str(), path.c_str()) != 0) fail("rename");
}

std::string csv_field(const std::string &x)
{
    if (x.find_first_of(",\"\n") == std::string::npos) return x;
    std::string o = "\"";
    for (char c : x) o += c == '"' ? std::string("\"\"") : std::string(1, c);
    return o + "\"";
}

OutDir::OutDir(const std::string &dir) : dir_(dir)
{
    if (dir_.empty()) return;
    std::error_code ec;
    const auto st = std::filesystem::status(dir_, ec);
    if (std::filesystem::exists(st) && !std::filesystem::is_directory(st))
        input_error(dir_, "-o: exists and is not a folder");
}

OutDir::~OutDir()
{
    std::error_code ec;
    if (!tmp_.empty()) std::filesystem::remove_all(tmp_, ec);
}

std::string OutDir::stage(const std::string &name)
{
    if (tmp_.empty()) {
        std::filesystem::path d = std::filesystem::path(dir_).lexically_normal();
        if (d.filename().empty()) d = d.parent_path();
        const std::filesystem::path parent = d.parent_path().empty() ? "." : d.parent_path();
        tmp_ = (parent / ("." + d.filename().string() + ".partial-" + std::to_string(getpid()))).string();
        std::error_code ec;
        std::filesystem::remove_all(tmp_, ec);
        if (!std::filesystem::create_directories(tmp_, ec) || ec)
            throw std::runtime_error(dir_ + ": cannot write the output folder (" + ec.message() + ")");
    }
    names_.push_back(name);
    return tmp_ + "/" + name;
}

void OutDir::commit()
{
    std::error_code ec;
    std::filesystem::create_directories(dir_, ec);
    if (ec) throw std::runtime_error(dir_ + ": cannot write the output folder (" + ec.message() + ")");
    for (const std::string &n : names_) {
        std::filesystem::rename(tmp_ + "/" + n, dir_ + "/" + n, ec);
        if (ec) throw std::runtime_error(dir_ + "/" + n + ": cannot write it (" + ec.message() + ")");
    }
}

} // namespace ballcal
