#include "ballcal/bc_record.h"

#include "ballcal/bc_error.h"
#include "ballcal/bc_le.h"

#define N_AT 21u /* the header's byte of n: after seq 4, ts 8, proc 4, status 2, correction, part, nparts */

/* Q16 px into 16 bits, saturating (0 .. 0xFFFF = 1 px). */
static uint32_t sat16(int32_t v)
{
    return v < 0 ? 0u : v > 0xFFFF ? 0xFFFFu : (uint32_t)v;
}

int bc_result_encode(uint8_t *out, size_t cap, uint32_t frame_seq, uint64_t ts_us, uint32_t proc_us,
                     int status, uint32_t param_seq, const bc_result *r, uint32_t part)
{
    uint32_t total = (r && !status) ? r->count : 0u;
    uint32_t nparts = total ? (total + BC_RESULT_PER_FRAME - 1u) / BC_RESULT_PER_FRAME : 1u;
    uint32_t first = part * BC_RESULT_PER_FRAME, n, k;
    size_t o = 0;
    if (part >= nparts) return BC_ERR_ARG;
    n = total - first < BC_RESULT_PER_FRAME ? total - first : BC_RESULT_PER_FRAME;
    if (total == 0) n = 0;
    if (cap < BC_RESULT_HEADER + (size_t)n * BC_RESULT_RECORD) return BC_ERR_WORKSPACE;
    bc_le_put32(out, &o, frame_seq);
    bc_le_put64(out, &o, ts_us);
    bc_le_put32(out, &o, proc_us);
    bc_le_put16(out, &o, (uint32_t)(status & 0xFFFF));
    out[o++] = (uint8_t)(n ? r->s[first].correction : 0u);
    out[o++] = (uint8_t)part;
    out[o++] = (uint8_t)nparts;
    out[o++] = (uint8_t)n;
    bc_le_put16(out, &o, total);
    bc_le_put32(out, &o, param_seq);
    for (k = 0; k < n; k++) {
        const bc_sphere *s = &r->s[first + k];
        bc_le_put32(out, &o, (uint32_t)s->u);
        bc_le_put32(out, &o, (uint32_t)s->v);
        bc_le_put32(out, &o, (uint32_t)s->ellipse.cx);
        bc_le_put32(out, &o, (uint32_t)s->ellipse.cy);
        bc_le_put32(out, &o, s->flags);
        bc_le_put16(out, &o, sat16(s->fit_rms_px));
        bc_le_put16(out, &o, s->edge_points);
        bc_le_put16(out, &o, s->arc_deg);
        bc_le_put16(out, &o, s->contrast);
        bc_le_put16(out, &o, sat16(s->center_sigma[0]));
        bc_le_put16(out, &o, sat16(s->center_sigma[1]));
        {
            /* Q30 -> Q15, |rho| <= 1 (1.0 would be 32768: clamped to 32767) */
            int32_t rq = s->center_rho / 32768;
            rq = rq > 32767 ? 32767 : rq < -32767 ? -32767 : rq;
            bc_le_put16(out, &o, (uint32_t)rq & 0xFFFFu);
        }
        out[o++] = s->polarity;
        out[o++] = 0u; /* reserved */
    }
    return (int)o;
}

int bc_result_decode_head(const uint8_t *p, size_t n, bc_result_head *h)
{
    size_t o = 0;
    uint32_t st;
    if (!p || !h || n < BC_RESULT_HEADER) return BC_ERR_FORMAT;
    h->frame_seq = bc_le_get32(p, &o);
    h->ts_us = bc_le_get64(p, &o);
    h->proc_us = bc_le_get32(p, &o);
    st = bc_le_get16(p, &o);
    h->status = bc_le_s16(st);
    h->correction = p[o++];
    h->part = p[o++];
    h->nparts = p[o++];
    h->n = p[o++];
    h->total = (uint16_t)bc_le_get16(p, &o);
    h->param_seq = bc_le_get32(p, &o);
    if (n < BC_RESULT_HEADER + (size_t)h->n * BC_RESULT_RECORD) return BC_ERR_FORMAT;
    return BC_OK;
}

int bc_result_decode_rec(const uint8_t *p, size_t n, uint32_t k, bc_result_rec *s)
{
    size_t o = BC_RESULT_HEADER + (size_t)k * BC_RESULT_RECORD;
    if (!p || !s || n < BC_RESULT_HEADER || k >= p[N_AT] || n < o + BC_RESULT_RECORD) return BC_ERR_ARG;
    s->u = bc_le_s32(bc_le_get32(p, &o));
    s->v = bc_le_s32(bc_le_get32(p, &o));
    s->ecx = bc_le_s32(bc_le_get32(p, &o));
    s->ecy = bc_le_s32(bc_le_get32(p, &o));
    s->flags = bc_le_get32(p, &o);
    s->fit_rms_q16 = (uint16_t)bc_le_get16(p, &o);
    s->edge_points = (uint16_t)bc_le_get16(p, &o);
    s->arc_deg = (uint16_t)bc_le_get16(p, &o);
    s->contrast = (uint16_t)bc_le_get16(p, &o);
    s->sigma_u_q16 = (uint16_t)bc_le_get16(p, &o);
    s->sigma_v_q16 = (uint16_t)bc_le_get16(p, &o);
    s->rho_q15 = (int16_t)bc_le_s16(bc_le_get16(p, &o));
    s->polarity = p[o];
    return BC_OK;
}
