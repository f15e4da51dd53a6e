#include "sim_sensor.h"

#include <stdlib.h>
#include <string.h>

void sim_sensor_init(sim_sensor *s, const sim_scene *scene)
{
    memset(s, 0, sizeof *s);
    s->scene = scene;
    s->width = (uint32_t)scene->base.cam.width;
    s->height = (uint32_t)scene->base.cam.height;
    s->bits = (uint8_t)scene->base.bits;
}

void sim_sensor_fault(sim_sensor *s, int fault, int count)
{
    s->fault = fault;
    s->fault_count = count;
}

static size_t npx(const sim_sensor *s)
{
    return (size_t)s->width * s->height;
}

static int s_open(void *ctx)
{
    sim_sensor *s = ctx;
    if (s->open) return BC_OK;
    s->px = malloc(npx(s) * sizeof *s->px);
    s->work = malloc(2 * npx(s) * sizeof *s->work);
    s->buf = malloc(npx(s) * 2);
    s->ncache = s->scene->staged ? s->scene->npos : 1;
    if (!s->cache) s->cache = calloc((size_t)s->ncache, sizeof *s->cache);
    if (!s->gtab) {
        s->gtab = malloc(sizeof *s->gtab << SIM_GAUSS_BITS);
        if (s->gtab) bcr_gauss_table(s->gtab, 1u << SIM_GAUSS_BITS, s->scene->base.seed + 17u);
    }
    if (!s->px || !s->work || !s->buf || !s->cache || !s->gtab) return BC_ERR_IO;
    s->open = 1;
    return BC_OK;
}

static int s_set_format(void *ctx, uint32_t w, uint32_t h, uint8_t bits)
{
    sim_sensor *s = ctx;
    /* The sim camera has one native format, the scene's (as a fixed sensor). */
    if (w != s->width || h != s->height || bits != s->bits) return BC_ERR_FORMAT;
    return BC_OK;
}

static int s_start(void *ctx)
{
    sim_sensor *s = ctx;
    if (!s->open) return BC_ERR_ARG;
    s->started = 1;
    s->frame = 0;
    s->busy = 0;
    return BC_OK;
}

static const float *clean(sim_sensor *s, int k)
{
    size_t i, n = npx(s);
    if (!s->cache[k]) {
        float *c = malloc(n * sizeof *c);
        if (!c) return NULL;
        if (bcr_render_clean(&s->cur, s->work)) {
            free(c);
            return NULL;
        }
        for (i = 0; i < n; i++) c[i] = (float)s->work[i];
        s->cache[k] = c;
        s->renders++;
    }
    return s->cache[k];
}

int sim_sensor_prewarm(sim_sensor *s)
{
    int k;
    BC_TRY(s_open(s));
    for (k = 0; k < s->ncache; k++) {
        sim_scene_at(s->scene, k, &s->cur);
        if (!clean(s, k)) return BC_ERR_IO;
    }
    return BC_OK;
}

static int s_dequeue(void *ctx, bc_frame *f, uint32_t *seq, uint64_t *ts, uint32_t timeout_ms)
{
    sim_sensor *s = ctx;
    int k, fault = SIM_FAULT_NONE;
    size_t j, n = npx(s);
    const float *c;
    (void)timeout_ms;
    if (!s->started) return BC_ERR_ARG;
    if (s->busy) return BC_ERR_BUSY;
    if (s->fault_count > 0) {
        fault = s->fault;
        s->fault_count--;
    }
    if (fault == SIM_FAULT_TIMEOUT) return BC_ERR_TIMEOUT;
    if (fault == SIM_FAULT_SEQ_SKIP) s->seq++;
    k = (int)(s->frame % (uint32_t)s->ncache);
    sim_scene_at(s->scene, k, &s->cur);
    s->cur.seed = s->scene->base.seed * 1000003u + s->noise_ctr++;
    c = clean(s, k);
    if (!c) return BC_ERR_IO;
    bcr_quantise_table(&s->cur, c, s->px, s->cur.seed, s->gtab, SIM_GAUSS_BITS);
    if (fault == SIM_FAULT_BLANK || fault == SIM_FAULT_SATURATED) {
        uint32_t full = (1u << s->bits) - 1u;
        uint16_t v = (uint16_t)(fault == SIM_FAULT_BLANK ? (uint32_t)s->cur.bg : full);
        for (j = 0; j < n; j++) s->px[j] = v;
    }
    if (s->bits == 8)
        for (j = 0; j < n; j++) s->buf[j] = (uint8_t)s->px[j];
    else
        memcpy(s->buf, s->px, n * 2);
    f->data = s->buf;
    f->width = s->width;
    f->height = fault == SIM_FAULT_HALF ? s->height / 2u : s->height;
    f->bits = fault == SIM_FAULT_FORMAT ? (uint8_t)(s->bits == 8 ? 16 : 8) : s->bits;
    f->stride = s->width * (s->bits > 8 ? 2u : 1u);
    if (fault == SIM_FAULT_FORMAT && s->bits == 8)
        f->width = s->width / 2u; /* the same bytes, read as 16 bit */
    if (fault == SIM_FAULT_SHORT_BUF) {
        /* A driver that filled fewer bytes than width x height: what a robust
         * V4L2 backend reports as a refused frame (bytesused < sizeimage). */
        s->frame++;
        s->seq++;
        return BC_ERR_FORMAT;
    }
    *seq = s->seq++;
    *ts = 0;
    s->frame++;
    s->busy = 1;
    return BC_OK;
}

static int s_requeue(void *ctx, const bc_frame *f)
{
    sim_sensor *s = ctx;
    if (!s->busy || f->data != s->buf) return BC_ERR_ARG;
    s->busy = 0;
    return BC_OK;
}

static int s_stop(void *ctx)
{
    sim_sensor *s = ctx;
    s->started = 0;
    s->busy = 0;
    return BC_OK;
}

void sim_sensor_free(sim_sensor *s)
{
    int k;
    if (s->cache)
        for (k = 0; k < s->ncache; k++) free(s->cache[k]);
    free(s->cache);
    free(s->gtab);
    s->gtab = NULL;
    free(s->px);
    free(s->work);
    free(s->buf);
    s->cache = NULL;
    s->px = NULL;
    s->work = NULL;
    s->buf = NULL;
    s->open = 0;
}

const bc_sensor_ops sim_sensor_ops = {s_open, s_set_format, s_start, s_dequeue, s_requeue, s_stop};
