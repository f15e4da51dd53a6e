/*
 * Stages 3-4: ellipse fit, lens model, exact cone fit, seed polynomial.
 * Q formats and bounds are stated per function; docs/core.md collects them.
 */
#include <string.h>

#include "ballcal/bc_core.h"

#define TRY_MUL(a, b, s, out) BC_TRY(bc_mulshr((a), (b), (s), (out)))

/* ---- small symmetric solver -------------------------------------------------
 * LDL^T of an n x n SPD matrix in Q30 (n <= 5), then solve M x = b.
 * Every product goes through bc_mulshr (128-bit intermediate), so entries may
 * be as large as 2^62; a pivot below 2^-24 of its diagonal is refused as
 * degenerate. Results are Q30. */
static int ldl_solve(int64_t M[5][5], const int64_t *b, int n, int64_t *x)
{
    int64_t L[5][5], D[5], z[5];
    int i, j, k;
    bc_memset(L, 0, sizeof L);
    bc_memset(z, 0, sizeof z); /* written below before use; set so no path can read garbage */
    for (j = 0; j < n; j++) {
        int64_t d = M[j][j];
        for (k = 0; k < j; k++) {
            int64_t t, u;
            TRY_MUL(L[j][k], L[j][k], 30, &t);
            TRY_MUL(t, D[k], 30, &u);
            d -= u;
        }
        if (d <= 0 || d < (M[j][j] >> 24) || d == 0) return BC_ERR_DEGENERATE;
        D[j] = d;
        L[j][j] = BC_Q30_ONE;
        for (i = j + 1; i < n; i++) {
            int64_t num = M[i][j];
            for (k = 0; k < j; k++) {
                int64_t t, u;
                TRY_MUL(L[i][k], L[j][k], 30, &t);
                TRY_MUL(t, D[k], 30, &u);
                num -= u;
            }
            BC_TRY(bc_div_shift(num, d, 30, &L[i][j]));
        }
    }
    for (i = 0; i < n; i++) {
        int64_t v = b[i];
        for (k = 0; k < i; k++) {
            int64_t t;
            TRY_MUL(L[i][k], z[k], 30, &t);
            v -= t;
        }
        z[i] = v;
    }
    for (i = 0; i < n; i++) BC_TRY(bc_div_shift(z[i], D[i], 30, &z[i]));
    for (i = n - 1; i >= 0; i--) {
        int64_t v = z[i];
        for (k = i + 1; k < n; k++) {
            int64_t t;
            TRY_MUL(L[k][i], x[k], 30, &t);
            v -= t;
        }
        x[i] = v;
    }
    return BC_OK;
}

/* ---- ellipse ------------------------------------------------------------------
 * Points are Q16 px. They are centred on their mean and scaled by S = 2^k,
 * the smallest power of two with max |p - mean| <= S, to x, y in Q24 with
 * |x|, |y| <= 1. Monomials m = (x^2, xy, y^2, x, y) are Q24 (|m| <= 1);
 * products m_i m_j are Q48 (<= 2^48) and their sums over n <= 1024 points
 * are < 2^58. The normal matrix is divided by n and rescaled to Q30 for
 * ldl_solve. The conic coefficients come out in Q30; for semi-axes >= S/8
 * (aspect >= 1/4 after scaling) |A|, |C| <= 64, i.e. < 2^37. */
/* One function over about 80 lines, by design: the scaling, the normal matrix, the solve and the conic-to-
 * ellipse step share the Q formats and the bounds stated above, which hold for this body as one. */
