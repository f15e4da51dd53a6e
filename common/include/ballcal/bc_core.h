/*
 * ballcal core: find spheres in a grey frame, extract their outlines to
 * subpixel precision, fit ellipses and report the image of each sphere centre.
 *
 * Freestanding C99: integer arithmetic only, no heap, no mutable static state.
 * The caller owns a bc_workspace (about 0.73 MB with the default bounds) and
 * passes it to every call; nothing is retained between calls.
 *
 * Coordinates are pixel-centre coordinates: the centre of the top-left pixel
 * is (0, 0). Q formats are those of bc_q.h.
 */
#ifndef BALLCAL_BC_CORE_H
#define BALLCAL_BC_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "ballcal/bc_error.h"
#include "ballcal/bc_q.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- compile-time bounds (documented in docs/core.md) ------------------- */
#ifndef BC_MAX_WIDTH
#define BC_MAX_WIDTH 8192u /* frame width, pixels                  */
#endif
#ifndef BC_MAX_HEIGHT
#define BC_MAX_HEIGHT 8192u /* frame height, pixels                 */
#endif
#ifndef BC_MAX_SPHERES
#define BC_MAX_SPHERES 64u /* spheres reported per frame           */
#endif
#ifndef BC_MAX_EDGE_POINTS
#define BC_MAX_EDGE_POINTS 1024u /* outline points (rays) per sphere     */
#endif
#ifndef BC_MAX_LABELS
#define BC_MAX_LABELS 8192u /* provisional blob labels per frame    */
#endif
#ifndef BC_MAX_RUNS_PER_ROW
#define BC_MAX_RUNS_PER_ROW 2048u /* foreground runs per scanned row      */
#endif
#ifndef BC_MAX_DISC_TRIES
/* blobs per frame measured again from their inscribed disc (bc_disc_seed: a
 * 130 x 130 grid, 8 sweep pairs): as many as the spheres a frame reports, so
 * that a frame of spheres on stems (each blob a disc and a rod) has them all
 * measured (at 16, seed 733623 of the randomized bench lost 6 of 16) */
#define BC_MAX_DISC_TRIES BC_MAX_SPHERES
#endif
#define BC_MAX_RADIUS_PX 1000u /* largest sphere image radius          */
#define BC_MIN_RADIUS_PX 4u    /* smallest sphere image radius         */
#define BC_HOLE_MIN_R 16u      /* objects searched for holes: r_eq px  */
#define BC_HOLE_GAP 9u         /* holes nearer their object's box: merged */
#define BC_MAX_PROFILE 512u    /* size of the edge-window scratch      */
#define BC_EDGE_WIN 15         /* pixels of the 1D edge window (+-7 px) */
#define BC_ROW_STEP 2u         /* detection scans every 2nd row        */
#define BC_HIST_STEP 8u        /* threshold histogram: every 8th px/row */
#define BC_DT_SIDE 130u        /* distance-transform grid side (cells) */
#define BC_NOISE_K 6u          /* detection: K sigma of the frame's noise beyond the local background */
#define BC_NOISE_FLOOR 2u      /* ... and at least 2 DN at 8-bit scale (noise-free frames) */
#define BC_NEAR_PX 3u           /* spheres whose outlines come this close are merged (bc_detect_spheres) */
#define BC_TILES 8u             /* local thresholds: BC_TILES x BC_TILES tiles over the ROI */
#define BC_FIT_PASSES 3u       /* ellipse fits: fit, reject, refit, reject, refit */
#define BC_FIT_PASSES_DISC 5u  /* the same for a disc with something attached (bc_disc_seed) */

/* ---- frames -------------------------------------------------------------- */
typedef struct bc_frame {
    const void *data; /* first pixel; 8-bit: uint8_t, 16-bit: uint16_t (host order) */
    uint32_t width;   /* pixels, 8..BC_MAX_WIDTH                          */
    uint32_t height;  /* pixels, 8..BC_MAX_HEIGHT                         */
    uint32_t stride;  /* bytes between rows, >= width * bytes per pixel   */
    uint8_t bits;     /* significant bits: 8 (8-bit storage) or 9..16 (16-bit storage) */
} bc_frame;

/* Validates a frame view against the bounds. */
int bc_frame_check(const bc_frame *f);

