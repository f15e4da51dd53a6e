/* libballcal: sphere-centre measurement from your own code (C99 or C++).
 *
 * The same measurement as `ballcal sphere detect`: a detector is made from the options of that
 * command (as a JSON object of the same names), and measures frames in your memory or files. Each
 * result is returned as an array of spheres and as the JSON record `sphere detect --json` prints for
 * the frame, byte for byte (docs/schemas/sphere_detect.schema.json).
 *
 * Build against the installed copy:  cc app.c $(pkg-config --cflags --libs ballcal)
 * A detector is not thread-safe: make one per thread (each holds a ~1 MB workspace). */
#ifndef BALLCAL_H
#define BALLCAL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BALLCAL_VERSION_STRING "0.1.0"

/* Return codes: 0, or one of these (negative). ballcal_last_error() says what is wrong. */
enum ballcal_status {
    BALLCAL_OK = 0,
    BALLCAL_ERR_USAGE = -2,    /* options that are wrong or contradict each other (the CLI's exit 2) */
    BALLCAL_ERR_INPUT = -3,    /* a file or frame that is bad: unreadable, truncated, the wrong size */
    BALLCAL_ERR_CAPACITY = -7, /* `out` holds fewer spheres than the frame has: *count says how many */
    BALLCAL_ERR_INTERNAL = -9  /* anything else (out of memory) */
};

/* One sphere, as in the "spheres" array of the JSON record. Pixels of the input image, origin at the
 * centre of the top-left pixel. */
typedef struct ballcal_sphere {
    double u, v;                         /* the image of the sphere centre (corrected), px */
    double u_undistorted, v_undistorted; /* the same on the undistorted image, px */
    double ellipse_cx, ellipse_cy, ellipse_a, ellipse_b, ellipse_angle_deg; /* the fitted outline */
    double fit_rms_px; /* the outline points' rms distance to the ellipse, px */
    int edge_points, rays, arc_coverage_deg, contrast; /* contrast: DN at 8-bit scale */
    int has_center_mm;   /* center_mm is set (exact correction with radius_mm) */
    double center_mm[3]; /* the sphere centre in the camera frame, mm */
    uint32_t flags;      /* BC_FLAG_* (ballcal/bc_core.h) */
    int trusted;         /* no flag but the informational ones (BC_FLAGS_INFO) */
    int dark;            /* the sphere is darker than its background (a frame can hold both polarities) */
} ballcal_sphere;

typedef struct ballcal_detector ballcal_detector;

/* A detector from `sphere detect`'s options as JSON, by the same names: {"camera": "CAM.yaml",
 * "params": "PARAMS.json", "correction": "exact", "engine": "fixed", "polarity": "auto",
 * "refine": "none", "radius_mm": 15, "bits": 12, "min_contrast": 0, "wand": "WAND.json"}; every key
 * optional, each at most once; NULL or "" for none. refine: auto (the default: with a camera, the spheres the
 * core flags shaded, model_mismatch or imprecise are refined photometrically), none or photometric. radius_mm: finite,
 * 0..10000 (0: no 3D centre); bits: a whole number 8..16 (0: from the data; for files); min_contrast: a whole
 * number 0..255 (-1: the params'). The options are checked as `sphere detect` checks its own, the messages
 * naming them by these keys. Returns NULL on error, with the message in err (when err_size > 0). */
ballcal_detector *ballcal_detector_new(const char *options_json, char *err, size_t err_size);
void ballcal_detector_free(ballcal_detector *d);

/* Measures a frame in memory: width x height pixels, rows stride_bytes apart, 8-bit storage for
 * bits == 8, else 16-bit words in host order holding `bits` (9..16) significant bits. `name` is the
 * record's "image" (NULL: "frame"). Writes up to `capacity` spheres to `out` and the frame's count to
 * *count. Refused before anything is read: a stride below a row or above UINT32_MAX (the core's), a size
 * outside 8x8..BC_MAX_WIDTH x BC_MAX_HEIGHT or other than the camera's; then a pixel above `bits`. */
