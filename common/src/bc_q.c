#include "ballcal/bc_q.h"
#include "ballcal/bc_error.h"

int bc_clz64(uint64_t x)
{
    int n = 0;
    if (x == 0) return 64;
#if defined(__GNUC__)
    (void)n;
    return __builtin_clzll(x);
#endif
    if (!(x & 0xFFFFFFFF00000000ull)) {
        n += 32;
        x <<= 32;
    }
    if (!(x & 0xFFFF000000000000ull)) {
        n += 16;
        x <<= 16;
    }
    if (!(x & 0xFF00000000000000ull)) {
        n += 8;
        x <<= 8;
    }
    if (!(x & 0xF000000000000000ull)) {
        n += 4;
        x <<= 4;
    }
    if (!(x & 0xC000000000000000ull)) {
        n += 2;
        x <<= 2;
    }
    if (!(x & 0x8000000000000000ull)) { n += 1; }
    return n;
}

uint64_t bc_isqrt64(uint64_t x)
{
    /* Newton's method from above: r0 = 2^ceil(bits/2) >= sqrt(x) (within a
     * factor 2), then r <- (r + x/r) / 2 decreases monotonically to
     * floor(sqrt(x)): about 6 divisions for 64-bit inputs. Exact floor for
     * every uint64 (checked exhaustively at the extremes in test_qmath). */
    uint64_t r, y;
    int bits;
    if (x < 2) return x;
    bits = 64 - bc_clz64(x);
    r = (uint64_t)1 << ((bits + 1) / 2); /* >= sqrt(x), < 2 sqrt(x) */
    y = (r + x / r) >> 1;                /* first step, still >= sqrt */
    while (y < r) {
        r = y;
        y = (r + x / r) >> 1;
    }
    return r;
}

int bc_shift_to_fit(uint64_t v, int bits)
{
    int used = 64 - bc_clz64(v);
    return used > bits ? used - bits : 0;
}

int bc_div_shift(int64_t num, int64_t den, int shift, int64_t *out)
{
    uint64_t n, d, q;
    int neg, s, ln, ld;
    if (den == 0) return BC_ERR_DEGENERATE;
    if (num == 0) {
        *out = 0;
        return BC_OK;
    }
    neg = (num < 0) != (den < 0);
    n = bc_abs64(num);
    d = bc_abs64(den);
    /* Normalise: n to 63 bits, d to 32 bits, so that n/d has ~31 bits. */
    ln = bc_clz64(n) - 1; /* left shift of n so bit 62 is top */
    n <<= ln;
    ld = 0;
    {
        int used = 64 - bc_clz64(d);
        if (used > 32) {
            ld = used - 32;
            d = (d + ((uint64_t)1 << (ld - 1))) >> ld;
        } else if (used < 32) {
            ld = -(32 - used);
            d <<= (32 - used);
        }
    }
    if (d == 0) return BC_ERR_DEGENERATE;
    q = (n + (d >> 1)) / d; /* rounded, q in [2^30, 2^33) */
    /* value = q * 2^(shift - ln - ld) */
    s = shift - ln - ld;
    if (s >= 0) {
        if (s > 61 || (q >> (62 - s)) != 0) return BC_ERR_OVERFLOW;
        q <<= s;
    } else if (s > -64) {
        q = (q + ((uint64_t)1 << (-s - 1))) >> (-s);
    } else {
        q = 0;
    }
    if (q >= ((uint64_t)1 << 62)) return BC_ERR_OVERFLOW;
    *out = neg ? -(int64_t)q : (int64_t)q;
    return BC_OK;
}

/* atan(2^-i) in Q16 degrees, i = 0..23 */
static const int32_t bc_cordic_atan_q16[24] = {2949120, 1740967, 919879, 466945, 234379, 117304, 58666, 29335,
                                               14668,   7334,    3667,   1833,   917,    458,    229,   115,
                                               57,      29,      14,     7,      4,      2,      1,     0};

