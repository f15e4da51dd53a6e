#include "fw_linux.h"

#include <signal.h>
#include <string.h>
#include <time.h>

static volatile sig_atomic_t g_stop; /* set by SIGTERM / SIGINT */

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

uint64_t bc_linux_now_us(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000u + (uint64_t)t.tv_nsec / 1000u;
}

static uint64_t c_now(void *ctx)
{
    (void)ctx;
    return bc_linux_now_us();
}
const bc_clock_ops bc_linux_clock_ops = {c_now};

void bc_linux_catch_stop_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sa.sa_handler = SIG_IGN;
    sigaction(SIGPIPE, &sa, NULL);
}

int bc_linux_stop_requested(void)
{
    return g_stop != 0;
}
