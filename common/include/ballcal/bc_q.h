/*
 * Fixed-point types and helpers for the ballcal core.
 *
 * Naming follows CMSIS-DSP: the type name states the number of fractional
 * bits. All are plain two's-complement integers; no floating point anywhere.
 *
 *   bc_q16_t  int32  Q15.16   pixel coordinates and lengths, range +-32768 px,
 *                             resolution 1.53e-5 px
 *   bc_q28_t  int32  Q3.28    distortion coefficients, range +-8,
 *                             resolution 3.7e-9
 *   bc_q30_t  int64  Q33.30   normalised image coordinates and ray components
 *                             (int64 storage so that sums of a few thousand
 *                             values never overflow), resolution 9.3e-10
 *   bc_q60_t  int64  Q3.60    squares of bc_q30_t values, |x| < 8
 *
 * Helpers below state their own scaling and overflow bounds. All helpers are
 * pure functions; there is no static state.
 */
#ifndef BALLCAL_BC_Q_H
#define BALLCAL_BC_Q_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* memcpy/memset for the core: -ffreestanding turns off GCC's builtins, so
 * small constant-size copies (pixel and word loads) would become calls. */
#if defined(__GNUC__)
#define bc_memcpy(d, s, n) __builtin_memcpy((d), (s), (n))
#define bc_memset(d, c, n) __builtin_memset((d), (c), (n))
#else
#define bc_memcpy(d, s, n) memcpy((d), (s), (n))
#define bc_memset(d, c, n) memset((d), (c), (n))
#endif

typedef int32_t bc_q16_t;
typedef int32_t bc_q28_t;
typedef int64_t bc_q30_t;
typedef int64_t bc_q60_t;

#define BC_Q16_ONE ((int32_t)1 << 16)
#define BC_Q28_ONE ((int32_t)1 << 28)
#define BC_Q30_ONE ((int64_t)1 << 30)
#define BC_Q60_ONE ((int64_t)1 << 60)

/* Number of leading zero bits of a non-zero 64-bit value; 64 for zero. */
int bc_clz64(uint64_t x);

/* Absolute value as unsigned; defined for INT64_MIN. */
static inline uint64_t bc_abs64(int64_t x)
{
    return x < 0 ? (uint64_t)0 - (uint64_t)x : (uint64_t)x;
}

/* Arithmetic right shift with round-half-up; s in [0, 62]. Never overflows
 * for |x| < 2^62. (Right shift of negative values is implementation defined
 * in C99; this helper only uses division-free unsigned arithmetic.) */
#if defined(__GNUC__)
#define BC_INLINE static inline __attribute__((always_inline))
#else
#define BC_INLINE static inline
#endif

BC_INLINE int64_t bc_rshr(int64_t x, int s)
{
    if (s <= 0) return x;
    if (x >= 0) return (int64_t)(((uint64_t)x + ((uint64_t)1 << (s - 1))) >> s);
    return -(int64_t)((bc_abs64(x) + ((uint64_t)1 << (s - 1)) - 1) >> s);
}

/* Rounded product of two Q30 values, Q30 result: (a*b) >> 30.
 * Bound: |a|,|b| < 2^31 (|value| < 2.0), so |a*b| < 2^62. */
static inline bc_q30_t bc_mul_q30(bc_q30_t a, bc_q30_t b)
{
    return bc_rshr(a * b, 30);
}

/* Rounded a*b / 2^s with a 128-bit intermediate; BC_ERR_OVERFLOW (-8) if
 * the result does not fit in int64. s in [0, 126]. Inline where the
 * compiler has a 128-bit type (x86-64, AArch64), out of line otherwise. */
#if defined(__SIZEOF_INT128__) && !defined(BC_NO_INT128)
__extension__ typedef __int128 bc_i128;
static inline int bc_mulshr(int64_t a, int64_t b, int s, int64_t *out)
{
    bc_i128 p = (bc_i128)a * (bc_i128)b;
    if (s > 0) {
        bc_i128 half = (bc_i128)1 << (s - 1);
        p = p >= 0 ? (p + half) >> s : -((-p + half - 1) >> s);
    }
    if (p > (bc_i128)INT64_MAX || p < -(bc_i128)INT64_MAX) return -8;
    *out = (int64_t)p;
    return 0;
}
#else
int bc_mulshr(int64_t a, int64_t b, int s, int64_t *out);
#endif

/* Integer square root: floor(sqrt(x)) for any uint64. */
uint64_t bc_isqrt64(uint64_t x);

/* num * 2^shift / den, rounded to nearest, computed with full 64-bit
 * normalisation so that no intermediate overflows. Relative error < 2^-30
 * of the result. Returns BC_ERR_OVERFLOW if |result| >= 2^62 and
 * BC_ERR_DEGENERATE if den == 0. shift in [-62, 62]. */
int bc_div_shift(int64_t num, int64_t den, int shift, int64_t *out);

/* atan2(y, x) in Q16 degrees (range +-180 deg), CORDIC, error < 2e-4 deg.
 * Any int64 inputs; returns 0 for (0, 0). */
int32_t bc_atan2_deg_q16(int64_t y, int64_t x);

/* Largest shift s >= 0 such that v >> s fits in `bits` magnitude bits. */
int bc_shift_to_fit(uint64_t v, int bits);

/* cos and sin of a binary angle (2^32 = 360 degrees), Q30, error < 3e-8. */
void bc_sincos_q30(uint32_t bangle, int64_t *c, int64_t *s);

#ifdef __cplusplus
}
#endif
#endif