int bc_fit_ellipse(const bc_edge_pt *pts, size_t n, bc_ellipse *e, bc_q16_t *rms, int32_t *resid)
{
    int64_t mxs = 0, mys = 0, mx, my, M[5][5], b[5], th[5];
    int64_t S[5][5], bs[5];
    uint64_t maxd = 0;
    size_t i, m = 0;
    int k, a, c;
    int64_t A, B, C, D, E, den, num, x0, y0, Fp, t1, t2, hm, hb, root, lmin, lmax, a2, b2;
    if (!pts || !e || n > BC_MAX_EDGE_POINTS) return BC_ERR_ARG;
    for (i = 0; i < n; i++) {
        if (!pts[i].inlier) continue;
        mxs += pts[i].x;
        mys += pts[i].y;
        m++;
    }
    if (m < 5) return BC_ERR_TOO_FEW;
    mx = mxs / (int64_t)m;
    my = mys / (int64_t)m;
    for (i = 0; i < n; i++) {
        uint64_t dx, dy;
        if (!pts[i].inlier) continue;
        dx = bc_abs64(pts[i].x - mx);
        dy = bc_abs64(pts[i].y - my);
        if (dx > maxd) maxd = dx;
        if (dy > maxd) maxd = dy;
    }
    if (maxd < (uint64_t)BC_Q16_ONE / 4) return BC_ERR_DEGENERATE; /* all within 0.25 px */
    k = 0;
    while (((uint64_t)BC_Q16_ONE << k) < maxd) k++;
    bc_memset(S, 0, sizeof S);
    bc_memset(bs, 0, sizeof bs);
    for (i = 0; i < n; i++) {
        int64_t x, y, mo[5];
        if (!pts[i].inlier) continue;
        x = bc_rshr(((int64_t)pts[i].x - mx) * 256, k); /* Q24, |x| <= 1 */
        y = bc_rshr(((int64_t)pts[i].y - my) * 256, k);
        mo[0] = bc_rshr(x * x, 24);
        mo[1] = bc_rshr(x * y, 24);
        mo[2] = bc_rshr(y * y, 24);
        mo[3] = x;
        mo[4] = y;
        for (a = 0; a < 5; a++) {
            bs[a] += mo[a];
            for (c = a; c < 5; c++) S[a][c] += mo[a] * mo[c];
        }
    }
    for (a = 0; a < 5; a++) {
        b[a] = (bs[a] * 64) / (int64_t)m; /* Q24 sum -> Q30 mean */
        for (c = a; c < 5; c++) { M[a][c] = M[c][a] = bc_rshr(S[a][c] / (int64_t)m, 18); /* Q48 -> Q30 */ }
    }
    {
        int err = ldl_solve(M, b, 5, th);
        if (err) return err == BC_ERR_OVERFLOW ? BC_ERR_DEGENERATE : err;
    }
    A = th[0];
    B = th[1];
    C = th[2];
    D = th[3];
    E = th[4];
    /* Coefficient bounds the residual arithmetic relies on: |A|, |B|, |C| <=
     * 128 (a semi-axis below S/11: no sphere image is that thin after the
     * scaling) and |D|, |E| <= 512; beyond, the conic is refused. (Found by
     * fuzz_core: tests/fuzz/regress/core/crash-3881be70...) */
    if (bc_abs64(A) > ((uint64_t)128 << 30) || bc_abs64(B) > ((uint64_t)128 << 30) ||
        bc_abs64(C) > ((uint64_t)128 << 30) || bc_abs64(D) > ((uint64_t)512 << 30) ||
        bc_abs64(E) > ((uint64_t)512 << 30))
        return BC_ERR_NOT_ELLIPSE;
    /* Centre: [2A B; B 2C] x0 = -[D; E]. den = 4AC - B^2 (Q30). */
    TRY_MUL(A, C, 28, &t1); /* 4AC */
    TRY_MUL(B, B, 30, &t2);
    den = t1 - t2;
    if (den <= 0) return BC_ERR_NOT_ELLIPSE;
    TRY_MUL(B, E, 30, &t1);
    TRY_MUL(C, D, 29, &t2); /* 2CD */
    num = t1 - t2;
    BC_TRY(bc_div_shift(num, den, 30, &x0));
    TRY_MUL(B, D, 30, &t1);
    TRY_MUL(A, E, 29, &t2);
    num = t1 - t2;
    BC_TRY(bc_div_shift(num, den, 30, &y0));
    if (bc_abs64(x0) > 2 * (uint64_t)BC_Q30_ONE || bc_abs64(y0) > 2 * (uint64_t)BC_Q30_ONE)
        return BC_ERR_NOT_ELLIPSE;
    /* F' = 1 - (D x0 + E y0) / 2 */
    TRY_MUL(D, x0, 31, &t1);
    TRY_MUL(E, y0, 31, &t2);
    Fp = BC_Q30_ONE - t1 - t2;
    if (Fp <= 0) return BC_ERR_NOT_ELLIPSE;
    /* eigenvalues of [A B/2; B/2 C]: (A+C)/2 -+ sqrt(((A-C)/2)^2 + (B/2)^2) */
    hm = (A - C) / 2;
    hb = B / 2;
    {
        int64_t q1, q2;
        TRY_MUL(hm, hm, 30, &q1);
        TRY_MUL(hb, hb, 30, &q2);
        if (q1 + q2 < 0) return BC_ERR_OVERFLOW;
        {
            /* sqrt(v) for v in Q30: sqrt(v * 2^30) is Q30; v < 2^33 keeps v*2^30 < 2^63 */
            uint64_t v = (uint64_t)(q1 + q2);
            if (v < ((uint64_t)1 << 33))
                root = (int64_t)bc_isqrt64(v << 30);
            else
                root = (int64_t)bc_isqrt64(v) << 15;
        }
    }
    lmin = (A + C) / 2 - root;
    lmax = (A + C) / 2 + root;
    if (lmin <= 0) return BC_ERR_NOT_ELLIPSE;
    BC_TRY(bc_div_shift(Fp, lmin, 30, &a2));
    BC_TRY(bc_div_shift(Fp, lmax, 30, &b2));
    if (a2 <= 0 || b2 <= 0 || (uint64_t)a2 >= ((uint64_t)1 << 33)) return BC_ERR_NOT_ELLIPSE;
    {
        int64_t ax = (int64_t)bc_isqrt64((uint64_t)a2 << 30); /* Q30 scaled units */
        int64_t bx = (int64_t)bc_isqrt64((uint64_t)b2 << 30);
        e->a = (bc_q16_t)bc_rshr(ax * ((int64_t)1 << k), 14);
        e->b = (bc_q16_t)bc_rshr(bx * ((int64_t)1 << k), 14);
    }
    e->cx = (bc_q16_t)(mx + bc_rshr(x0 * ((int64_t)1 << k), 14));
    e->cy = (bc_q16_t)(my + bc_rshr(y0 * ((int64_t)1 << k), 14));
    {
        int32_t ang = bc_atan2_deg_q16(-B, C - A) / 2;
        if (ang <= -90 * 65536) ang += 180 * 65536;
        e->angle_deg = ang;
    }
    /* Squared Sampson distances d^2 = Q(x)^2 / |grad Q(x)|^2 in px^2, Q16,
     * in plain int64: x, y are Q24 and used while |x|, |y| < 4 (2^26; a
     * point farther than 4 S from the centre is an outlier: d^2 saturates);
     * the coefficients are taken to Q24 (|A|, |B|, |C| <= 128: <= 2^31;
     * |D|, |E| <= 512: <= 2^33), so each term of q is < 2^59 and the
     * five-term sum < 2^62. q is taken to Q24
     * and squared only when |q| < 2^31; gradients are Q24 and squared only
     * below 2^31 (|g| < 128 in scaled units). */
    if (rms || resid) {
        uint64_t ss = 0;
        int64_t A24 = bc_rshr(A, 6), B24 = bc_rshr(B, 6), C24 = bc_rshr(C, 6), D24 = bc_rshr(D, 6);
        int64_t E24 = bc_rshr(E, 6);
        int gs = 16 + 2 * k; /* shift that turns q^2/g^2 (scaled units) into px^2 Q16 */
        for (i = 0; i < n; i++) {
            int64_t x = bc_rshr(((int64_t)pts[i].x - mx) * 256, k); /* Q24 */
            int64_t y = bc_rshr(((int64_t)pts[i].y - my) * 256, k);
            int64_t d = INT32_MAX;
            if (bc_abs64(x) < ((int64_t)1 << 26) && bc_abs64(y) < ((int64_t)1 << 26)) {
                int64_t xx = bc_rshr(x * x, 24), xy = bc_rshr(x * y, 24), yy = bc_rshr(y * y, 24);
                {
                    int64_t q =
                        bc_rshr(A24 * xx + B24 * xy + C24 * yy + D24 * x + E24 * y, 24) - ((int64_t)1 << 24);
                    int64_t gx = bc_rshr(2 * A24 * x + B24 * y, 24) + D24;
                    int64_t gy = bc_rshr(B24 * x + 2 * C24 * y, 24) + E24;
                    uint64_t g2;
                    if (bc_abs64(gx) >= ((int64_t)1 << 31) || bc_abs64(gy) >= ((int64_t)1 << 31)) gx = gy = 0;
                    g2 = (uint64_t)(gx * gx) + (uint64_t)(gy * gy); /* Q48, < 2^63 */
                    if (bc_abs64(q) < ((int64_t)1 << 31) && g2 > 0) {
                        /* d^2 Q16 = q^2 (Q48) * 2^gs / g2 (Q48); g2 >> gs keeps >= 16 bits
                         * for |grad| >= 2^-4 in scaled units */
                        uint64_t q2 = (uint64_t)(q * q), gsh = g2 >> gs;
                        if (gsh > 0) {
                            uint64_t v = q2 / gsh;
                            d = v > (uint64_t)INT32_MAX ? INT32_MAX : (int64_t)v;
                        }
                    }
                }
            }
            if (resid) resid[i] = (int32_t)d;
            if (pts[i].inlier) ss += (uint64_t)d; /* d^2 <= 2^31 each, n <= 2^10 */
        }
        if (rms) *rms = (bc_q16_t)bc_isqrt64((ss / m) << 16); /* mean d^2 < 2^31 */
    }
    return BC_OK;
}

