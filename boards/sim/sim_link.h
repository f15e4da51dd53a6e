/*
 * The sim board's link: a Unix stream socket the firmware listens on
 * (`ballcal-fw --link unix:PATH`). One host at a time; when it disconnects,
 * read() reports BC_ERR_IO once (the firmware starts a fresh session) and the
 * next host is accepted.
 */
#ifndef BALLCAL_SIM_LINK_H
#define BALLCAL_SIM_LINK_H

#include "hal.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sim_link {
    int listen_fd, fd;
    char path[108];
} sim_link;

extern const bc_link_ops sim_link_ops;
static inline bc_link sim_link_dev(sim_link *l)
{
    bc_link d = {&sim_link_ops, l};
    return d;
}

/* Binds and listens on path. A stale socket file (nobody accepts on it) is replaced; one that a
 * running board serves is left alone: BC_ERR_BUSY. Anything but a socket there: BC_ERR_ARG. */
int sim_link_open(sim_link *l, const char *path);
void sim_link_close(sim_link *l);

#ifdef __cplusplus
}
#endif

#endif
