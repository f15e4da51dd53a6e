/* libFuzzer harness: the board's link decoder and command handler
 * (firmware/fw.c) on arbitrary bytes from the host, with the sim board's
 * sensor, flash and trigger lines. The input is cut into reads at the bytes
 * the first byte selects; after every read the board must still hold a valid
 * parameter set, and never answer with a malformed frame. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fw.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_sensor.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

typedef struct io {
    const uint8_t *in;
    size_t n, pos, chunk;
    bc_link_decoder host; /* decodes what the board answers */
} io;

static int l_read(void *ctx, uint8_t *buf, uint32_t cap, uint32_t t)
{
    io *x = ctx;
    size_t n = x->n - x->pos;
    (void)t;
    if (n > x->chunk) n = x->chunk;
    if (n > cap) n = cap;
    memcpy(buf, x->in + x->pos, n);
    x->pos += n;
    return (int)n;
}
static int l_write(void *ctx, const uint8_t *buf, uint32_t n, uint32_t t)
{
    io *x = ctx;
    uint32_t i;
    bc_link_frame f;
    (void)t;
    for (i = 0; i < n; i++) {
        int r = bc_link_feed(&x->host, buf[i], &f);
        if (r < 0) abort(); /* the board's own frames always decode */
        while (r > 0) r = bc_link_poll(&x->host, &f);
    }
    return (int)n;
}
static const bc_link_ops ops = {l_read, l_write};
static uint64_t now_fn(void *ctx)
{
    return (*(uint64_t *)ctx) += 10;
}
static const bc_clock_ops clk = {now_fn};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static sim_scene scene;
    static sim_sensor sen;
    static sim_gpio gpio;
    static sim_flash sf;
    static uint8_t mem[64 * 1024];
    static bc_workspace ws;
    static bc_result res;
    static bc_fw fw;
    static uint64_t now;
    static int ready;
    bc_board b;
    bc_flash fl;
    io x;
    if (size < 1) return 0;
    if (!ready) { /* the scene and its render are kept across inputs */
        memset(&scene, 0, sizeof scene);
        bcr_scene_default(&scene.base);
        scene.base.cam.width = 64;
        scene.base.cam.height = 48;
        scene.base.cam.fx = scene.base.cam.fy = 300;
        scene.base.cam.cx = 31.5;
        scene.base.cam.cy = 23.5;
        scene.base.ss = 2;
        scene.base.s[0].c[2] = 300;
        scene.base.s[0].r = 12;
        scene.base.nspheres = 1;
        scene.npos = 1;
        sim_sensor_init(&sen, &scene);
        ready = 1;
    }
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, sizeof mem, 4096, 256);
    fl = sim_flash_dev(&sf);
    sim_gpio_init(&gpio, &clk, &now, 0, 0);
    memset(&b, 0, sizeof b);
    b.name = "fuzz";
    b.sensor = &sim_sensor_ops;
    b.sensor_ctx = &sen;
    b.clock = &clk;
    b.clock_ctx = &now;
    b.flash = &fl;
    b.trigger = &sim_trigger_ops;
    b.trigger_ctx = &gpio;
    b.link = &ops;
    b.link_ctx = &x;
    b.width = sen.width;
    b.height = sen.height;
    b.bits = sen.bits;
    memset(&x, 0, sizeof x);
    x.in = data + 1;
    x.n = size - 1;
    x.chunk = 1u + data[0] % 64u;
    bc_link_decoder_init(&x.host);
    memset(&fw, 0, sizeof fw);
    if (bc_fw_init(&fw, &b, &ws, &res) != BC_OK) abort();
    while (x.pos < x.n) {
        if (bc_fw_step(&fw, 0, 0) != BC_OK) abort();
        if (bc_params_check(&fw.store.params) != BC_OK) abort();
    }
    (void)bc_fw_step(&fw, 0, 0); /* an idle read: partial frames dropped */
    bc_fw_shutdown(&fw);
    return 0;
}