/* ---- the centre's covariance ---------------------------------------------------
 * The outline fit, linearised about a circle of centre (cx, cy): a point in the
 * unit direction (c, s) from the centre moves along its normal by
 * du c + dv s + dr, plus e1 cos 2phi + e2 sin 2phi when the fit's shape is free
 * (the ellipse: its axes and angle; the cone fit has 3 parameters, no free
 * shape). With normal errors of sigma at m_eff independent points the centre's
 * covariance is sigma^2 / m_eff times the (u, v) block of (J^T J / m)^-1 (an arc
 * gives the larger sigma across its open side). Points on the same pixel row
 * (or column) as the inlier before them reuse its pixels (rays denser than the
 * outline's pixels, at the diagonals and on small spheres): they are not
 * counted in m_eff.
 * Scaling and overflow: offsets are Q16 px (< 2^30: frames <= 8192 px); each is
 * divided by the outline's mean radius (one division a sphere) and made a unit
 * vector by Newton steps (no root or division a point); points outside 0.5-1.5
 * times that radius are skipped (not an outline of this centre). Directions
 * c, s and the harmonics are Q15 (|.| <= 1); products are Q30 and their
 * sums over <= 1024 points < 2^40, divided by m to Q30 (<= 1) for ldl_solve,
 * whose solutions (entries of the inverse, < 2^33 before ldl_solve's overflow
 * refusal) are Q30. sigma is clamped to 256 px (Q16 < 2^24), so sigma^2 is Q32
 * < 2^48; sigma^2 x inverse >> 30 goes through bc_mulshr (128-bit). A variance
 * at or above 2^62 (Q32: 2^15 px) or a refused solve (degenerate geometry)
 * saturates both sigmas at INT32_MAX with rho 0. */
