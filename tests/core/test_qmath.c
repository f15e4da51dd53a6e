/* Q-format helpers against double / 128-bit references, at the extremes. */
#include "bc_test.h"

#include "ballcal/bc_core.h"

/* The portable (no __int128) multiply, as the Cortex-M build has it:
 * bc_q.c compiled again under other names. */
#define BC_NO_INT128
#define bc_clz64 p_clz64
#define bc_isqrt64 p_isqrt64
#define bc_shift_to_fit p_shift_to_fit
#define bc_div_shift p_div_shift
#define bc_atan2_deg_q16 p_atan2_deg_q16
#define bc_mulshr p_mulshr
#define bc_sincos_q30 p_sincos_q30
#include "../../common/src/bc_q.c"
#undef bc_clz64
#undef bc_isqrt64
#undef bc_shift_to_fit
#undef bc_div_shift
#undef bc_atan2_deg_q16
#undef bc_mulshr
#undef bc_sincos_q30

__extension__ typedef __int128 i128;

static uint64_t rng(uint64_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return *s;
}

static void test_isqrt_extremes(void **st)
{
    uint64_t s = 88172645463325252ull, i;
    (void)st;
    assert_true(bc_isqrt64(0) == 0);
    assert_true(bc_isqrt64(1) == 1);
    assert_true(bc_isqrt64(3) == 1);
    assert_true(bc_isqrt64(4) == 2);
    assert_true(bc_isqrt64(UINT64_MAX) == 0xFFFFFFFFu);
    assert_true(bc_isqrt64(0xFFFFFFFE00000001ull) == 0xFFFFFFFFu);
    assert_true(bc_isqrt64(0xFFFFFFFE00000000ull) == 0xFFFFFFFEu);
    for (i = 0; i < 200000; i++) {
        uint64_t v = rng(&s) >> (i % 64), r = bc_isqrt64(v);
        assert_true((i128)r * r <= (i128)v);
        assert_true((i128)(r + 1) * (r + 1) > (i128)v);
    }
}

static void test_mulshr_both_paths(void **st)
{
    uint64_t s = 0x9E3779B97F4A7C15ull, i;
    int64_t o1, o2;
    (void)st;
    for (i = 0; i < 200000; i++) {
        int64_t a = (int64_t)rng(&s) >> (i % 40), b = (int64_t)rng(&s) >> ((i / 40) % 40);
        int sh = (int)(i % 90);
        i128 p = (i128)a * b, half = sh ? (i128)1 << (sh - 1) : 0, ref;
        int e1 = bc_mulshr(a, b, sh, &o1), e2 = p_mulshr(a, b, sh, &o2);
        ref = sh ? (p >= 0 ? (p + half) >> sh : -((-p + half - 1) >> sh)) : p;
        if (ref > INT64_MAX || ref < -INT64_MAX) {
            assert_err(e1, BC_ERR_OVERFLOW);
            assert_err(e2, BC_ERR_OVERFLOW);
        } else {
            assert_ok(e1);
            assert_ok(e2);
            assert_true(o1 == (int64_t)ref);
            assert_true(o2 == (int64_t)ref);
        }
    }
    assert_err(bc_mulshr(INT64_MAX, INT64_MAX, 0, &o1), BC_ERR_OVERFLOW);
    assert_err(bc_mulshr(INT64_MAX, INT64_MAX, 62, &o1), BC_ERR_OVERFLOW);
    assert_ok(bc_mulshr(INT64_MAX, INT64_MAX, 64, &o1));
    assert_true(o1 == ((int64_t)1 << 62) - 1);
    assert_ok(p_mulshr(INT64_MAX, INT64_MAX, 64, &o2));
    assert_true(o2 == ((int64_t)1 << 62) - 1);
    assert_ok(p_mulshr(-INT64_MAX, INT64_MAX, 126, &o2));
    assert_true(o2 == -1);
}

static void test_div_shift(void **st)
{
    uint64_t s = 12345, i;
    int64_t q;
    (void)st;
    for (i = 0; i < 200000; i++) {
        int64_t num = (int64_t)rng(&s) >> (1 + i % 62), den = (int64_t)rng(&s) >> (1 + (i / 62) % 62);
        int sh = (int)(i % 61) - 20;
        long double ref;
        int e;
        if (den == 0) continue;
        ref = ldexpl((long double)num / (long double)den, sh);
        e = bc_div_shift(num, den, sh, &q);
        if (fabsl(ref) >= ldexpl(1, 62)) {
            assert_err(e, BC_ERR_OVERFLOW);
            continue;
        }
        assert_ok(e);
        if (!(fabsl((long double)q - ref) <= fabsl(ref) * ldexpl(1, -30) + 0.5L))
            print_error("num %lld den %lld shift %d q %lld ref %.3Lf\n", (long long)num, (long long)den, sh,
                        (long long)q, ref);
        /* relative 2^-30, or half an LSB */
        assert_true(fabsl((long double)q - ref) <= fabsl(ref) * ldexpl(1, -30) + 0.5L);
    }
    assert_err(bc_div_shift(1, 0, 0, &q), BC_ERR_DEGENERATE);
    assert_err(bc_div_shift(INT64_MAX, 1, 10, &q), BC_ERR_OVERFLOW);
    assert_ok(bc_div_shift(-INT64_MAX, INT64_MAX, 30, &q));
    assert_true(q == -BC_Q30_ONE);
}

static void test_atan2_sincos(void **st)
{
    int i;
    (void)st;
    for (i = 0; i < 3600; i++) {
        double a = (i - 1800) * M_PI / 1800.0 + 1e-3;
        int64_t x = llround(cos(a) * 1e12), y = llround(sin(a) * 1e12), c, s;
        double deg = ldexp((double)bc_atan2_deg_q16(y, x), -16),
               ref = atan2((double)y, (double)x) * 180 / M_PI;
        if (deg - ref > 180) deg -= 360;
        if (deg - ref < -180) deg += 360;
        assert_near(deg, ref, 2e-4);
        bc_sincos_q30((uint32_t)((uint64_t)i * 4294967296ull / 3600u), &c, &s);
        assert_q30_near(c, cos(2 * M_PI * i / 3600.0), 3e-8);
        assert_q30_near(s, sin(2 * M_PI * i / 3600.0), 3e-8);
    }
    assert_true(bc_atan2_deg_q16(0, 0) == 0);
    assert_near(ldexp(bc_atan2_deg_q16(INT64_MAX, INT64_MAX), -16), 45.0, 2e-4);
    assert_near(ldexp(bc_atan2_deg_q16(-INT64_MAX, -1), -16), -90.0, 2e-4);
}

static void test_rshr_rounding(void **st)
{
    (void)st;
    assert_true(bc_rshr(3, 1) == 2);
    assert_true(bc_rshr(-3, 1) == -1); /* round half up: -1.5 -> -1 */
    assert_true(bc_rshr(-5, 2) == -1);
    assert_true(bc_rshr(((int64_t)1 << 61) + 1, 61) == 1);
    assert_true(bc_clz64(1) == 63 && bc_clz64(0) == 64 && bc_clz64(UINT64_MAX) == 0);
    assert_true(p_clz64(1) == 63 && p_clz64(0) == 64 && p_clz64((uint64_t)1 << 40) == 23);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_isqrt_extremes), cmocka_unit_test(test_mulshr_both_paths),
        cmocka_unit_test(test_div_shift),      cmocka_unit_test(test_atan2_sincos),
        cmocka_unit_test(test_rshr_rounding),
    };
    return cmocka_run_group_tests_name("qmath", tests, NULL, NULL);
}
