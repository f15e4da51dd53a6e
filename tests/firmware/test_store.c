/* The parameter block and the two-slot store, under power cuts after every
 * write operation (littlefs run_powerloss_linear), torn writes, single bit
 * flips, erased and zeroed media, and valid CRCs over bad contents. */
#include "bc_test.h"

#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_pblock.h"
#include "param_store.h"
#include "sim_flash.h"

#define FLASH_SIZE (4u * 4096u)
static uint8_t mem[FLASH_SIZE];

static bc_params make_params(int k)
{
    bc_params p;
    int i;
    bc_params_default(&p);
    p.correction = BC_CORR_EXACT;
    p.has_camera = 1;
    p.cam.fx = p.cam.fy = (1500 + k) * 65536;
    p.cam.cx = 695 * 65536 + k;
    p.cam.cy = 519 * 65536 - k;
    p.cam.dist[0] = -(k + 1) * 1000;
    p.has_poly = 1;
    for (i = 0; i < 6; i++) {
        p.poly.a[i] = k * 100 + i;
        p.poly.b[i] = -k * 100 - i;
    }
    p.radius_mm = (15 + k) * 65536;
    p.det.min_contrast = (uint16_t)(20 + k);
    return p;
}

static int same(const bc_params *a, const bc_params *b)
{
    uint8_t x[BC_PBLOCK_SIZE], y[BC_PBLOCK_SIZE];
    if (bc_pblock_encode(a, 1, x, sizeof x) || bc_pblock_encode(b, 1, y, sizeof y)) return 0;
    return memcmp(x, y, sizeof x) == 0;
}

static void test_block_round_trip_and_refusals(void **st)
{
    uint8_t b[BC_PBLOCK_SIZE];
    bc_params p = make_params(3), q;
    uint32_t seq;
    size_t i;
    (void)st;
    assert_ok(bc_pblock_encode(&p, 77, b, sizeof b));
    assert_ok(bc_pblock_decode(b, sizeof b, &q, &seq));
    assert_int_equal(seq, 77);
    assert_true(same(&p, &q));
    assert_err(bc_pblock_encode(&p, 1, b, sizeof b - 1), BC_ERR_WORKSPACE);
    for (i = 0; i < sizeof b; i++) assert_true(bc_pblock_decode(b, i, &q, &seq) < 0); /* every truncation */
    /* an unknown version, with its CRC made valid */
    b[4] = 2;
    {
        uint32_t c = bc_crc32(0, b, BC_PBLOCK_SIZE - 4);
        memcpy(b + BC_PBLOCK_SIZE - 4, &c, 4); /* little-endian host */
    }
    assert_err(bc_pblock_decode(b, sizeof b, &q, &seq), BC_ERR_VERSION);
    /* a valid CRC over an out-of-range value (fx = 1 px) */
    assert_ok(bc_pblock_encode(&p, 5, b, sizeof b));
    b[34] = 0;
    b[35] = 0;
    b[36] = 1;
    b[37] = 0; /* fx (offset 34), Q16 = 1.0 */
    {
        uint32_t c = bc_crc32(0, b, BC_PBLOCK_SIZE - 4);
        memcpy(b + BC_PBLOCK_SIZE - 4, &c, 4);
    }
    assert_err(bc_pblock_decode(b, sizeof b, &q, &seq), BC_ERR_ARG);
    /* CRC-32 check value */
    assert_int_equal(bc_crc32(0, "123456789", 9), 0xCBF43926u);
    /* continued over pieces, as the header promises */
    assert_int_equal(bc_crc32(bc_crc32(0, "1234", 4), "56789", 5), 0xCBF43926u);
}

static void boot(sim_flash *sf, bc_store *st)
{
    bc_flash f = sim_flash_dev(sf);
    sim_flash_power_on(sf);
    assert_ok(bc_store_boot(&f, st));
}

static void test_empty_and_zeroed_media_boot_factory(void **st)
{
    sim_flash sf;
    bc_store s;
    bc_params def;
    (void)st;
    bc_params_default(&def);
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, FLASH_SIZE, 4096, 16);
    boot(&sf, &s);
    assert_int_equal(s.factory, 1);
    assert_int_equal(s.slot, -1);
    assert_true(same(&s.params, &def));
    /* never written: empty, not malformed */
    assert_err(s.slot_err[0], BC_ERR_NOT_FOUND);
    assert_err(s.slot_err[1], BC_ERR_NOT_FOUND);
    memset(mem, 0x00, sizeof mem);
    boot(&sf, &s);
    assert_int_equal(s.factory, 1);
    assert_err(s.slot_err[0], BC_ERR_NOT_FOUND);
    /* one byte written: malformed */
    mem[3] = 0x5A;
    boot(&sf, &s);
    assert_err(s.slot_err[0], BC_ERR_FORMAT);
    assert_err(s.slot_err[1], BC_ERR_NOT_FOUND);
}