int bc_center_cov(const bc_edge_pt *pts, size_t n, bc_q16_t cx, bc_q16_t cy, int free_shape, bc_q16_t sigma,
                  bc_q16_t sig[2], int32_t *rho)
{
    int64_t M[5][5], e[5], col[2][5], var[3], R, invR;
    int np = free_shape ? 5 : 3, a, c, k;
    size_t i, m = 0, meff = 0, prev = n;
    if (!pts || !sig || !rho || n > BC_MAX_EDGE_POINTS) return BC_ERR_ARG;
    sig[0] = sig[1] = INT32_MAX;
    *rho = 0;
    bc_memset(M, 0, sizeof M);
    /* the outline's mean radius R (offsets Q8 px, squares Q16 < 2^44, sums < 2^54) and 2^46 / R */
    {
        uint64_t r2 = 0;
        size_t cnt = 0;
        for (i = 0; i < n; i++) {
            int64_t dx = ((int64_t)pts[i].x - cx) / 256, dy = ((int64_t)pts[i].y - cy) / 256;
            if (!pts[i].inlier || bc_abs64(dx) >= ((int64_t)1 << 22) || bc_abs64(dy) >= ((int64_t)1 << 22))
                continue;
            r2 += (uint64_t)(dx * dx + dy * dy);
            cnt++;
        }
        if (cnt == 0) return BC_OK;
        R = (int64_t)bc_isqrt64((r2 / cnt) << 16); /* Q16 px */
        if (R < BC_Q16_ONE || bc_div_shift(1, R, 46, &invR) != BC_OK) return BC_OK;
    }
    for (i = 0; i < n; i++) {
        int64_t dx, dy, t, g = (int64_t)1 << 28, j[5] = {0, 0, 0, 0, 0};
        int it;
        if (!pts[i].inlier) continue;
        dx = (int64_t)pts[i].x - cx;
        dy = (int64_t)pts[i].y - cy;
        if (bc_abs64(dx) >= ((int64_t)1 << 30) || bc_abs64(dy) >= ((int64_t)1 << 30)) continue;
        /* (dx, dy) / R, Q30 (< 2^58 before the shift), then made a unit vector by three Newton steps
         * for 1 / sqrt(t), t = |.|^2 in Q28, g Q28 from 1: points at 0.5-1.5 R only (t 0.25-2.25, g <=
         * 2^29.1, g^2 t < 2^60, every product < 2^60) */
        j[0] = (dx * invR) >> 16;
        j[1] = (dy * invR) >> 16;
        if (bc_abs64(j[0]) > ((int64_t)3 << 29) || bc_abs64(j[1]) > ((int64_t)3 << 29)) continue;
        t = (j[0] * j[0] + j[1] * j[1]) >> 32;
        if (t < ((int64_t)1 << 26) || t > ((int64_t)9 << 26)) continue;
        for (it = 0; it < 2; it++) g = (g * (((int64_t)3 << 28) - ((t * ((g * g) >> 28)) >> 28))) >> 29;
        /* the row of J in Q15 (c, s, 1, cos 2 phi, sin 2 phi: |.| <= 1), its products Q30 */
        j[0] = (j[0] * g) >> 43;
        j[1] = (j[1] * g) >> 43;
        j[3] = (j[0] * j[0] - j[1] * j[1]) >> 15;
        j[4] = (j[0] * j[1]) >> 14;
        M[0][0] += j[0] * j[0];
        M[0][1] += j[0] * j[1];
        M[0][2] += j[0] * 32768;
        M[1][1] += j[1] * j[1];
        M[1][2] += j[1] * 32768;
        if (np == 5) {
            M[0][3] += j[0] * j[3];
            M[0][4] += j[0] * j[4];
            M[1][3] += j[1] * j[3];
            M[1][4] += j[1] * j[4];
            M[2][3] += j[3] * 32768;
            M[2][4] += j[4] * 32768;
            M[3][3] += j[3] * j[3];
            M[3][4] += j[3] * j[4];
            M[4][4] += j[4] * j[4];
        }
        m++;
        /* the same row (y on a pixel centre) or column as the inlier before */
        if (!(prev < n && ((pts[prev].y == pts[i].y && (pts[i].y & 0xFFFF) == 0) ||
                           (pts[prev].x == pts[i].x && (pts[i].x & 0xFFFF) == 0))))
            meff++;
        prev = i;
    }
    if (m < (size_t)np + 2 || meff < (size_t)np + 1) return BC_OK; /* saturated: too few to say */
    M[2][2] = (int64_t)m << 30;
    for (a = 0; a < np; a++)
        for (c = a; c < np; c++) M[c][a] = M[a][c] = M[a][c] / (int64_t)m;
    for (k = 0; k < 2; k++) {
        bc_memset(e, 0, sizeof e);
        e[k] = BC_Q30_ONE;
        if (ldl_solve(M, e, np, col[k]) != BC_OK) return BC_OK; /* degenerate arc: saturated */
    }
    {
        int64_t s = sigma > ((int32_t)1 << 24) ? ((int64_t)1 << 24) : sigma < 0 ? 0 : sigma, s2 = s * s;
        const int64_t x[3] = {col[0][0], col[0][1], col[1][1]};
        for (k = 0; k < 3; k++) {
            if (bc_mulshr(s2, x[k], 30, &var[k]) != BC_OK) return BC_OK;
            var[k] /= (int64_t)meff; /* Q32 px^2 */
        }
        if (var[0] < 0 || var[2] < 0 || var[0] >= ((int64_t)1 << 62) || var[2] >= ((int64_t)1 << 62))
            return BC_OK;
        {
            uint64_t su = bc_isqrt64((uint64_t)var[0]), sv = bc_isqrt64((uint64_t)var[2]); /* Q16, < 2^31 */
            int64_t r = 0;
            if (su > 0 && sv > 0 && bc_div_shift(var[1], (int64_t)(su * sv), 30, &r) != BC_OK) r = 0;
            if (r > BC_Q30_ONE) r = BC_Q30_ONE;
            if (r < -BC_Q30_ONE) r = -BC_Q30_ONE;
            sig[0] = su > (uint64_t)INT32_MAX ? INT32_MAX : (bc_q16_t)su;
            sig[1] = sv > (uint64_t)INT32_MAX ? INT32_MAX : (bc_q16_t)sv;
            *rho = (int32_t)r;
        }
    }
    return BC_OK;
}