/* ---- parameters ------------------------------------------------------------ */
enum bc_polarity { BC_POL_AUTO = 0, BC_POL_BRIGHT = 1, BC_POL_DARK = 2 };
#define BC_POL_OTHER(p) (3 - (p)) /* bright <-> dark */
#define BC_POL_DIM 4u             /* with a blob's polarity: found on the dim thresholds (tile_thr3) */
#define BC_POL_HOLE 8u            /* ... found inside an object of the other polarity, on its own threshold (thr) */
#define BC_POL_OF(p) ((p) & 3)    /* the polarity without BC_POL_DIM or BC_POL_HOLE */
#define BC_THR_NONE 0xFFFFFFFFu   /* a tile threshold no value passes (bc_workspace.tile_thr2) */
enum bc_correction { BC_CORR_NONE = 0, BC_CORR_POLY = 1, BC_CORR_EXACT = 2 };

typedef struct bc_detect_cfg {
    uint8_t polarity;       /* enum bc_polarity                          */
    uint16_t threshold;     /* 0 = automatic (Otsu); else DN at frame bits */
    uint16_t min_contrast;  /* DN at 8-bit scale; spheres below: low_contrast; 0 = K sigma of the noise */
    uint16_t min_radius_px; /* >= BC_MIN_RADIUS_PX                        */
    uint16_t max_radius_px; /* <= BC_MAX_RADIUS_PX                        */
    uint16_t roi[4];        /* x0, y0, x1, y1 (exclusive); all 0 = full frame */
} bc_detect_cfg;

typedef struct bc_camera {
    bc_q16_t fx, fy, cx, cy; /* pixels, Q16; fx, fy in [16, 32767]        */
    bc_q28_t dist[5];        /* k1 k2 p1 p2 k3 (OpenCV order), Q28, |k| < 8 */
} bc_camera;

typedef struct bc_poly {
    bc_q16_t u0, v0; /* principal point of eq. 12, pixels Q16     */
    /* Eq. 12 coefficients for offsets expressed in units of 1024 px:
     * a[0..5] multiply du^2, |du dv|, dv^2, |du|, |dv|, 1 (du = |u_d-u0|/1024)
     * and give pixels, Q16. b[] likewise for v. See docs/formats.md. */
    bc_q16_t a[6], b[6];
} bc_poly;

typedef struct bc_params {
    bc_detect_cfg det;
    uint8_t correction; /* enum bc_correction                        */
    uint8_t has_camera; /* cam valid                                 */
    uint8_t has_poly;   /* poly valid                                */
    bc_camera cam;
    bc_poly poly;
    bc_q16_t radius_mm; /* sphere radius, mm Q16; 0 = unknown        */
} bc_params;

/* Fills defaults: auto polarity and threshold, min contrast automatic (0: K sigma of the noise),
 * radii 4..1000 px. */
void bc_params_default(bc_params *p);
/* Checks every field against its documented range. */
int bc_params_check(const bc_params *p);

/* ---- results -------------------------------------------------------------- */
enum bc_sphere_flag {
    BC_FLAG_TRUNCATED = 1u << 0,      /* blob touches the frame or ROI border  */
    BC_FLAG_MERGED = 1u << 1,         /* shape is not one ellipse (touching spheres) */
    BC_FLAG_LOW_CONTRAST = 1u << 2,   /* edge contrast below min_contrast      */
    BC_FLAG_PARTIAL_ARC = 1u << 3,    /* outline coverage below 300 degrees    */
    BC_FLAG_POOR_FIT = 1u << 4,       /* outline residual RMS above 0.25 px    */
    BC_FLAG_FEW_POINTS = 1u << 5,     /* fewer than 16 accepted outline points */
    BC_FLAG_SATURATED = 1u << 6,      /* sphere interior clipped at full scale */
    BC_FLAG_NO_CENTER = 1u << 7,      /* fit refused (degenerate); centre invalid */
    BC_FLAG_OCCLUDED = 1u << 8,       /* blob is a disc plus something attached (a stem, a rod):
                                         the centre is fitted on the disc's own arc (arc_deg) */
    BC_FLAG_SHADED = 1u << 9,         /* edge contrast varies around the outline beyond its noise
                                         (a lamp's shading): the outline may be pulled (shift_px) */
    BC_FLAG_MODEL_MISMATCH = 1u << 10, /* outline residual above what noise and blur explain */
    BC_FLAG_IMPRECISE = 1u << 11       /* the centre's 1 sigma (center_sigma, u or v) exceeds
                                          BC_TRUST_SIGMA_Q16: its 4 sigma passes the core's 0.02 px */
};
#define BC_FLAG_COUNT 12
/* The core's promise: a trusted centre is within 0.02 px of the sphere's image.
 * A centre whose 1 sigma in u or v exceeds a quarter of that (Q16 px) is
 * flagged imprecise: noise alone would put 1 in 3,000 of them beyond it (at a
 * third, 1 in 90: a review's 692 random frames found 3 of 380 trusted centres
 * 0.0206-0.0216 px off at a 1 sigma of 0.0053-0.0064 px). */
