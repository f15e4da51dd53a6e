#include "ballcal/bc_pblock.h"

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_le.h"

int bc_pblock_encode(const bc_params *p, uint32_t seq, uint8_t *b, size_t cap)
{
    size_t o = 0;
    int i;
    if (!p || !b) return BC_ERR_ARG;
    if (cap < BC_PBLOCK_SIZE) return BC_ERR_WORKSPACE;
    BC_TRY(bc_params_check(p));
    bc_le_put32(b, &o, BC_PBLOCK_MAGIC);
    bc_le_put16(b, &o, BC_PBLOCK_VERSION);
    bc_le_put16(b, &o, BC_PBLOCK_PAYLOAD_V1);
    bc_le_put32(b, &o, seq);
    b[o++] = p->det.polarity;
    b[o++] = 0;
    bc_le_put16(b, &o, p->det.threshold);
    bc_le_put16(b, &o, p->det.min_contrast);
    bc_le_put16(b, &o, p->det.min_radius_px);
    bc_le_put16(b, &o, p->det.max_radius_px);
    for (i = 0; i < 4; i++) bc_le_put16(b, &o, p->det.roi[i]);
    b[o++] = p->correction;
    b[o++] = p->has_camera;
    b[o++] = p->has_poly;
    b[o++] = 0;
    bc_le_put32(b, &o, (uint32_t)p->cam.fx);
    bc_le_put32(b, &o, (uint32_t)p->cam.fy);
    bc_le_put32(b, &o, (uint32_t)p->cam.cx);
    bc_le_put32(b, &o, (uint32_t)p->cam.cy);
    for (i = 0; i < 5; i++) bc_le_put32(b, &o, (uint32_t)p->cam.dist[i]);
    bc_le_put32(b, &o, (uint32_t)p->poly.u0);
    bc_le_put32(b, &o, (uint32_t)p->poly.v0);
    for (i = 0; i < 6; i++) bc_le_put32(b, &o, (uint32_t)p->poly.a[i]);
    for (i = 0; i < 6; i++) bc_le_put32(b, &o, (uint32_t)p->poly.b[i]);
    bc_le_put32(b, &o, (uint32_t)p->radius_mm);
    bc_le_put32(b, &o, bc_crc32(0, b, o));
    return o == BC_PBLOCK_SIZE ? BC_OK : BC_ERR_FORMAT;
}

int bc_pblock_decode(const uint8_t *b, size_t n, bc_params *out, uint32_t *seq)
{
    size_t o = 0;
    uint32_t ver, len, crc;
    bc_params p;
    int i;
    if (!b || !out) return BC_ERR_ARG;
    if (n < BC_PBLOCK_HEADER) return BC_ERR_FORMAT;
    if (bc_le_get32(b, &o) != BC_PBLOCK_MAGIC) return BC_ERR_FORMAT;
    ver = bc_le_get16(b, &o);
    len = bc_le_get16(b, &o);
    if (ver != BC_PBLOCK_VERSION) return BC_ERR_VERSION;
    if (len != BC_PBLOCK_PAYLOAD_V1 || n < BC_PBLOCK_HEADER + len + 4u) return BC_ERR_FORMAT;
    {
        size_t c = BC_PBLOCK_HEADER + len;
        crc = bc_le_get32(b, &c);
        if (crc != bc_crc32(0, b, BC_PBLOCK_HEADER + len)) return BC_ERR_CRC;
    }
    if (seq)
        *seq = bc_le_get32(b, &o);
    else
        (void)bc_le_get32(b, &o);
    bc_params_default(&p);
    p.det.polarity = b[o];
    o += 2;
    p.det.threshold = (uint16_t)bc_le_get16(b, &o);
    p.det.min_contrast = (uint16_t)bc_le_get16(b, &o);
    p.det.min_radius_px = (uint16_t)bc_le_get16(b, &o);
    p.det.max_radius_px = (uint16_t)bc_le_get16(b, &o);
    for (i = 0; i < 4; i++) p.det.roi[i] = (uint16_t)bc_le_get16(b, &o);
    p.correction = b[o];
    p.has_camera = b[o + 1];
    p.has_poly = b[o + 2];
    if (b[o + 3] != 0 || p.has_camera > 1 || p.has_poly > 1) return BC_ERR_FORMAT;
    o += 4;
    p.cam.fx = bc_le_s32(bc_le_get32(b, &o));
    p.cam.fy = bc_le_s32(bc_le_get32(b, &o));
    p.cam.cx = bc_le_s32(bc_le_get32(b, &o));
    p.cam.cy = bc_le_s32(bc_le_get32(b, &o));
    for (i = 0; i < 5; i++) p.cam.dist[i] = bc_le_s32(bc_le_get32(b, &o));
    p.poly.u0 = bc_le_s32(bc_le_get32(b, &o));
    p.poly.v0 = bc_le_s32(bc_le_get32(b, &o));
    for (i = 0; i < 6; i++) p.poly.a[i] = bc_le_s32(bc_le_get32(b, &o));
    for (i = 0; i < 6; i++) p.poly.b[i] = bc_le_s32(bc_le_get32(b, &o));
    p.radius_mm = bc_le_s32(bc_le_get32(b, &o));
    BC_TRY(bc_params_check(&p)); /* a valid CRC over out-of-range values is refused */
    *out = p;
    return BC_OK;
}