/* ---- lens model ------------------------------------------------------------
 * Normalised coordinates are Q30 with |x|, |y| <= 1.5 (field angle < 56 deg per axis).
 * r^2 < 4.5, so r^2 r^4 terms stay below 2^37 in Q30. Coefficients are Q28,
 * promoted to Q30 by << 2 before use. */
static int distort_norm(const bc_camera *c, int64_t x, int64_t y, int64_t *xd, int64_t *yd)
{
    int64_t r2, r4, r6, rad, k1 = (int64_t)c->dist[0] * 4, k2 = (int64_t)c->dist[1] * 4;
    int64_t p1 = (int64_t)c->dist[2] * 4, p2 = (int64_t)c->dist[3] * 4, k3 = (int64_t)c->dist[4] * 4;
    int64_t xx, yy, xy, t1, t2, t3, dx, dy;
    TRY_MUL(x, x, 30, &xx);
    TRY_MUL(y, y, 30, &yy);
    TRY_MUL(x, y, 30, &xy);
    r2 = xx + yy;
    TRY_MUL(r2, r2, 30, &r4);
    TRY_MUL(r4, r2, 30, &r6);
    TRY_MUL(k1, r2, 30, &t1);
    TRY_MUL(k2, r4, 30, &t2);
    TRY_MUL(k3, r6, 30, &t3);
    rad = BC_Q30_ONE + t1 + t2 + t3;
    TRY_MUL(p1, xy, 29, &t1);
    TRY_MUL(p2, r2 + 2 * xx, 30, &t2);
    dx = t1 + t2;
    TRY_MUL(p1, r2 + 2 * yy, 30, &t1);
    TRY_MUL(p2, xy, 29, &t2);
    dy = t1 + t2;
    TRY_MUL(x, rad, 30, &t1);
    TRY_MUL(y, rad, 30, &t2);
    *xd = t1 + dx;
    *yd = t2 + dy;
    return BC_OK;
}