#define BC_TRUST_SIGMA_Q16 328 /* 0.005 px */
/* Flags that describe a measurement without voiding it: an occluded sphere's
 * centre comes from its own arc. Every other flag means "do not trust". */
#define BC_FLAGS_INFO ((uint32_t)BC_FLAG_OCCLUDED)
/* Flags that leave a centre measured, with its 1 sigma stated (center_sigma):
 * the informational ones, and imprecise (trusted to its 1 sigma, not to the
 * core's 0.02 px). What a consumer that weights by the 1 sigma may take. */
#define BC_FLAGS_MEASURED (BC_FLAGS_INFO | (uint32_t)BC_FLAG_IMPRECISE)
/* Flags of a blob's outline fit that send the blob to be measured again from
 * its largest inscribed disc (bc_disc_seed): a fit that failed, or that saw
 * less than a whole clean outline, or a blob at the frame's border (which may
 * be a whole sphere whose stem or rod runs off the frame: the disc's rays say
 * whether the sphere itself is cut). */
#define BC_FLAGS_TRY_DISC                                                                                    \
    ((uint32_t)BC_FLAG_NO_CENTER | (uint32_t)BC_FLAG_POOR_FIT | (uint32_t)BC_FLAG_PARTIAL_ARC |              \
     (uint32_t)BC_FLAG_FEW_POINTS | (uint32_t)BC_FLAG_TRUNCATED)

typedef struct bc_ellipse {
    bc_q16_t cx, cy;   /* centre, pixels Q16                        */
    bc_q16_t a, b;     /* semi-axes a >= b, pixels Q16              */
    int32_t angle_deg; /* major-axis angle from +x towards +y, Q16 degrees, (-90, 90] */
} bc_ellipse;

typedef struct bc_sphere {
    bc_q16_t u, v;            /* best estimate of the centre's image, input pixels */
    bc_q16_t u_und, v_und;    /* same, undistorted pixels (= u, v without a camera) */
    bc_ellipse ellipse;       /* ellipse fitted to the outline, input pixels */
    bc_q16_t fit_rms_px;      /* RMS outline residual, Q16 px              */
    bc_q16_t center_mm[3];    /* camera-frame centre, mm Q16 (has_3d)      */
    uint16_t edge_points;     /* accepted outline points                   */
    uint16_t rays;            /* rays cast                                 */
    uint16_t arc_deg;         /* angular coverage of accepted points, deg  */
    uint16_t contrast;        /* median edge contrast, DN at 8-bit scale   */
    uint32_t area_px;         /* blob area estimate, pixels                */
    bc_q16_t shade[2];        /* first harmonic (cos, sin of the ray angle) of
                                 slope / contrast around the outline, Q16     */
    bc_q16_t shade_noise;     /* 1 sigma of each harmonic term from its scatter, Q16 */
    bc_q16_t shade_mean;      /* mean of (slope - fall) / contrast over the outline, Q16: the interior's
                                 rise all round beyond the blur's symmetric share (limb darkening under
                                 near-coaxial light) */
    bc_q16_t level_shift[2];  /* first harmonic (cos, sin) of the edge's 80 %-20 % width around the
                                 outline, Q16 px: the centre of the outline at 80 % of the contrast
                                 minus the one at 20 %; concentric for a blurred step with flat
                                 plateaus, not where a lamp shades one side */
    bc_q16_t level_noise;     /* 1 sigma of each level_shift term from its scatter, Q16 px */
    bc_q16_t fit_pred_px;     /* outline RMS the pixel noise and edge slope predict, Q16 px */
    bc_q16_t center_sigma[2]; /* 1 sigma of u and v from the outline fit, Q16 px; INT32_MAX: unknown */
    int32_t center_rho;       /* correlation of u and v, Q30 (|rho| <= 2^30) */
    uint8_t has_3d;
    uint8_t correction; /* correction actually applied               */
    uint8_t polarity;   /* the sphere's own: enum bc_polarity (a frame can hold both, bc_find_blobs) */
    uint32_t flags;     /* enum bc_sphere_flag; 0 = trusted          */
} bc_sphere;

