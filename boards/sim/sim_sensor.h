/*
 * The sim board's sensor: a camera looking at the simulated precision stage
 * (sim_scene). Frame k shows the carriage at stage position k mod npos,
 * rendered by bc_render.c with fresh noise each frame. The noise-free image
 * of each position is cached (the exact renderer costs ~150 ms a frame; the
 * noise and quantisation ~10 ms), so the sensor keeps a real frame rate.
 *
 * Faults for the tests (sim_sensor_fault): a dequeue timeout, a blank or
 * saturated frame, a frame of half the height, of the wrong pixel format or
 * with a buffer smaller than the format claims.
 */
#ifndef BALLCAL_SIM_SENSOR_H
#define BALLCAL_SIM_SENSOR_H

#include <stdint.h>

#include "hal.h"
#include "sim_scene.h"

#ifdef __cplusplus
extern "C" {
#endif

enum sim_sensor_fault {
    SIM_FAULT_NONE,
    SIM_FAULT_TIMEOUT,   /* dequeue returns BC_ERR_TIMEOUT      */
    SIM_FAULT_BLANK,     /* every pixel at the background level */
    SIM_FAULT_SATURATED, /* every pixel at full scale           */
    SIM_FAULT_HALF,      /* the frame has half the height       */
    SIM_FAULT_FORMAT,    /* the driver reports another bit depth */
    SIM_FAULT_SHORT_BUF, /* bytesused smaller than the format   */
    SIM_FAULT_SEQ_SKIP   /* the sensor skips a frame number     */
};

#define SIM_GAUSS_BITS 16u

typedef struct sim_sensor {
    const sim_scene *scene;
    uint32_t width, height;
    uint8_t bits;
    int open, started, busy;
    uint32_t frame;     /* frames since start (stage position index) */
    uint32_t seq;       /* sensor frame number (driver sequence) */
    uint64_t noise_ctr; /* never reset: every frame gets new noise */
    uint16_t *px;
    uint8_t *buf;
    double *work;
    float **cache; /* per stage position, noise-free; NULL until rendered */
    int ncache;
    int fault, fault_count; /* inject `fault` for the next fault_count dequeues */
    bcr_scene cur;          /* the scene of the frame in flight (ground truth) */
    uint32_t renders;       /* clean renders done (cache misses) */
    float *gtab;            /* SIM_GAUSS_BITS-bit table of unit Gaussian samples */
} sim_sensor;

extern const bc_sensor_ops sim_sensor_ops;
static inline bc_sensor sim_sensor_dev(sim_sensor *s)
{
    bc_sensor d = {&sim_sensor_ops, s};
    return d;
}

void sim_sensor_init(sim_sensor *s, const sim_scene *scene);
/* Renders every stage position ahead (so a free-running trigger keeps up). */
int sim_sensor_prewarm(sim_sensor *s);
void sim_sensor_fault(sim_sensor *s, int fault, int count);
void sim_sensor_free(sim_sensor *s);

#ifdef __cplusplus
}
#endif

#endif
