/*
 * Scene files of the sim board and the renderer (docs/formats.md, "Scene
 * files"). One parser (cJSON) serves the sim firmware (`ballcal-fw --scene`)
 * and the host tool (`ballcal sphere render`, `ballcal board session`).
 *
 * A scene is a render scene (camera, spheres in the camera frame, render
 * settings) and, optionally, a precision stage: spheres given on the stage
 * carriage, the stage-to-camera pose (Xc = R Xs + T, R from a Rodrigues
 * vector) and a list of stage positions. Frame k of the sim sensor shows
 * the carriage at position k mod npos.
 */
#ifndef BALLCAL_SIM_SCENE_H
#define BALLCAL_SIM_SCENE_H

#include <stddef.h>

#include "bc_render.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_MAX_POSITIONS 256
#define SIM_SCENE_MAX_BYTES (1u << 20) /* a scene file larger than 1 MiB is refused */

typedef struct sim_scene {
    bcr_scene base;    /* camera and render settings; spheres in the camera frame when !staged */
    int staged;        /* 1: spheres are on the stage carriage (stage.* present) */
    double R[9], T[3]; /* stage -> camera */
    int npos;
    double pos[SIM_MAX_POSITIONS][3]; /* carriage offsets, mm, stage frame */
    double rate_hz;                   /* stage trigger rate; 0 = software triggers only */
} sim_scene;

/* Parses n bytes of JSON. Returns 0, or -1 with a message in err naming the
 * field and what is wrong. Reads nothing beyond n. */
int sim_scene_parse(const char *text, size_t n, sim_scene *out, char *err, size_t errcap);
/* Reads and parses a file; the message names the file. */
int sim_scene_load(const char *path, sim_scene *out, char *err, size_t errcap);
/* The built-in scene of the sim board (12 spheres on a stage plate, 32 positions). */
void sim_scene_default(sim_scene *s);
/* The render scene (camera frame) of frame k. */
void sim_scene_at(const sim_scene *s, int k, bcr_scene *out);
/* Rodrigues vector -> rotation matrix (row-major). */
void sim_rodrigues(const double r[3], double R[9]);

#ifdef __cplusplus
}
#endif
#endif