typedef struct bc_result {
    uint32_t count;          /* spheres in s[]                            */
    uint32_t blobs;          /* blobs seen before filtering               */
    uint32_t dropped;        /* blobs that passed filters but did not fit in s[] */
    uint32_t too_small;      /* blobs below min_radius_px (noise, specks)     */
    uint32_t too_large;      /* blobs above max_radius_px                     */
    uint8_t flat;            /* no contrast in the frame (below min_contrast): nothing searched */
    uint16_t threshold;      /* threshold used, DN at frame bits (the global one) */
    uint8_t local_threshold; /* per-tile thresholds were used (uneven background) */
    uint8_t polarity;        /* the frame's polarity (its background's opposite); a sphere's own is s[].polarity */
    uint8_t other_polarity;  /* the other polarity was searched too (objects of it stand out somewhere) */
    uint8_t label_overflow;  /* label table filled: frame too busy        */
    uint16_t noise;          /* the frame's pixel noise, 1 sigma, DN at 8-bit scale Q8 (bc_find_blobs) */
    bc_sphere s[BC_MAX_SPHERES];
} bc_result;

/* ---- workspace ------------------------------------------------------------ */
typedef struct bc_run {
    uint16_t x0, x1;
    uint32_t label;
} bc_run;

typedef struct bc_blob {
    int64_t sx, sy, sxx, sxy, syy; /* moment sums of (x - ox), (y - oy), px  */
    uint32_t area;                 /* sampled pixel count (rows BC_ROW_STEP apart) */
    uint16_t ox, oy;               /* origin of the moment sums              */
    uint16_t x0, y0, x1, y1;       /* bounding box, inclusive                */
    uint8_t border;
} bc_blob;

typedef struct bc_edge_pt {
    bc_q16_t x, y;    /* subpixel edge, input pixels Q16           */
    int32_t grad;     /* peak smoothed gradient, DN Q8 per 2 px    */
    int32_t contrast; /* inner - outer level, DN Q8                */
    int32_t slope;    /* interior rise: level 5-6 px in minus 2-3 px in
                         (towards the inside's polarity), DN Q8        */
    int32_t fall;     /* exterior fall: level 2-3 px out minus 5-6 px out
                         (same sign convention), DN Q8: the blur's own
                         share of the rise, which a flat disc's edge has
                         on both sides                                 */
    int32_t lv_in;    /* distance along the sampled line from the
                         crossing to that of 80 % of the contrast
                         (inwards), Q16 px; 0: not crossed in the window */
    int32_t lv_out;   /* the same out to the crossing of 20 %          */
    int32_t lout;     /* the outer plateau, DN Q8 (pixels 4-6 px out of
                         the window's middle)                          */
    int32_t ramp;     /* what a background gradient of 1 DN/px along
                         the line does to lv_in + lv_out, Q16 px: it
                         raises the outer plateau by its 5 px from the
                         crossing, 0.8 of which the 20 % level takes
                         and 0.2 the 80 %, over the edge's slope there
                         (0.7 of its peak)                             */
    int32_t dn;       /* |difference| of two adjacent outside pixels, DN:
                         a noise sample (median x 1.048 = sigma)       */
    uint16_t ray;     /* ray index                                 */
    uint8_t inlier;
    uint8_t sat;
    uint8_t weak; /* 1: left out of the fit as a weak edge whose outer
                     plateau is the sphere's own background (its
                     shading): seen, so it counts for the arc      */
} bc_edge_pt;