int32_t bc_atan2_deg_q16(int64_t y, int64_t x)
{
    int64_t xi, yi;
    int32_t ang = 0;
    int i, s;
    uint64_t m;
    if (x == 0 && y == 0) return 0;
    /* Scale to |v| < 2^40 to leave headroom for the CORDIC gain (1.65). */
    m = bc_abs64(x) | bc_abs64(y);
    s = bc_shift_to_fit(m, 40);
    xi = bc_rshr(x, s);
    yi = bc_rshr(y, s);
    if (xi == 0 && yi == 0) return 0;
    /* Rotate into the right half plane. */
    if (xi < 0) {
        int64_t t = xi;
        if (yi >= 0) {
            xi = yi;
            yi = -t;
            ang = 90 * 65536;
        } else {
            xi = -yi;
            yi = t;
            ang = -90 * 65536;
        }
    }
    for (i = 0; i < 24; i++) {
        int64_t nx, ny;
        if (yi > 0) {
            nx = xi + (yi / ((int64_t)1 << i));
            ny = yi - (xi / ((int64_t)1 << i));
            ang += bc_cordic_atan_q16[i];
        } else {
            nx = xi - (yi / ((int64_t)1 << i));
            ny = yi + (xi / ((int64_t)1 << i));
            ang -= bc_cordic_atan_q16[i];
        }
        xi = nx;
        yi = ny;
    }
    return ang;
}

#if !(defined(__SIZEOF_INT128__) && !defined(BC_NO_INT128))
int bc_mulshr(int64_t a, int64_t b, int s, int64_t *out)
{
    /* Portable 64x64 -> 128 bit product from 32-bit halves. */
    uint64_t ua = bc_abs64(a), ub = bc_abs64(b);
    uint64_t a0 = ua & 0xFFFFFFFFu, a1 = ua >> 32, b0 = ub & 0xFFFFFFFFu, b1 = ub >> 32;
    uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    uint64_t mid = (p00 >> 32) + (p01 & 0xFFFFFFFFu) + (p10 & 0xFFFFFFFFu);
    uint64_t lo = (p00 & 0xFFFFFFFFu) | (mid << 32);
    uint64_t hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
    int neg = (a < 0) != (b < 0);
    if (s > 0) {
        /* add rounding bit 2^(s-1) (round half away from zero on magnitude) */
        /* round half up: add 2^(s-1) to a positive magnitude, 2^(s-1) - 1
         * to a negative one (matches bc_rshr and the 128-bit path) */
        uint64_t add_lo, add_hi;
        if (s - 1 < 64) {
            add_lo = (uint64_t)1 << (s - 1);
            add_hi = 0;
        } else {
            add_lo = 0;
            add_hi = (uint64_t)1 << (s - 65);
        }
        if (neg && (ua != 0 && ub != 0)) {
            if (add_lo == 0) {
                add_hi -= 1;
                add_lo = UINT64_MAX;
            } else
                add_lo -= 1;
        }
        lo += add_lo;
        hi += add_hi + (lo < add_lo ? 1u : 0u);
        if (s < 64) {
            lo = (lo >> s) | (hi << (64 - s));
            hi >>= s;
        } else {
            lo = hi >> (s - 64);
            hi = 0;
        }
    }
    if (hi != 0 || lo > (uint64_t)INT64_MAX) return BC_ERR_OVERFLOW;
    *out = neg ? -(int64_t)lo : (int64_t)lo;
    return BC_OK;
}
#endif

void bc_sincos_q30(uint32_t bangle, int64_t *c, int64_t *s)
{
    /* CORDIC rotation; bangle is a binary angle (2^32 = 360 degrees).
     * Output Q30, |error| < 3e-8. */
    static const uint32_t atan_b[30] = {536870912u, 316933406u, 167458907u, 85004756u, 42667331u, 21354465u,
                                        10679838u,  5340245u,   2670163u,   1335087u,  667544u,   333772u,
                                        166886u,    83443u,     41722u,     20861u,    10430u,    5215u,
                                        2608u,      1304u,      652u,       326u,      163u,      81u,
                                        41u,        20u,        10u,        5u,        3u,        1u};
    int64_t x = 652032874; /* 2^30 / CORDIC gain (1.646760258) */
    int64_t y = 0, t;
    int32_t z;
    uint32_t q = bangle >> 30; /* quadrant */
    int i;
    z = (int32_t)(bangle & 0x3FFFFFFFu); /* [0, 90) degrees, inside CORDIC range */
    for (i = 0; i < 30; i++) {
        int64_t dx = y / ((int64_t)1 << i), dy = x / ((int64_t)1 << i);
        if (z >= 0) {
            x -= dx;
            y += dy;
            z -= (int32_t)atan_b[i];
        } else {
            x += dx;
            y -= dy;
            z += (int32_t)atan_b[i];
        }
    }
    switch (q) {
    case 0:
        break;
    case 1:
        t = x;
        x = -y;
        y = t;
        break;
    case 2:
        x = -x;
        y = -y;
        break;
    default:
        t = x;
        x = y;
        y = -t;
        break;
    }
    *c = x;
    *s = y;
}
