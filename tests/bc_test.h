/*
 * Test helpers over CMocka 1.1.5 (Debian 12): it has no assert_double_equal
 * and will_return stores uintmax_t, so comparisons of Q-format values go
 * through these macros, which print both sides in real units on failure.
 */
#ifndef BALLCAL_BC_TEST_H
#define BALLCAL_BC_TEST_H

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <cmocka.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* |a - b| <= tol for doubles. */
#define assert_near(a, b, tol)                                                                               \
    do {                                                                                                     \
        double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);                                       \
        if (!(fabs(a_ - b_) <= t_)) {                                                                        \
            print_error("%s = %.9g, %s = %.9g, |diff| = %.3g > %.3g\n", #a, a_, #b, b_, fabs(a_ - b_), t_);  \
            fail();                                                                                          \
        }                                                                                                    \
    } while (0)

/* A value in Q`frac` against a double reference, tolerance in real units. */
#define assert_q_near(q, frac, ref, tol) assert_near(ldexp((double)(q), -(frac)), (ref), (tol))
#define assert_q16_near(q, ref, tol) assert_q_near((q), 16, (ref), (tol))
#define assert_q30_near(q, ref, tol) assert_q_near((q), 30, (ref), (tol))

/* An error code, printed by name. */
#define assert_err(expr, code)                                                                               \
    do {                                                                                                     \
        int e_ = (expr);                                                                                     \
        if (e_ != (code)) {                                                                                  \
            print_error("%s returned %d (%s), expected %d (%s)\n", #expr, e_, bc_strerror(e_), (code),       \
                        bc_strerror(code));                                                                  \
            fail();                                                                                          \
        }                                                                                                    \
    } while (0)

#define assert_ok(expr) assert_err((expr), 0)

#endif