typedef struct bc_blob_info {
    bc_q16_t cx, cy;         /* centroid of the sampled blob, Q16 px      */
    uint32_t area;           /* pixel area estimate (sampled x BC_ROW_STEP) */
    uint16_t x0, y0, x1, y1; /* bounding box, inclusive                   */
    uint16_t r_eq;           /* sqrt(area / pi), px                       */
    uint16_t px, py;         /* one pixel of the blob (its first run's start) */
    uint16_t nrays;          /* rays to cast                              */
    uint8_t polarity;        /* the blob's: enum bc_polarity, | BC_POL_DIM when found on the dim thresholds,
                                | BC_POL_HOLE inside another object (a sphere in front of a panel)        */
    uint32_t thr;            /* BC_POL_HOLE: its own threshold, frame DN (foreground as its polarity's) */
    uint32_t flags;          /* BC_FLAG_TRUNCATED / BC_FLAG_MERGED from the shape */
    uint8_t near_edge;       /* a hole within BC_HOLE_GAP px of its container's box: its sphere is
                                merged whatever its outline (bc_measure_sphere)                    */
    uint8_t gone;            /* removed by bc_find_blobs: 1 a fragment, reflection or glint of another
                                blob; 2 a concentric hole not kept (what is inside it goes too)    */
    uint8_t container;       /* large and not one ellipse's blob (its area under 0.95 of the filled
                                ellipse of its second moments, or elongated): searched for holes   */
    uint8_t merged_by_area;  /* MERGED from the area against the second moments alone (a hole: the lit
                                centre of a dark sphere above the threshold; or a neighbour joined):
                                bc_measure_sphere clears it when the outline fits one ellipse cleanly */
} bc_blob_info;

/* The largest disc inscribed in a blob (bc_disc_seed). */
typedef struct bc_disc {
    bc_q16_t cx, cy;    /* seed inside the disc, Q16 px (a pixel centre)       */
    uint16_t r_px;      /* inscribed radius, px (to within one cell)          */
    uint16_t cell;      /* grid cell, px                                      */
    uint16_t second_q8; /* the largest other disc (a local maximum that stands
                           out from its path back to this one; a stem's ridge
                           does not) / this disc, Q8, 0 when none is half of
                           it: another disc as large as this one gives ~256  */
    uint8_t polarity;   /* the blob's (bc_blob_info.polarity)                 */
    uint32_t thr;       /* the blob's (bc_blob_info.thr)                      */
} bc_disc;

/* One ray of the outline search: n samples at o + j * d, j = 0..n-1. */
typedef struct bc_ray {
    bc_q16_t ox, oy; /* first sample, Q16 px                      */
    bc_q16_t dx, dy; /* 0.5 px along the ray, Q16 px              */
    uint16_t n;      /* coarse window o .. o + (n-1) d; its middle is the coarse crossing */
    uint16_t index;  /* ray number                                */
} bc_ray;

typedef struct bc_workspace {
    /* outputs of bc_find_blobs */
    uint32_t nfound, nblobs, ndropped;
    uint32_t nsmall, nlarge; /* blobs below min_radius_px / above max_radius_px */
    uint32_t disc_tries;     /* disc measurements this frame (bc_measure_sphere) */
    uint8_t flat;            /* the frame's two grey classes are closer than min_contrast: no blobs */
    /* trace (overlays): with trace set by the caller, bc_measure_sphere leaves
     * the outline its result was fitted on in pts[0 .. trace_n), inlier = 1
     * for the points used; without it trace_n is that count only while no
     * rejected disc attempt reused pts. bc_detect_spheres measures every
     * sphere, so a trace is read per sphere from bc_measure_sphere. */
    uint8_t trace;
    uint32_t trace_n;
    uint32_t threshold; /* fg: v > threshold (bright) or v <= threshold (dark) */
    uint8_t polarity, label_overflow;
    /* the frame's pixel noise, 1 sigma, DN at 8-bit scale Q8, from the
     * differences of horizontal neighbours (bc_find_blobs) */
    uint32_t noise_q8;
    /* local thresholds (an uneven background): per tile, at frame bits; equal
     * to `threshold` everywhere unless `local` */
    uint8_t local;
    uint32_t tile_x0, tile_y0, tile_w, tile_h;
    uint32_t tile_thr[BC_TILES * BC_TILES];
    /* the other polarity (objects opposite to the frame's: dark spheres in
     * front of a bright panel, steel beside ceramic, clutter): searched when
     * `other` (auto polarity and threshold, and some sparse sample stands
     * K sigma beyond its tile's median on that side), each tile's threshold
     * here, at frame bits */
    uint8_t other;
    uint32_t tile_thr2[BC_TILES * BC_TILES];
    /* dim objects of the frame's polarity (the frame's threshold lies a
     * quarter of the way to its bright class: a sphere a tenth as bright as
     * the brightest object, or beside a bright panel, is below it): searched
     * when `dim` (two classes, automatic threshold, and a plateau of sparse
     * samples between these thresholds and the frame's), each tile's here */
    uint8_t dim;
    uint32_t tile_thr3[BC_TILES * BC_TILES];
    bc_blob_info found[BC_MAX_SPHERES];
    /* scratch */
    uint32_t parent[BC_MAX_LABELS];
    bc_blob blob[BC_MAX_LABELS];
    bc_run runs[2][BC_MAX_RUNS_PER_ROW];
    uint32_t hist[256];
    uint16_t tile_hist[BC_TILES * BC_TILES][256]; /* sparse samples per tile (< 2^16 each) */
    uint32_t dhist[2][256]; /* |neighbour differences| of the samples: frame DN, 8-bit scale */
    bc_edge_pt pts[BC_MAX_EDGE_POINTS];
    int32_t resid[BC_MAX_EDGE_POINTS];   /* squared residuals, px^2 Q16        */
    int32_t profile[BC_MAX_PROFILE];     /* edge-window pixels (DN)            */
    int32_t scratch[BC_MAX_EDGE_POINTS]; /* sorting / medians                  */
    int64_t cone_x[BC_MAX_EDGE_POINTS];  /* normalised outline, Q30            */
    int64_t cone_n[BC_MAX_EDGE_POINTS];  /* |(x, y, 1)| of each ray, Q30       */
    int32_t dir_c[BC_MAX_EDGE_POINTS];   /* ray directions, Q30 (bc_ray_dirs)  */
    int32_t dir_s[BC_MAX_EDGE_POINTS];
    int64_t cone_y[BC_MAX_EDGE_POINTS];
    uint16_t dt[BC_DT_SIDE * BC_DT_SIDE]; /* distance transform (bc_disc_seed)  */
} bc_workspace;

