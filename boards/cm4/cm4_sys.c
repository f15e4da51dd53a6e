/* The real system calls (the default cm4_sys). */
#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include "cm4.h"

static int s_open(const char *p, int flags)
{
    return open(p, flags);
}
static int s_ioctl(int fd, unsigned long req, void *arg)
{
    return ioctl(fd, req, arg);
}
static void *s_mmap(size_t len, int fd, off_t off)
{
    void *p = mmap(NULL, len, PROT_READ | PROT_WRITE, MAP_SHARED, fd, off);
    return p == MAP_FAILED ? NULL : p;
}

const cm4_sys cm4_sys_linux = {s_open, close, s_ioctl, poll,   s_mmap, munmap,
                               read,   write, pread,   pwrite, fsync};
