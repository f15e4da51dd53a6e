#include "sim_link.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

int sim_link_open(sim_link *l, const char *path)
{
    struct sockaddr_un a;
    struct stat st;
    l->listen_fd = l->fd = -1;
    if (strlen(path) >= sizeof a.sun_path) return BC_ERR_ARG;
    memset(&a, 0, sizeof a);
    a.sun_family = AF_UNIX;
    memcpy(a.sun_path, path, strlen(path) + 1);
    memcpy(l->path, a.sun_path, sizeof l->path);
    if (lstat(path, &st) == 0) {
        int probe;
        if (!S_ISSOCK(st.st_mode)) return BC_ERR_ARG; /* never remove anything but a stale socket */
        /* a socket that accepts a connection belongs to a running board: never take it over */
        probe = socket(AF_UNIX, SOCK_STREAM, 0);
        if (probe < 0) return BC_ERR_IO;
        if (connect(probe, (struct sockaddr *)&a, sizeof a) == 0) {
            close(probe);
            return BC_ERR_BUSY;
        }
        close(probe);
        unlink(path);
    }
    l->listen_fd = socket(AF_UNIX, SOCK_STREAM, 0);
    if (l->listen_fd < 0) return BC_ERR_IO;
    if (fcntl(l->listen_fd, F_SETFL, O_NONBLOCK) != 0) {
        close(l->listen_fd);
        l->listen_fd = -1;
        return BC_ERR_IO;
    }
    if (bind(l->listen_fd, (struct sockaddr *)&a, sizeof a) != 0 || listen(l->listen_fd, 1) != 0) {
        close(l->listen_fd);
        l->listen_fd = -1;
        return BC_ERR_IO;
    }
    return BC_OK;
}

void sim_link_close(sim_link *l)
{
    if (l->fd >= 0) close(l->fd);
    if (l->listen_fd >= 0) {
        close(l->listen_fd);
        unlink(l->path);
    }
    l->fd = l->listen_fd = -1;
}

static int wait_fd(int fd, short ev, uint32_t timeout_ms)
{
    struct pollfd p;
    int r;
    p.fd = fd;
    p.events = ev;
    p.revents = 0;
    do r = poll(&p, 1, (int)timeout_ms);
    while (r < 0 && errno == EINTR);
    return r;
}

static int l_read(void *ctx, uint8_t *buf, uint32_t cap, uint32_t timeout_ms)
{
    sim_link *l = ctx;
    ssize_t n;
    if (l->fd < 0) {
        if (wait_fd(l->listen_fd, POLLIN, timeout_ms) <= 0) return 0;
        l->fd = accept(l->listen_fd, NULL, NULL);
        if (l->fd >= 0 &&
            (fcntl(l->fd, F_SETFL, O_NONBLOCK) != 0 || fcntl(l->fd, F_SETFD, FD_CLOEXEC) != 0)) {
            close(l->fd);
            l->fd = -1;
        }
        return 0;
    }
    if (wait_fd(l->fd, POLLIN, timeout_ms) <= 0) return 0;
    do n = read(l->fd, buf, cap);
    while (n < 0 && errno == EINTR);
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return 0;
    if (n <= 0) {
        close(l->fd);
        l->fd = -1;
        return BC_ERR_IO;
    }
    return (int)n;
}

static int l_write(void *ctx, const uint8_t *buf, uint32_t n, uint32_t timeout_ms)
{
    sim_link *l = ctx;
    uint32_t done = 0;
    if (l->fd < 0) return BC_ERR_IO;
    while (done < n) {
        ssize_t w = send(l->fd, buf + done, n - done, MSG_NOSIGNAL);
        if (w < 0 && errno == EINTR) continue;
        if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
            if (wait_fd(l->fd, POLLOUT, timeout_ms) <= 0) return BC_ERR_TIMEOUT;
            continue;
        }
        if (w < 0) return BC_ERR_IO;
        done += (uint32_t)w;
    }
    return (int)n;
}

const bc_link_ops sim_link_ops = {l_read, l_write};
