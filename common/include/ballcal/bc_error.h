/*
 * ballcal error codes: one enum, all negative, shared by the core, the firmware
 * and the host. Functions return BC_OK (0) or a negative code and callers
 * propagate with BC_TRY(). Assertions are reserved for programmer errors.
 */
#ifndef BALLCAL_BC_ERROR_H
#define BALLCAL_BC_ERROR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum bc_err {
    BC_OK = 0,
    BC_ERR_ARG = -1,          /* invalid argument (NULL, out of range)          */
    BC_ERR_BOUNDS = -2,       /* input exceeds a documented compile-time bound  */
    BC_ERR_WORKSPACE = -3,    /* caller workspace too small                     */
    BC_ERR_FORMAT = -4,       /* malformed input bytes / unsupported format     */
    BC_ERR_TOO_FEW = -5,      /* too few points / samples for the operation     */
    BC_ERR_DEGENERATE = -6,   /* degenerate geometry (collinear, rank-deficient)*/
    BC_ERR_NOT_ELLIPSE = -7,  /* conic fit is not an ellipse                    */
    BC_ERR_OVERFLOW = -8,     /* value outside the representable Q range        */
    BC_ERR_NO_CONVERGE = -9,  /* iteration did not converge                     */
    BC_ERR_CRC = -10,         /* checksum mismatch                              */
    BC_ERR_VERSION = -11,     /* unknown format / protocol version              */
    BC_ERR_TIMEOUT = -12,     /* operation timed out                            */
    BC_ERR_IO = -13,          /* device or file I/O failure                     */
    BC_ERR_BUSY = -14,        /* resource busy / overrun                        */
    BC_ERR_NOT_FOUND = -15,   /* requested item not present                     */
    BC_ERR_LOW_CONTRAST = -16 /* image contrast too low to measure              */
} bc_err;

#define BC_ERR_MIN (-16)

/* Propagate the first error: `BC_TRY(f(x));` returns from the caller on error. */
#define BC_TRY(expr)                                                                                         \
    do {                                                                                                     \
        int bc_try_err_ = (expr);                                                                            \
        if (bc_try_err_ < 0) return bc_try_err_;                                                             \
    } while (0)

/* Static, human-readable text for a code; never NULL. */
const char *bc_strerror(int err);

#ifdef __cplusplus
}
#endif
#endif