int bc_camera_has_distortion(const bc_camera *c)
{
    return c->dist[0] || c->dist[1] || c->dist[2] || c->dist[3] || c->dist[4];
}

#define NORM_LIMIT ((int64_t)3 * BC_Q30_ONE / 2)

int bc_undistort_q30(const bc_camera *c, bc_q16_t u, bc_q16_t v, bc_q30_t *xo, bc_q30_t *yo)
{
    int64_t xd, yd, x, y;
    int it;
    BC_TRY(bc_div_shift((int64_t)u - c->cx, c->fx, 30, &xd));
    BC_TRY(bc_div_shift((int64_t)v - c->cy, c->fy, 30, &yd));
    if (xd > NORM_LIMIT || xd < -NORM_LIMIT || yd > NORM_LIMIT || yd < -NORM_LIMIT) return BC_ERR_OVERFLOW;
    x = xd;
    y = yd;
    if (bc_camera_has_distortion(c)) {
        /* Fixed-point iteration x <- x - (distort(x) - xd): converges for
         * |d distortion / dx| < 1, i.e. every lens OpenCV itself inverts. */
        for (it = 0; it < 20; it++) {
            int64_t fx, fy, ex, ey;
            BC_TRY(distort_norm(c, x, y, &fx, &fy));
            ex = fx - xd;
            ey = fy - yd;
            x -= ex;
            y -= ey;
            if (x > NORM_LIMIT || x < -NORM_LIMIT || y > NORM_LIMIT || y < -NORM_LIMIT)
                return BC_ERR_NO_CONVERGE;
            if (bc_abs64(ex) <= 1 && bc_abs64(ey) <= 1) break;
        }
    }
    *xo = x;
    *yo = y;
    return BC_OK;
}

