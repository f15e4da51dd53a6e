/*
 * The HAL's contract (tests/firmware/hal_contract.h) on the sim board's drivers: its flash as RAM (NOR
 * geometry) and as a file (`ballcal-fw --flash`, NOR and eMMC geometries), its sensor (triggered), its
 * trigger lines, its link (a Unix socket), and the Linux clock the sim and the CM4 boards share.
 * tests/cm4/test_cm4.c runs the same checks on the CM4's flash drivers (eMMC, NAND with a bad block) under
 * qemu-aarch64.
 */
#include "bc_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "fw_linux.h"
#include "hal_contract.h"
#include "sim_flash.h"
#include "sim_gpio.h"
#include "sim_link.h"
#include "sim_sensor.h"

static hal_contract_buf w;

static void expect_kept(const char *why)
{
    if (why) fail_msg("%s", why);
}

static void test_sim_flash_ram(void **state)
{
    static uint8_t mem[64 * 1024];
    sim_flash s;
    bc_flash f;
    (void)state;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&s, mem, sizeof mem, 4096, 256);
    f = sim_flash_dev(&s);
    expect_kept(hal_flash_contract(&f, &w));
}

static void test_sim_flash_file(void **state)
{
    static uint8_t mem[64 * 1024];
    const uint32_t geometry[2][2] = {{4096, 256}, {512, 512}}; /* NOR; eMMC */
    int g;
    (void)state;
    for (g = 0; g < 2; g++) {
        char path[64];
        sim_flash s;
        bc_flash f;
        int created = 0;
        snprintf(path, sizeof path, "build/test/hal_flash%d.bin", g);
        unlink(path);
        assert_int_equal(
            sim_flash_open_file(&s, mem, path, sizeof mem, geometry[g][0], geometry[g][1], &created), 0);
        assert_int_equal(created, 1);
        f = sim_flash_dev(&s);
        expect_kept(hal_flash_contract(&f, &w));
        sim_flash_close(&s);
        unlink(path);
    }
}

/* The checks catch what they claim to: a driver that ignores the alignment of an erase is named. */
static int lax_erase(void *ctx, uint32_t off, uint32_t n)
{
    sim_flash *s = ctx;
    memset(s->mem + off, 0xFF, n <= s->size - off ? n : s->size - off);
    return BC_OK;
}

static void test_contract_names_a_lax_driver(void **state)
{
    static uint8_t mem[16 * 1024];
    sim_flash s;
    bc_flash f;
    bc_flash_ops ops = sim_flash_ops;
    const char *why;
    (void)state;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&s, mem, sizeof mem, 4096, 256);
    f = sim_flash_dev(&s);
    ops.erase = lax_erase;
    f.ops = &ops;
    why = hal_flash_contract(&f, &w);
    assert_non_null(why);
    print_message("      a lax erase: %s\n", why);
    assert_non_null(strstr(why, "erase"));
}

/* The sim sensor in triggered mode: each exposure the camera's trigger input makes is a frame. */
typedef struct {
    sim_sensor *sen;
    uint64_t t_us;
} expose_ctx;
static void expose_next(void *ctx)
{
    expose_ctx *e = ctx;
    e->t_us += 10000;
    sim_sensor_expose(e->sen, e->t_us);
}

static void test_sim_sensor(void **state)
{
    static sim_scene scene;
    static sim_sensor sen;
    expose_ctx e;
    bc_sensor s;
    bcr_scene *b = &scene.base;
    (void)state;
    memset(&scene, 0, sizeof scene);
    bcr_scene_default(b);
    b->cam.width = 160;
    b->cam.height = 120;
    b->cam.fx = b->cam.fy = 600;
    b->cam.cx = 79.5;
    b->cam.cy = 59.5;
    b->s[0].c[2] = 300;
    b->s[0].r = 15;
    b->nspheres = 1;
    scene.R[0] = scene.R[4] = scene.R[8] = 1;
    scene.npos = 1;
    sim_sensor_init(&sen, &scene);
    s = sim_sensor_dev(&sen);
    e.sen = &sen;
    e.t_us = 0;
    expect_kept(hal_sensor_contract(&s, sen.width, sen.height, sen.bits, sen.width + 1, expose_next, &e, &w));
    sim_sensor_free(&sen);
}

static void sim_edge(void *ctx, uint64_t ts_us)
{
    sim_gpio_edge(ctx, ts_us);
}

static void test_sim_trigger(void **state)
{
    sim_gpio g;
    bc_trigger t;
    (void)state;
    sim_gpio_init(&g, bc_linux_clock, 0, 0);
    t = sim_trigger_dev(&g);
    expect_kept(hal_trigger_contract(&t, sim_edge, &g, &w));
}

/* The host's end of the sim link: a Unix socket connected to the board's. */
static void host_send(void *ctx, const uint8_t *b, uint32_t n)
{
    assert_int_equal(write(*(int *)ctx, b, n), (ssize_t)n);
}
static uint32_t host_recv(void *ctx, uint8_t *b, uint32_t cap)
{
    uint32_t got = 0;
    struct pollfd p;
    p.fd = *(int *)ctx;
    p.events = POLLIN;
    while (got < cap && poll(&p, 1, 1000) == 1) {
        const ssize_t r = read(p.fd, b + got, cap - got);
        if (r <= 0) break;
        got += (uint32_t)r;
    }
    return got;
}

static void test_sim_link(void **state)
{
    const char *path = "build/test/hal_link.sock";
    struct sockaddr_un a;
    sim_link l;
    bc_link d;
    int host;
    (void)state;
    unlink(path);
    assert_int_equal(sim_link_open(&l, path), 0);
    d = sim_link_dev(&l);
    memset(&a, 0, sizeof a);
    a.sun_family = AF_UNIX;
    strncpy(a.sun_path, path, sizeof a.sun_path - 1);
    host = socket(AF_UNIX, SOCK_STREAM, 0);
    assert_true(host >= 0);
    assert_int_equal(connect(host, (const struct sockaddr *)&a, sizeof a), 0);
    expect_kept(hal_link_contract(&d, host_send, host_recv, &host, &w));
    close(host);
    sim_link_close(&l);
    unlink(path);
}

static void test_linux_clock(void **state)
{
    const bc_clock c = bc_linux_clock;
    (void)state;
    expect_kept(hal_clock_contract(&c, 1, &w));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sim_flash_ram),
        cmocka_unit_test(test_sim_flash_file),
        cmocka_unit_test(test_contract_names_a_lax_driver),
        cmocka_unit_test(test_sim_sensor),
        cmocka_unit_test(test_sim_trigger),
        cmocka_unit_test(test_sim_link),
        cmocka_unit_test(test_linux_clock),
    };
    return cmocka_run_group_tests_name("the HAL's contract on the sim board's drivers", tests, NULL, NULL);
}