static void test_power_cut_after_every_write(void **st)
{
    /* For N = 0, 1, 2, ...: old set committed, new commit cut after N write
     * operations, reboot: the old set or the new one, whole, every time. */
    sim_flash sf;
    bc_store s;
    bc_params olds = make_params(1), news = make_params(2), zero = make_params(0);
    int64_t n;
    int completed = 0, old_seen = 0, new_seen = 0, prog_sizes[] = {1, 16, 256}, g;
    (void)st;
    for (g = 0; g < 3; g++) {
        for (n = 0; !completed || n == 0; n++) {
            bc_flash f;
            int err;
            memset(mem, 0xFF, sizeof mem);
            sim_flash_init(&sf, mem, FLASH_SIZE, 4096, (uint32_t)prog_sizes[g]);
            f = sim_flash_dev(&sf);
            assert_ok(bc_store_boot(&f, &s));
            assert_ok(bc_store_commit(&f, &s, &zero));
            assert_ok(bc_store_commit(&f, &s, &olds)); /* slot 1, seq 2 */
            sf.budget = n;
            err = bc_store_commit(&f, &s, &news);
            boot(&sf, &s);
            assert_int_equal(s.factory, 0);
            if (same(&s.params, &news)) {
                new_seen++;
                assert_int_equal(s.seq, 3);
            } else {
                assert_true(same(&s.params, &olds));
                assert_int_equal(s.seq, 2);
                old_seen++;
                assert_true(err != BC_OK); /* a commit that reported success is never lost */
            }
            if (err == BC_OK) completed = 1;
        }
        print_message("prog unit %d B: %lld cut points, old set %d times, new set %d times\n", prog_sizes[g],
                      (long long)n, old_seen, new_seen);
        completed = 0;
    }
    assert_true(old_seen > 0 && new_seen > 0);
}

static void test_single_bit_flips_fall_back(void **st)
{
    /* Flip every bit of the newest slot's block: boot takes the other slot,
     * intact; never a mix. */
    sim_flash sf;
    bc_store s;
    bc_flash f;
    bc_params a = make_params(4), b = make_params(5);
    uint32_t bit, slot1;
    (void)st;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, FLASH_SIZE, 4096, 16);
    f = sim_flash_dev(&sf);
    assert_ok(bc_store_boot(&f, &s));
    assert_ok(bc_store_commit(&f, &s, &a)); /* slot 0 */
    assert_ok(bc_store_commit(&f, &s, &b)); /* slot 1 */
    slot1 = bc_store_slot_size(&f);
    for (bit = 0; bit < BC_PBLOCK_SIZE * 8u; bit++) {
        mem[slot1 + bit / 8] ^= (uint8_t)(1u << (bit % 8));
        boot(&sf, &s);
        assert_int_equal(s.slot, 0);
        assert_true(same(&s.params, &a));
        mem[slot1 + bit / 8] ^= (uint8_t)(1u << (bit % 8));
    }
    boot(&sf, &s);
    assert_true(same(&s.params, &b));
    /* both damaged: factory defaults, flagged */
    mem[0] ^= 1;
    mem[slot1 + 20] ^= 4;
    boot(&sf, &s);
    assert_int_equal(s.factory, 1);
    assert_err(s.slot_err[0], BC_ERR_FORMAT);
    assert_err(s.slot_err[1], BC_ERR_CRC);
}

static void test_sequence_wraps(void **st)
{
    sim_flash sf;
    bc_store s;
    bc_flash f;
    bc_params p6 = make_params(6), p7 = make_params(7);
    (void)st;
    memset(mem, 0xFF, sizeof mem);
    sim_flash_init(&sf, mem, FLASH_SIZE, 4096, 16);
    f = sim_flash_dev(&sf);
    assert_ok(bc_store_boot(&f, &s));
    s.seq = 0xFFFFFFFEu;
    assert_ok(bc_store_commit(&f, &s, &p6)); /* seq 0xFFFFFFFF */
    assert_ok(bc_store_commit(&f, &s, &p7)); /* wraps to 1 */
    boot(&sf, &s);
    assert_int_equal(s.seq, 1);
    assert_true(same(&s.params, &p7));
}

/* The flash file truncated, or replaced, under a running board (issue 21): the next commit fails,
 * the set in force stays, nothing more is written, and the file on disk is left as found. */
static void test_file_changed_under_the_board(void **st)
{
    static uint8_t fm[FLASH_SIZE];
    const char *path = "build/test/store_changed.bin";
    sim_flash sf;
    bc_store s;
    bc_flash f;
    int created, k;
    struct stat sb;
    bc_params p1 = make_params(1), p2 = make_params(2);
    (void)st;
    for (k = 0; k < 2; k++) {
        unlink(path);
        assert_ok(sim_flash_open_file(&sf, fm, path, FLASH_SIZE, 4096, 16, &created));
        assert_int_equal(created, 1);
        f = sim_flash_dev(&sf);
        assert_ok(bc_store_boot(&f, &s));
        assert_ok(bc_store_commit(&f, &s, &p1));
        if (k == 0) {
            assert_int_equal(truncate(path, 100), 0); /* truncated by another program */
        } else {
            unlink(path); /* replaced by a fresh copy of the right size */
            memset(mem, 0xFF, sizeof mem);
            FILE *o = fopen(path, "wb");
            assert_non_null(o);
            assert_int_equal(fwrite(mem, 1, FLASH_SIZE, o), FLASH_SIZE);
            fclose(o);
        }
        assert_int_equal(bc_store_commit(&f, &s, &p2), BC_ERR_IO);
        assert_true(same(&s.params, &p1));                         /* the set in force is kept */
        assert_int_equal(bc_store_commit(&f, &s, &p2), BC_ERR_IO); /* and stays failed */
        assert_int_equal(stat(path, &sb), 0);
        assert_int_equal((long)sb.st_size, k == 0 ? 100 : (long)FLASH_SIZE); /* left as found */
        sim_flash_close(&sf);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_block_round_trip_and_refusals),
        cmocka_unit_test(test_empty_and_zeroed_media_boot_factory),
        cmocka_unit_test(test_power_cut_after_every_write),
        cmocka_unit_test(test_single_bit_flips_fall_back),
        cmocka_unit_test(test_sequence_wraps),
        cmocka_unit_test(test_file_changed_under_the_board),
    };
    return cmocka_run_group_tests_name("store", tests, NULL, NULL);
}