/* Runs the full per-frame job: threshold, components, outline, fit, correct.
 * Returns BC_OK with out->count spheres (flagged ones included), or a
 * negative bc_err for an invalid frame or parameters. */
int bc_detect_spheres(const bc_frame *f, const bc_params *p, bc_workspace *ws, bc_result *out);

/* ---- building blocks (exposed for tests and the host reference) ----------- */

/* Stage 1: threshold and connected components; fills ws->found[]. */
int bc_find_blobs(const bc_frame *f, const bc_params *p, bc_workspace *ws);
/* Ray k of blob b: coarse search for the outline, then the fine window.
 * BC_ERR_NOT_FOUND when the ray leaves the frame or finds no outline. */
int bc_ray_setup(const bc_frame *f, const bc_workspace *ws, const bc_blob_info *b, uint32_t k, bc_ray *r);
/* The largest inscribed disc of blob b: a chamfer distance transform on a
 * grid of at most BC_DT_SIDE cells a side over the blob's box. For blobs
 * that are not one disc (a sphere on a stem). */
int bc_disc_seed(const bc_frame *f, bc_workspace *ws, const bc_blob_info *b, bc_disc *d);
/* Ray k of n from the disc's seed outwards to the first background pixel,
 * then the fine window as bc_ray_setup. BC_ERR_NOT_FOUND when the ray runs
 * on past 2 r (along a stem), BC_ERR_BOUNDS when it leaves the frame. */
int bc_ray_setup_out(const bc_frame *f, const bc_workspace *ws, const bc_disc *d, uint32_t k, uint32_t nrays,
                     bc_ray *r);
/* Unit directions of the n rays (angle 2 pi k / n), Q30, by a rotation
 * recurrence from one CORDIC step: |error| < n * 2^-29. Writes ws->dir_c/s. */
void bc_ray_dirs(bc_workspace *ws, uint32_t n);
/* Measures the edge near the middle of ray r on the pixel row or column
 * closest to the ray (no 2D interpolation) and locates the 50% crossing to
 * subpixel precision. BC_ERR_NOT_FOUND when there is no edge in the window. */
int bc_ray_edge(const bc_frame *f, const bc_ray *r, int polarity, int32_t *profile, bc_edge_pt *e);
/* Stages 3-5 for one blob: outline, ellipse fit, correction. Sphere i of a
 * bc_detect_spheres result is bc_measure_sphere of ws->found[i], measured in
 * order from disc_tries = 0 (its one state across blobs). */
int bc_measure_sphere(const bc_frame *f, const bc_params *p, bc_workspace *ws, const bc_blob_info *b,
                      bc_sphere *s);
