#include "common/output.h"
#include "common/printable.h"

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

} // namespace ballcal