int bc_distort_q30(const bc_camera *c, bc_q30_t x, bc_q30_t y, bc_q16_t *u, bc_q16_t *v)
{
    int64_t xd = x, yd = y, t;
    if (x > NORM_LIMIT || x < -NORM_LIMIT || y > NORM_LIMIT || y < -NORM_LIMIT) return BC_ERR_OVERFLOW;
    if (bc_camera_has_distortion(c)) BC_TRY(distort_norm(c, x, y, &xd, &yd));
    TRY_MUL(xd, c->fx, 30, &t);
    *u = (bc_q16_t)(t + c->cx);
    TRY_MUL(yd, c->fy, 30, &t);
    *v = (bc_q16_t)(t + c->cy);
    return BC_OK;
}

/* ---- cone ---------------------------------------------------------------------
 * Rays (x, y, 1) / n with n = sqrt(1 + x^2 + y^2) satisfy p x + q y + s = n
 * for w = (p, q, s) = d / cos(alpha). Centred on the means, (p, q) is a 2x2
 * least-squares solve of (n - mean n) on (x - mean x, y - mean y), and
 * s = mean n - p mean x - q mean y. x, y, n are Q30 (|x|, |y| <= 1.5,
 * n < 2.2); deviations are scaled by 2^-sh so that |dev| < 2^24 and the
 * sums of their products over n <= 1024 points stay < 2^59. */
/* sqrt(1 + x^2 + y^2) in Q30 for |x|, |y| <= 1.5: the Q60 radicand is
 * < 5.5 * 2^60 < 2^63. */
static int64_t ray_norm(int64_t x, int64_t y)
{
    return (int64_t)bc_isqrt64((uint64_t)(x * x) + (uint64_t)(y * y) + ((uint64_t)1 << 60));
}