/* Whether blob b, merged for its area alone (merged_by_area), is one sphere after all, judged on s, its
 * outline's measurement: a clean, whole fit of an ellipse that holds the blob's area (a hole inside), the
 * hole not the background showing through (its centre's level an eighth of the contrast or more from the ground's). */
int bc_hollow_is_one(const bc_frame *f, const bc_blob_info *b, const bc_sphere *s);
/* Robust outlier rejection on squared residuals (px^2, Q16): marks
 * pts[i].inlier = 0 for |r| > max(3.5 * 1.4826 * MAD, 0.1 px). Returns the
 * inlier count. */
size_t bc_reject_outliers(bc_edge_pt *pts, const int32_t *resid2, size_t n, int32_t *scratch);
/* k-th smallest of v[0..n-1] (reorders v). */
int32_t bc_select_i32(int32_t *v, size_t n, size_t k);

/* The value of pixel (x, y) of a frame (8-bit storage, or 16-bit words in the host's byte order as
 * bc_frame states; x < width, y < height: the caller's bound). The one pixel fetch of the core. */
static inline uint32_t bc_frame_px(const bc_frame *f, uint32_t x, uint32_t y)
{
    const uint8_t *row = (const uint8_t *)f->data + (size_t)y * f->stride;
    uint16_t v;
    if (f->bits <= 8) return row[x];
    bc_memcpy(&v, row + (size_t)2u * x, 2);
    return v;
}

/* The mean of the 3 x 3 pixels about (x, y) (Q16 px, rounded), DN; -1 when
 * they are not all in the frame. Sums < 9 x 2^16. */
static inline int32_t bc_level3(const bc_frame *f, int64_t xq, int64_t yq)
{
    int64_t x = (xq + BC_Q16_ONE / 2) >> 16, y = (yq + BC_Q16_ONE / 2) >> 16;
    uint32_t sum = 0, i, j;
    if (x < 1 || y < 1 || x + 1 >= (int64_t)f->width || y + 1 >= (int64_t)f->height) return -1;
    for (j = 0; j < 3; j++)
        for (i = 0; i < 3; i++) sum += bc_frame_px(f, (uint32_t)x - 1u + i, (uint32_t)y - 1u + j);
    return (int32_t)(sum / 9u);
}

/* Foreground test of value v at pixel (x, y) for objects of polarity pol (a
 * blob's, bc_blob_info.polarity), with the threshold of its tile when the
 * frame uses local thresholds (bc_find_blobs); the other polarity's tiles
 * are always local. Nothing is foreground of a polarity not searched. */
static inline int bc_is_fg_pol(const bc_workspace *ws, uint32_t v, int32_t x, int32_t y, int pol)
{
    uint32_t t = ws->threshold;
    const int dim = ((uint32_t)pol & BC_POL_DIM) != 0;
    const int other = BC_POL_OF(pol) != BC_POL_AUTO && BC_POL_OF(pol) != ws->polarity; /* AUTO: the frame's */
    pol = BC_POL_OF(pol);
    if ((other && !ws->other) || (dim && !ws->dim)) return 0;
    if (ws->local || other || dim) {
        uint32_t tx = x <= (int32_t)ws->tile_x0 ? 0u : ((uint32_t)x - ws->tile_x0) / ws->tile_w;
        uint32_t ty = y <= (int32_t)ws->tile_y0 ? 0u : ((uint32_t)y - ws->tile_y0) / ws->tile_h;
        if (tx >= BC_TILES) tx = BC_TILES - 1u;
        if (ty >= BC_TILES) ty = BC_TILES - 1u;
        t = (dim ? ws->tile_thr3 : other ? ws->tile_thr2 : ws->tile_thr)[ty * BC_TILES + tx];
        if (t == BC_THR_NONE) return 0;
    }
    return (other ? pol : ws->polarity) == BC_POL_DARK ? v <= t : v > t;
}

/* Foreground of a blob of polarity pol and threshold thr (bc_blob_info): a hole's own threshold, else
 * bc_is_fg_pol. */
static inline int bc_is_fg_blob(const bc_workspace *ws, uint32_t v, int32_t x, int32_t y, int pol, uint32_t thr)
{
    if ((uint32_t)pol & BC_POL_HOLE) return BC_POL_OF(pol) == BC_POL_DARK ? v <= thr : v > thr;
    return bc_is_fg_pol(ws, v, x, y, pol);
}

