/*
 * Ground-truth frame renderer (double precision, hosted C99).
 *
 * Used by the tests, the host tool (`ballcal sphere render`) and the sim
 * board's sensor. Spheres are rendered from the exact tangent cone: a
 * sample point is inside a sphere's image when its (undistorted) ray lies
 * within the half-angle alpha of the centre direction. Edge pixels are
 * supersampled, then the frame is blurred (Gaussian), noise is added
 * (Gaussian, seeded) and it is quantised to 8..16 bits.
 */
#ifndef BALLCAL_BC_RENDER_H
#define BALLCAL_BC_RENDER_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BCR_MAX_SPHERES 64
#define BCR_MAX_OCCLUDERS 8

typedef struct bcr_camera {
    int width, height;
    double fx, fy, cx, cy;
    double dist[5]; /* k1 k2 p1 p2 k3 */
} bcr_camera;

typedef struct bcr_sphere {
    double c[3]; /* camera frame, mm */
    double r;    /* mm */
} bcr_sphere;

typedef struct bcr_rect {
    double x0, y0, x1, y1; /* image pixels (pixel-centre coordinates), drawn over the spheres */
    double level;          /* DN */
} bcr_rect;

typedef struct bcr_scene {
    bcr_camera cam;
    int nspheres;
    bcr_sphere s[BCR_MAX_SPHERES];
    int nocc;
    bcr_rect occ[BCR_MAX_OCCLUDERS];
    double bg, fg; /* DN at the output bit depth */
    double shade;  /* DN change across one sphere radius (left to right) */
    double lamp;   /* a Lambert lamp's DN on each sphere: + lamp max(0, l . n), n the surface normal seen at
                      the pixel (in the image plane: x right, y down, z towards the camera) */
    double lamp_dir[3]; /* l, unit */
    double noise;  /* Gaussian sigma, DN */
    double blur;   /* Gaussian sigma, px (0 = none) */
    int bits;      /* 8..16 */
    int ss;        /* supersampling per axis at edge pixels (default 16) */
    uint64_t seed;
} bcr_scene;

void bcr_scene_default(bcr_scene *s);

/* Renders into out[width * height] (row-major, no padding). `work` must hold
 * 2 * width * height doubles. Returns 0, or -1 on invalid input. */
int bcr_render(const bcr_scene *s, uint16_t *out, double *work);

/* The two halves of bcr_render: the noise-free, blurred image (in work[0 ..
 * width * height), as DN), then noise (seeded) and quantisation into out. */
int bcr_render_clean(const bcr_scene *s, double *work);
void bcr_quantise(const bcr_scene *s, const double *img, uint16_t *out, uint64_t seed);
void bcr_quantise_f(const bcr_scene *s, const float *img, uint16_t *out, uint64_t seed);
/* The fast form for the sim sensor's frame rate: Gaussian noise drawn from a
 * table of 2^tab_bits (<= 16) samples (bcr_gauss_table) by a random index per
 * pixel; ~10x faster than drawing a fresh Box-Muller sample per pixel. */
void bcr_gauss_table(float *t, uint32_t n, uint64_t seed);
void bcr_quantise_table(const bcr_scene *s, const float *img, uint16_t *out, uint64_t seed, const float *tab,
                        uint32_t tab_bits);

/* Ideal image of sphere i's centre: distorted (u, v) and undistorted (uu, vu). */
void bcr_truth(const bcr_scene *s, int i, double *u, double *v, double *uu, double *vu);

/* Lens model helpers (OpenCV convention, normalised coordinates). */
void bcr_distort(const bcr_camera *c, double x, double y, double *xd, double *yd);
void bcr_undistort(const bcr_camera *c, double xd, double yd, double *x, double *y);

#ifdef __cplusplus
}
#endif
#endif