/* Over 80 lines for the same reason as bc_fit_ellipse: one set of Q30 sums and their stated bounds. */
int bc_cone_fit(const bc_q30_t *xs, const bc_q30_t *ys, bc_q30_t *nn, size_t n, bc_q30_t *xc, bc_q30_t *yc,
                bc_q30_t *sin_alpha, bc_q30_t wdir[3])
{
    int64_t sx = 0, sy = 0, sn = 0, mx, my, mn, p, q, s, det, t1, t2, num;
    int64_t Sxx = 0, Sxy = 0, Syy = 0, Sxn = 0, Syn = 0;
    uint64_t maxd = 0;
    size_t i;
    int sh;
    if (n < 5) return BC_ERR_TOO_FEW;
    if (n > BC_MAX_EDGE_POINTS) return BC_ERR_BOUNDS;
    for (i = 0; i < n; i++) {
        if (xs[i] > NORM_LIMIT || xs[i] < -NORM_LIMIT || ys[i] > NORM_LIMIT || ys[i] < -NORM_LIMIT)
            return BC_ERR_OVERFLOW;
        sx += xs[i];
        sy += ys[i];
        nn[i] = ray_norm(xs[i], ys[i]);
        sn += nn[i];
    }
    mx = sx / (int64_t)n;
    my = sy / (int64_t)n;
    mn = sn / (int64_t)n;
    for (i = 0; i < n; i++) {
        uint64_t a = bc_abs64(xs[i] - mx), b = bc_abs64(ys[i] - my), c = bc_abs64(nn[i] - mn);
        if (a > maxd) maxd = a;
        if (b > maxd) maxd = b;
        if (c > maxd) maxd = c;
    }
    if (maxd == 0) return BC_ERR_DEGENERATE;
    sh = bc_shift_to_fit(maxd, 24);
    for (i = 0; i < n; i++) {
        int64_t dx = bc_rshr(xs[i] - mx, sh), dy = bc_rshr(ys[i] - my, sh), dn = bc_rshr(nn[i] - mn, sh);
        Sxx += dx * dx;
        Sxy += dx * dy;
        Syy += dy * dy;
        Sxn += dx * dn;
        Syn += dy * dn;
    }
    TRY_MUL(Sxx, Syy, 62, &t1);
    TRY_MUL(Sxy, Sxy, 62, &t2);
    det = t1 - t2;
    if (det <= 0 || det < (t1 >> 20)) return BC_ERR_DEGENERATE;
    TRY_MUL(Sxn, Syy, 62, &t1);
    TRY_MUL(Sxy, Syn, 62, &t2);
    num = t1 - t2;
    BC_TRY(bc_div_shift(num, det, 30, &p));
    TRY_MUL(Syn, Sxx, 62, &t1);
    TRY_MUL(Sxy, Sxn, 62, &t2);
    num = t1 - t2;
    BC_TRY(bc_div_shift(num, det, 30, &q));
    TRY_MUL(p, mx, 30, &t1);
    TRY_MUL(q, my, 30, &t2);
    s = mn - t1 - t2;
    if (s <= 0) return BC_ERR_DEGENERATE;
    BC_TRY(bc_div_shift(p, s, 30, xc));
    BC_TRY(bc_div_shift(q, s, 30, yc));
    /* A sphere's cone has w = (p, q, s) = dir / cos(alpha); the rays reach at
     * most atan(1.5 sqrt 2) = 65 deg off axis, so a visible cone has
     * |p|, |q|, |s| < 1 / cos(65 deg) < 2.4. Outlines that fit a wider cone
     * (or none: det near the limit above) are refused here, before the
     * squares: found by fuzz_core, p ~ 2^31.4 overflowed the sum below. */
    if (bc_abs64(p) >= ((uint64_t)4 << 30) || bc_abs64(q) >= ((uint64_t)4 << 30) ||
        bc_abs64(s) >= ((uint64_t)4 << 30))
        return BC_ERR_DEGENERATE;
    {
        /* |w|^2 in Q56: |p|, |q|, |s| < 4 (checked above) so each square is
         * < 2^60 and the sum < 3 * 2^60. */
        int64_t w2, pp, qq, ss2, s2, wn;
        TRY_MUL(p, p, 4, &pp);
        TRY_MUL(q, q, 4, &qq);
        TRY_MUL(s, s, 4, &ss2);
        w2 = pp + qq + ss2;
        if (w2 <= ((int64_t)1 << 56)) return BC_ERR_DEGENERATE;     /* not a cone: |w| <= 1 */
        BC_TRY(bc_div_shift(w2 - ((int64_t)1 << 56), w2, 60, &s2)); /* sin^2 alpha, Q60 */
        if (sin_alpha) *sin_alpha = (int64_t)bc_isqrt64((uint64_t)s2);
        wn = (int64_t)bc_isqrt64((uint64_t)w2); /* |w|, Q28 */
        if (wdir) {
            BC_TRY(bc_div_shift(p, wn, 28, &wdir[0]));
            BC_TRY(bc_div_shift(q, wn, 28, &wdir[1]));
            BC_TRY(bc_div_shift(s, wn, 28, &wdir[2]));
        }
    }
    return BC_OK;
}

/* ---- seed polynomial --------------------------------------------------------
 * du = |u_d - u0| / 1024 px as Q20 (< 2^23 for frames <= 8192 px, 0.001 px
 * resolution); du^2 and |du dv| are taken back to Q20 (< 2^26); each term
 * coefficient (Q16, < 2^31) * monomial is Q36 (< 2^57) and the six-term
 * sum is < 2^60. */
int bc_poly_correct(const bc_poly *p, bc_q16_t ud, bc_q16_t vd, bc_q16_t *u, bc_q16_t *v)
{
    int64_t du = (int64_t)ud - p->u0, dv = (int64_t)vd - p->v0;
    int64_t au = (int64_t)((bc_abs64(du) + 32) >> 6),
            av = (int64_t)((bc_abs64(dv) + 32) >> 6); /* Q20 of 1024 px */
    int64_t mo[6], su = 0, sv = 0;
    int i;
    mo[0] = bc_rshr(au * au, 20);
    mo[1] = bc_rshr(au * av, 20);
    mo[2] = bc_rshr(av * av, 20);
    mo[3] = au;
    mo[4] = av;
    mo[5] = (int64_t)1 << 20;
    for (i = 0; i < 6; i++) {
        su += (int64_t)p->a[i] * mo[i];
        sv += (int64_t)p->b[i] * mo[i];
    }
    su = bc_rshr(su, 20);
    sv = bc_rshr(sv, 20);
    /* Table 1: the correction points away from u0 where du > 0 ... */
    *u = (bc_q16_t)(ud + (du >= 0 ? su : -su));
    *v = (bc_q16_t)(vd + (dv >= 0 ? sv : -sv));
    return BC_OK;
}