/* Foreground of the frame's polarity (bc_is_fg_pol). */
static inline int bc_is_fg(const bc_workspace *ws, uint32_t v, int32_t x, int32_t y)
{
    return bc_is_fg_pol(ws, v, x, y, ws->polarity);
}

/* Foreground of either polarity searched: part of some object, not background. Not on the dim thresholds:
 * a sphere's own blur skirt stands above them a few px out (the host's band would lose its sectors). */
static inline int bc_is_object(const bc_workspace *ws, uint32_t v, int32_t x, int32_t y)
{
    return bc_is_fg(ws, v, x, y) || (ws->other && bc_is_fg_pol(ws, v, x, y, BC_POL_OTHER(ws->polarity)));
}

/* The contrast below which a sphere is flagged low_contrast, DN at 8-bit scale: min_contrast when set,
 * else K sigma of the frame's noise (ws->noise_q8, bc_find_blobs), at least the floor. */
static inline uint32_t bc_min_contrast(const bc_params *p, const bc_workspace *ws)
{
    uint32_t k = (BC_NOISE_K * ws->noise_q8 + 255u) >> 8;
    if (p->det.min_contrast) return p->det.min_contrast;
    return k < BC_NOISE_FLOOR ? BC_NOISE_FLOOR : k;
}

/* Otsu threshold from a histogram of 256 bins; returns the bin index t such
 * that foreground/background split is (<= t) vs (> t). */
int bc_otsu(const uint32_t hist[256], uint32_t *t_out, uint32_t *mean_lo, uint32_t *mean_hi);

/* Direct least-squares ellipse fit (conic A x^2 + B xy + C y^2 + D x + E y = 1
 * on centred coordinates scaled to |x| <= 1) over the points with inlier set;
 * see docs/core.md for the Q formats and bounds. n <= BC_MAX_EDGE_POINTS and
 * at least 5 inliers. If resid2 is non-NULL it receives every point's squared
 * Sampson distance, px^2 in Q16 (saturated at INT32_MAX). */
int bc_fit_ellipse(const bc_edge_pt *pts, size_t n, bc_ellipse *e, bc_q16_t *rms, int32_t *resid2);

/* The 1 sigma of a fitted centre (cx, cy) from the inliers of pts[0..n):
 * sigma (Q16 px) is the normal scatter of one point; free_shape selects the
 * ellipse's 5 parameters (centre, size, axes and angle) against the cone's 3
 * (centre, size). Writes sig[0], sig[1] (1 sigma of u and v, Q16 px) and rho
 * (their correlation, Q30); both sigmas are INT32_MAX (and rho 0) when the
 * geometry determines no centre (too few points, a degenerate arc). See
 * bc_fit.c for the model and the bounds. */
int bc_center_cov(const bc_edge_pt *pts, size_t n, bc_q16_t cx, bc_q16_t cy, int free_shape, bc_q16_t sigma,
                  bc_q16_t sig[2], int32_t *rho);

/* Pixel (Q16) to normalised undistorted coordinates (Q30), iterative
 * inversion of OpenCV's radial-tangential model (20 fixed-point iterations,
 * bc_fit.c). */
int bc_undistort_q30(const bc_camera *c, bc_q16_t u, bc_q16_t v, bc_q30_t *x, bc_q30_t *y);
/* Non-zero when any distortion coefficient is set. */
int bc_camera_has_distortion(const bc_camera *c);
/* Normalised undistorted (Q30) to pixel (Q16), OpenCV's forward model. */
int bc_distort_q30(const bc_camera *c, bc_q30_t x, bc_q30_t y, bc_q16_t *u, bc_q16_t *v);

/* Linear cone fit (docs/geometry.md §1): w . xhat_i = 1 over unit rays of the
 * outline. Outputs the centre's direction as normalised coordinates (Q30),
 * sin(alpha) of the tangent cone half-angle (Q30) and the unit direction of
 * the centre (Q30). `nn` is caller scratch of n entries. */
int bc_cone_fit(const bc_q30_t *xn, const bc_q30_t *yn, bc_q30_t *nn, size_t n, bc_q30_t *xc, bc_q30_t *yc,
                bc_q30_t *sin_alpha, bc_q30_t wdir[3]);

/* Seed eq. 12 with Table 1 signs: corrected centre from an ellipse centre. */
int bc_poly_correct(const bc_poly *p, bc_q16_t ud, bc_q16_t vd, bc_q16_t *u, bc_q16_t *v);

#ifdef __cplusplus
}
#endif
#endif
