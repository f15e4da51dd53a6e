/*
 * The CM4 board's drivers behind the firmware HAL (boards/cm4/board.mk):
 * V4L2 mmap capture, libgpiod 1.6 (v1 API) trigger lines, a USB FunctionFS
 * link, and an MTD (or eMMC partition) parameter flash.
 *
 * Every system call goes through a cm4_sys table: the real one calls the
 * kernel, the tests pass fakes that behave like the drivers (partial reads,
 * EAGAIN, EINTR, timeouts, short buffers). libgpiod is reached through
 * cm4_gpiod_api for the same reason.
 */
#ifndef BALLCAL_CM4_H
#define BALLCAL_CM4_H

#include <poll.h>
#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>
#include <time.h>

#include "hal.h"

typedef struct cm4_sys {
    int (*open)(const char *path, int flags);
    int (*close)(int fd);
    int (*ioctl)(int fd, unsigned long req, void *arg);
    int (*poll)(struct pollfd *p, nfds_t n, int timeout_ms);
    void *(*mmap)(size_t len, int fd, off_t off);
    int (*munmap)(void *p, size_t len);
    ssize_t (*read)(int fd, void *buf, size_t n);
    ssize_t (*write)(int fd, const void *buf, size_t n);
    ssize_t (*pread)(int fd, void *buf, size_t n, off_t off);
    ssize_t (*pwrite)(int fd, const void *buf, size_t n, off_t off);
    int (*fsync)(int fd);
} cm4_sys;
extern const cm4_sys cm4_sys_linux;

/* ---- V4L2 sensor ---- */
#define CM4_V4L2_BUFS 6 /* the firmware may hold 3; the driver keeps the rest filling */
typedef struct cm4_v4l2 {
    const cm4_sys *sys;
    const char *dev;
    const char *media; /* the media controller (NULL: none); its sensor pad is set at set_format */
    char subdev[32];   /* the sensor's subdevice node, once found */
    char sensor[32];   /* and its entity name */
    int fd;
    uint32_t width, height, stride, sizeimage, pixfmt;
    uint8_t bits;
    void *start[CM4_V4L2_BUFS];
    size_t length[CM4_V4L2_BUFS];
    uint32_t nbufs;
    uint32_t out_mask; /* buffers handed to the firmware (it holds up to BC_FW_HOLD + 1) */
    int streaming;
    char err[320]; /* why the last call failed */
} cm4_v4l2;
extern const bc_sensor_ops cm4_v4l2_ops;
void cm4_v4l2_init(cm4_v4l2 *v, const cm4_sys *sys, const char *dev);

/* ---- trigger lines: libgpiod v1 (1.6, Debian 12), or v2 with BC_GPIOD_V2 ---- */
struct gpiod_chip;
struct gpiod_line;
struct gpiod_line_event;
struct gpiod_line_request_config;
typedef struct cm4_gpiod_api {
    struct gpiod_chip *(*chip_open_by_name)(const char *name);
    void (*chip_close)(struct gpiod_chip *c);
    struct gpiod_line *(*chip_get_line)(struct gpiod_chip *c, unsigned int offset);
    /* gpiod_line_request: the edge or output request with its flags (bias, active-low) */
    int (*request)(struct gpiod_line *l, const struct gpiod_line_request_config *cfg, int default_val);
    int (*event_wait)(struct gpiod_line *l, const struct timespec *timeout);
    int (*event_read)(struct gpiod_line *l, struct gpiod_line_event *ev);
    int (*set_value)(struct gpiod_line *l, int value);
} cm4_gpiod_api;
#ifndef BC_GPIOD_V2
extern const cm4_gpiod_api cm4_gpiod_real;
#define CM4_GPIOD_REAL (&cm4_gpiod_real)
#else
#define CM4_GPIOD_REAL NULL /* v2 calls libgpiod directly; the fakes are v1's */
#endif
/* The trigger lines' electrics (docs/workflows.md, the CM4 board). An open-collector stage output needs a
 * pull-up and its falling edge; the Pi Global Shutter camera's trigger input is active-low. */
enum { CM4_EDGE_RISING = 0, CM4_EDGE_FALLING = 1, CM4_EDGE_BOTH = 2 };
enum { CM4_BIAS_AS_IS = 0, CM4_BIAS_PULL_UP = 1, CM4_BIAS_PULL_DOWN = 2 };
typedef struct cm4_gpio_cfg {
    int edge;              /* CM4_EDGE_*: the input edge that is a trigger */
    int bias;              /* CM4_BIAS_*: the input's bias (as-is leaves the line as the board has it) */
    int strobe_active_low; /* 1: the strobe idles high and pulses low */
    /* The hardware-PWM strobe (pwm_hz > 0): the camera is clocked by a PWM channel (sysfs, pwm_root/
     * pwmchipC/pwmN) at pwm_hz with pulses of pwm_width_us, exact in hardware, instead of one pulse per
     * software trigger; triggers take their frames by time (docs/timing.md). */
    const char *pwm_root; /* NULL: /sys/class/pwm */
    unsigned pwm_chip, pwm_channel;
    uint32_t pwm_hz, pwm_width_us;
} cm4_gpio_cfg;
struct gpiod_line_request;
struct gpiod_edge_event_buffer;
typedef struct cm4_gpio {
    const cm4_gpiod_api *api; /* v1 (the tests' fakes); unused on v2 */
    struct gpiod_chip *chip;
    struct gpiod_line *in, *out;                 /* v1 */
    struct gpiod_line_request *req_in, *req_out; /* v2 */
    struct gpiod_edge_event_buffer *events;      /* v2 */
    unsigned out_line;                           /* v2 */
    unsigned long last_seqno;                    /* v2: the previous edge's line sequence number */
    int edge;
    int last_type;          /* v1: the kernel's previous event type (0: none yet) */
    uint32_t lost;          /* edges the kernel dropped (cm4_trigger_ops.lost) */
    uint64_t last_width_ns; /* the latest strobe pulse as timed on CLOCK_MONOTONIC */
    char pwm[160];          /* the PWM channel's sysfs directory ("" : the GPIO strobe) */
    char err[320];          /* why cm4_gpio_open failed */
} cm4_gpio;
extern const bc_trigger_ops cm4_trigger_ops;
/* cfg NULL: rising edges, the bias as-is, an active-high GPIO strobe. The input is requested for both
 * edges whatever the trigger edge: libgpiod v1 has no sequence numbers, and a break in the rising/
 * falling alternation is how a full kernel queue (16 events) shows; lost() counts those breaks. */
