#include "common/output.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include <fcntl.h>
#include <unistd.h>

namespace ballcal
{

void write_text_file(const std::string &path, const std::string &text, const std::string &what)
{
    const std::string tmp = path + ".tmp." + std::to_string(getpid());
    auto fail = [&](const char *step) {
        const std::string why = std::strerror(errno);
        std::remove(tmp.c_str());
        throw std::runtime_error(path + ": cannot write the " + what + " (" + step + ": " + why + ")");
    };
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        const std::string why = std::strerror(errno);
        throw std::runtime_error(path + ": cannot write the " + what + " (" + why + ")");
    }
    size_t done = 0;
    while (done < text.size()) {
        const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            ::close(fd);
            fail("write");
        }
        done += size_t(n);
    }
    if (::fsync(fd) != 0 && errno != EINVAL) {
        ::close(fd);
        fail("fsync");
    }
    if (::close(fd) != 0) fail("close");
    if (std::rename(tmp.c_str(), path.c_str()) != 0) fail("rename");
}

} // namespace ballcal