int ballcal_detect(ballcal_detector *d, const void *pixels, uint32_t width, uint32_t height,
                   size_t stride_bytes, int bits, const char *name, ballcal_sphere *out, size_t capacity,
                   size_t *count);
/* The same on an image file (PGM, PNG, TIFF), read and checked as `sphere detect FILE` reads it. */
int ballcal_detect_file(ballcal_detector *d, const char *path, ballcal_sphere *out, size_t capacity,
                        size_t *count);

/* The last frame's JSON record, as `sphere detect --json` prints it (without the newline); valid until
 * the next call on d. "" before the first frame. */
const char *ballcal_last_json(const ballcal_detector *d);
/* The last error's message ("" when the last call succeeded). */
const char *ballcal_last_error(const ballcal_detector *d);
const char *ballcal_version(void);

/* The camera calibrations, as `ballcal sphere calibrate-camera RIG.json` and `ballcal sphere calibrate-wand
 * WAND.json` run them (docs/camcal.md): each measures every image its file names, solves, scores against a
 * truth when given one, and with "out" writes the same output folder (whole or not at all). The options are
 * the commands' own as a JSON object, by these keys (each optional, at most once; NULL or "" for none):
 *   calibrate_camera: {"out": "DIR", "truth": "truth.json", "compare_opencv": false, "max_rms_px": 0.5}
 *   calibrate_wand:   {"out": "DIR", "truth": "truth.json", "stage": "RIG.json", "axis": [F1, F2],
 *                      "compare_centres": false, "max_rms_px": 0.5}
 *   calibrate_linescan (`ballcal linescan calibrate FRAMES.json`, docs/linescan.md): {"out": "MODEL.json",
 *                      "plot": "PNG", "features": "exact" | "paper", "distortion": "radial" | "paper" | "none",
 *                      "max_rms_px": 0.5 (0.0001..1000), "max_rejected": 0.2 (0..0.5)}
 * On success returns 0 and sets *result_json to the report `--json` prints (without the newline), byte
 * for byte: a string the caller frees with ballcal_free. On error returns BALLCAL_ERR_USAGE (options),
 * BALLCAL_ERR_INPUT (a file that is bad, or data that do not determine the cameras: the CLI's exit 3) or
 * BALLCAL_ERR_INTERNAL, with the message in err (when err_size > 0) and *result_json NULL. They keep no
 * state between calls (two threads calibrating at once are not yet tested). */
int ballcal_calibrate_camera(const char *rig_json, const char *options_json, char **result_json, char *err,
                             size_t err_size);
int ballcal_calibrate_wand(const char *wand_json, const char *options_json, char **result_json, char *err,
                           size_t err_size);
int ballcal_calibrate_linescan(const char *frames_json, const char *options_json, char **result_json, char *err,
                               size_t err_size);
/* The same calibrations on data in your memory. kind: "camera", "wand" or "linescan"; input_json: the
 * content of the RIG.json, WAND.json or FRAMES.json (docs/formats.md; a rig's positions as inline rows
 * [image, x_mm, y_mm, z_mm] in place of its CSV files), named "rig", "wand" or "frames" in messages and in the
 * report; images: every image the input names, by that name (the names are used as written, relative to
 * nothing; no file is read in their place, and a name the input gives that is not among them is refused).
 * A stage rig or a truth the options name is still read from its file. Returns as above. */
typedef struct ballcal_image {
    const char *name;      /* the name the input lists it by */
    const void *pixels;    /* width x height pixels, rows stride_bytes apart */
    uint32_t width, height;
    size_t stride_bytes;
    int bits; /* 8: 8-bit storage; 9..16: 16-bit words in host order holding that many bits */
} ballcal_image;
int ballcal_calibrate_in_memory(const char *kind, const char *input_json, const ballcal_image *images,
                                size_t n_images, const char *options_json, char **result_json, char *err,
                                size_t err_size);
/* Frees what a ballcal_calibrate_* call returned (NULL: nothing). */
void ballcal_free(void *p);

#ifdef __cplusplus
}
#endif

#endif /* BALLCAL_H */