int cm4_gpio_open(cm4_gpio *g, const cm4_gpiod_api *api, const char *chip, unsigned in_line,
                  unsigned out_line, const cm4_gpio_cfg *cfg);
void cm4_gpio_close(cm4_gpio *g);

/* ---- FunctionFS link ---- */
/* f_fs endpoint I/O blocks until the host moves the data (O_NONBLOCK does not stop an enabled
 * endpoint's write from sleeping) and close() wakes no blocked thread. So each endpoint has its own
 * thread and the frame loop never touches one: ep1 (OUT) bytes go to a pipe that read() polls with
 * its timeout; write() queues whole frames for the ep2 (IN) thread, or drops them when the queue is
 * full (the host stopped reading), so the loop keeps measuring; ep0 events are handled by a third
 * thread (ENABLE/DISABLE start a fresh session, SETUP requests are stalled). cm4_ffs_close() stops
 * the threads with a signal (SIGUSR1, handled as a no-op without SA_RESTART) that breaks their
 * blocking calls. */
#define CM4_FFS_TXQ 16384u /* bytes queued for the host */
typedef struct cm4_ffs {
    const cm4_sys *sys;
    int ep0, ep_out, ep_in; /* ep_out: host -> board (we read); ep_in: board -> host */
    int pipe_rd, pipe_wr;   /* the reader thread's bytes, pollable with a timeout */
    pthread_t reader, writer, control;
    int running;        /* bit 0 reader, 1 writer, 2 control started */
    int stop;           /* __atomic: the threads end */
    int done;           /* __atomic: bit per thread that has ended */
    int lost;           /* __atomic: the host went away or a new session began */
    pthread_mutex_t mx; /* guards the queue */
    pthread_cond_t cv;
    uint8_t txq[CM4_FFS_TXQ];
    uint32_t tx_head, tx_len;
    uint32_t tx_gen;     /* +1 each time the queue is dropped (a new session) */
    uint32_t tx_dropped; /* frames dropped because the queue was full */
    uint32_t setups_stalled, sessions;
} cm4_ffs;
extern const bc_link_ops cm4_ffs_ops;
/* Writes the descriptors and strings to dir/ep0, opens ep1 and ep2, starts the threads. */
int cm4_ffs_open(cm4_ffs *f, const cm4_sys *sys, const char *dir);
/* Stops the threads (within about 100 ms even while the host reads nothing) and closes. */
void cm4_ffs_close(cm4_ffs *f);
/* The descriptor blob written to ep0 (exposed for the tests). */
size_t cm4_ffs_descriptors(uint8_t *out, size_t cap);

/* ---- MTD / eMMC flash ---- */
#define CM4_MTD_MAX_BLOCKS 64u /* erase blocks a NAND partition may have (the good ones are mapped) */
typedef struct cm4_mtd {
    const cm4_sys *sys;
    int fd;
    int dfd;  /* eMMC: the same partition opened O_DIRECT for read-back (-1: not possible there) */
    int emmc; /* 1: a block partition (erase = write 0xFF) */
    uint32_t base;
    int nand;                          /* 1: NAND, offsets mapped onto the good blocks */
    uint32_t erase;                    /* bytes per erase block */
    uint32_t size, prog;               /* the region's bytes and its program unit (the bc_flash's) */
    uint32_t good[CM4_MTD_MAX_BLOCKS]; /* NAND: physical erase block of each region block */
    uint32_t ngood, nbad;
    uint8_t bounce[4096] __attribute__((aligned(4096))); /* O_DIRECT reads */
} cm4_mtd;
extern const bc_flash_ops cm4_mtd_ops;
/* Opens the device; fills geometry (MEMGETINFO for MTD; 512 B units for eMMC). On NAND the region is
 * the partition's good erase blocks in order (MEMGETBADBLOCK), so the slots skip bad ones; on eMMC
 * reads go through O_DIRECT, so a read-back checks the card and not the page cache. */
int cm4_mtd_open(cm4_mtd *m, const cm4_sys *sys, const char *dev, int emmc, uint32_t emmc_size,
                 bc_flash *out);
void cm4_mtd_close(cm4_mtd *m);
/* BC_OK when the two parameter slots fit the region's erase geometry; else BC_ERR_BOUNDS with a
 * message for the user in msg (what the region has, what the slots need). */
int cm4_flash_layout(const bc_flash *f, const char *dev, char *msg, size_t cap);

#endif
