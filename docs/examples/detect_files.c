/* detect_files: sphere centres from image files through libballcal, as `ballcal sphere detect --json`
 * prints them.
 *
 *   cc detect_files.c -o detect_files $(pkg-config --cflags --libs ballcal)
 *   ./detect_files '{"camera": "cam.yaml"}' frame0.pgm frame1.png ...
 *
 * Prints each frame's JSON record on stdout, and on stderr one line per frame with its trusted
 * spheres. Exit 0, or 3 when a frame could not be measured. */
#include <stdio.h>

#include <ballcal/ballcal.h>

int main(int argc, char **argv)
{
    char err[512];
    ballcal_sphere s[64];
    size_t n, i, trusted;
    int k, rc = 0;
    ballcal_detector *d;
    if (argc < 3) {
        fprintf(stderr, "usage: %s OPTIONS_JSON IMAGE...\n", argv[0]);
        return 2;
    }
    d = ballcal_detector_new(argv[1], err, sizeof err);
    if (!d) {
        fprintf(stderr, "detect_files: %s\n", err);
        return 2;
    }
    for (k = 2; k < argc; k++) {
        const int st = ballcal_detect_file(d, argv[k], s, sizeof s / sizeof s[0], &n);
        if (st != BALLCAL_OK && st != BALLCAL_ERR_CAPACITY) {
            fprintf(stderr, "detect_files: %s\n", ballcal_last_error(d));
            rc = 3;
            continue;
        }
        printf("%s\n", ballcal_last_json(d));
        for (i = 0, trusted = 0; i < n && i < sizeof s / sizeof s[0]; i++) trusted += (size_t)s[i].trusted;
        fprintf(stderr, "%s: %zu spheres, %zu trusted, first at (%.4f, %.4f)\n", argv[k], n, trusted,
                n ? s[0].u : 0.0, n ? s[0].v : 0.0);
    }
    ballcal_detector_free(d);
    return rc;
}
