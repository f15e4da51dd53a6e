#include "ballcal/bc_error.h"

const char *bc_strerror(int err)
{
    switch (err) {
    case BC_OK:
        return "ok";
    case BC_ERR_ARG:
        return "invalid argument";
    case BC_ERR_BOUNDS:
        return "input exceeds a compile-time bound";
    case BC_ERR_WORKSPACE:
        return "workspace too small";
    case BC_ERR_FORMAT:
        return "malformed or unsupported format";
    case BC_ERR_TOO_FEW:
        return "too few points";
    case BC_ERR_DEGENERATE:
        return "degenerate geometry";
    case BC_ERR_NOT_ELLIPSE:
        return "fitted conic is not an ellipse";
    case BC_ERR_OVERFLOW:
        return "value out of fixed-point range";
    case BC_ERR_NO_CONVERGE:
        return "iteration did not converge";
    case BC_ERR_CRC:
        return "checksum mismatch";
    case BC_ERR_VERSION:
        return "unknown version";
    case BC_ERR_TIMEOUT:
        return "timed out";
    case BC_ERR_IO:
        return "I/O error";
    case BC_ERR_BUSY:
        return "busy or overrun";
    case BC_ERR_NOT_FOUND:
        return "not found";
    case BC_ERR_LOW_CONTRAST:
        return "contrast too low";
    default:
        return "unknown error";
    }
}
