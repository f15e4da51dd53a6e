/* Link framing under garbage, truncation, bit flips, oversize and unknown
 * versions, and a stop-and-wait exchange over a channel that drops,
 * duplicates, reorders, truncates and corrupts frames: every command is
 * applied exactly once or reported failed, never applied twice. */
#include "bc_test.h"

#include <string.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_link.h"
#include "ballcal/bc_pblock.h"

static bc_link_decoder dec;

static uint64_t rng_state = 88172645463325252ull;
static uint32_t rnd(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (uint32_t)(rng_state >> 11);
}

/* Feeds bytes; stores up to max frames (type, seq, len, first payload byte). */
static int feed_all(const uint8_t *b, size_t n, bc_link_frame *out, int max, int *errors)
{
    int got = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        bc_link_frame f;
        int r = bc_link_feed(&dec, b[i], &f);
        while (r != 0) {
            if (r == 1 && got < max)
                out[got++] = f;
            else if (r < 0 && errors)
                (*errors)++;
            r = bc_link_poll(&dec, &f);
        }
    }
    return got;
}

static void test_round_trip_sizes(void **st)
{
    static uint8_t payload[BC_LINK_MAX_PAYLOAD], buf[BC_LINK_MAX_FRAME + 1];
    uint32_t sizes[] = {0, 1, 7, 255, 256, BC_LINK_MAX_PAYLOAD}, k, i;
    bc_link_frame f[2];
    (void)st;
    for (i = 0; i < BC_LINK_MAX_PAYLOAD; i++) payload[i] = (uint8_t)(i * 7);
    for (k = 0; k < 6; k++) {
        int n = bc_link_encode(BC_MSG_WRITE_PARAMS, (uint16_t)(1000 + k), payload, sizes[k], buf, sizeof buf);
        assert_int_equal(n, (int)(BC_LINK_HEADER + sizes[k] + 4));
        bc_link_decoder_init(&dec);
        assert_int_equal(feed_all(buf, (size_t)n, f, 2, NULL), 1);
        assert_int_equal(f[0].seq, 1000 + k);
        assert_int_equal(f[0].len, sizes[k]);
        if (sizes[k]) assert_memory_equal(f[0].payload, payload, sizes[k]);
    }
    assert_err(bc_link_encode(BC_MSG_LOG, 1, payload, BC_LINK_MAX_PAYLOAD + 1, buf, sizeof buf),
               BC_ERR_BOUNDS);
    assert_err(bc_link_encode(BC_MSG_LOG, 1, payload, 10, buf, 21), BC_ERR_WORKSPACE);
}

static void test_garbage_oversize_truncation_version(void **st)
{
    uint8_t s[4096], fr[64];
    size_t n = 0, i;
    int got, errs = 0, k;
    bc_link_frame f[16];
    (void)st;
    bc_link_decoder_init(&dec);
    for (k = 0; k < 5; k++) {
        int m;
        for (i = 0; i < 37; i++)
            s[n++] = (uint8_t)(i % 3 == 0 ? BC_LINK_SYNC0 : rnd()); /* garbage, sync-like */
        m = bc_link_encode(BC_MSG_PING, (uint16_t)k, "ping", 4, s + n, sizeof s - n);
        n += (size_t)m;
    }
    /* a header announcing one byte over the maximum, then a valid frame */
    s[n++] = BC_LINK_SYNC0;
    s[n++] = BC_LINK_SYNC1;
    s[n++] = 1;
    s[n++] = BC_MSG_LOG;
    s[n++] = 9;
    s[n++] = 0;
    s[n++] = (uint8_t)((BC_LINK_MAX_PAYLOAD + 1) & 0xFF);
    s[n++] = (uint8_t)((BC_LINK_MAX_PAYLOAD + 1) >> 8);
    n += (size_t)bc_link_encode(BC_MSG_PING, 5, "x", 1, s + n, sizeof s - n);
    /* a truncated frame, then a valid one */
    {
        int m = bc_link_encode(BC_MSG_STATS, 6, "abcdefgh", 8, fr, sizeof fr);
        memcpy(s + n, fr, (size_t)m - 5);
        n += (size_t)m - 5;
    }
    n += (size_t)bc_link_encode(BC_MSG_PING, 7, "y", 1, s + n, sizeof s - n);
    got = feed_all(s, n, f, 16, &errs);
    assert_int_equal(got, 7);
    for (k = 0; k < 5; k++) assert_int_equal(f[k].seq, k);
    assert_int_equal(f[5].seq, 5);
    assert_int_equal(f[6].seq, 7);
    assert_true(dec.oversize >= 1);
    /* an unknown version: refused by name, with its sequence number */
    {
        bc_link_frame g;
        int m = bc_link_encode(BC_MSG_PING, 42, NULL, 0, fr, sizeof fr), r = 0;
        uint32_t crc;
        fr[2] = 9;
        crc = bc_crc32(0, fr + 2, (size_t)m - 6);
        fr[m - 4] = (uint8_t)crc;
        fr[m - 3] = (uint8_t)(crc >> 8);
        fr[m - 2] = (uint8_t)(crc >> 16);
        fr[m - 1] = (uint8_t)(crc >> 24);
        bc_link_decoder_init(&dec);
        for (k = 0; k < m; k++) r = bc_link_feed(&dec, fr[k], &g);
        assert_err(r, BC_ERR_VERSION);
        assert_int_equal(g.seq, 42);
        assert_int_equal(g.version, 9);
    }
}

static void test_every_bit_flip_is_caught(void **st)
{
    uint8_t fr[64], bad[64];
    int m, bit, got, errs;
    bc_link_frame f[4];
    (void)st;
    m = bc_link_encode(BC_MSG_COMMIT, 77, "commit!", 7, fr, sizeof fr);
    for (bit = 0; bit < m * 8; bit++) {
        memcpy(bad, fr, (size_t)m);
        bad[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        bc_link_decoder_init(&dec);
        errs = 0;
        got = feed_all(bad, (size_t)m, f, 4, &errs);
        assert_int_equal(got, 0); /* never accepted */
        /* and the decoder recovers: after the line goes idle (a flipped length
         * leaves a candidate waiting), the intact frame next is decoded */
        {
            bc_link_frame g;
            while (bc_link_idle(&dec, &g) != 0) {}
        }
        got = feed_all(fr, (size_t)m, f, 4, &errs);
        assert_int_equal(got, 1);
        assert_int_equal(f[0].seq, 77);
    }
}

/* ---- stop-and-wait over a faulty channel ------------------------------- */
#define NCMD 70000 /* crosses the 16-bit sequence wrap */
static int applied[NCMD];

typedef struct chan {
    uint8_t q[8][BC_LINK_MAX_FRAME];
    int len[8], n;
    long faults;
} chan;

/* Sends one frame through the channel: drop, duplicate, corrupt, truncate,
 * reorder (held back behind the next), each with probability 1/10. */
static void chan_send(chan *c, const uint8_t *b, int n)
{
    uint32_t r = rnd() % 60;
    if (c->n >= 6) return; /* queue full: a drop the test does not count */
    if (r < 2) {
        c->faults++;
        return;
    } /* drop */
    memcpy(c->q[c->n], b, (size_t)n);
    c->len[c->n++] = n;
    if (r < 4) {
        memcpy(c->q[c->n], b, (size_t)n);
        c->len[c->n++] = n;
        c->faults++;
    } /* duplicate */
    else if (r < 6) {
        c->q[c->n - 1][rnd() % (uint32_t)n] ^= (uint8_t)(1u << (rnd() % 8));
        c->faults++;
    } else if (r < 8) {
        c->len[c->n - 1] = (int)(rnd() % (uint32_t)n);
        c->faults++;
    }                               /* truncate */
    else if (r < 10 && c->n >= 2) { /* reorder */
        uint8_t tmp[BC_LINK_MAX_FRAME];
        int tl = c->len[c->n - 1];
        memcpy(tmp, c->q[c->n - 1], (size_t)tl);
        memcpy(c->q[c->n - 1], c->q[c->n - 2], (size_t)c->len[c->n - 2]);
        c->len[c->n - 1] = c->len[c->n - 2];
        memcpy(c->q[c->n - 2], tmp, (size_t)tl);
        c->len[c->n - 2] = tl;
        c->faults++;
    }
}

static void test_commands_applied_once_under_faults(void **st)
{
    static chan to_board, to_host;
    static bc_link_decoder bdec, hdec;
    bc_link_dedupe dd;
    uint8_t fr[64];
    int k, failed = 0, twice = 0, once = 0;
    long attempts = 0;
    (void)st;
    memset(&to_board, 0, sizeof to_board);
    memset(&to_host, 0, sizeof to_host);
    memset(&dd, 0, sizeof dd);
    memset(applied, 0, sizeof applied);
    bc_link_decoder_init(&bdec);
    bc_link_decoder_init(&hdec);
    for (k = 0; k < NCMD; k++) {
        uint16_t seq = (uint16_t)(k + 1);
        int tries, acked = 0;
        for (tries = 0; tries < 8 && !acked; tries++) {
            int m = bc_link_encode(BC_MSG_TRIGGER, seq, &k, sizeof k, fr, sizeof fr), i, j;
            attempts++;
            chan_send(&to_board, fr, m);
            /* the board drains its queue */
            for (i = 0; i < to_board.n; i++)
                for (j = 0; j < to_board.len[i]; j++) {
                    bc_link_frame f;
                    int r = bc_link_feed(&bdec, to_board.q[i][j], &f);
                    while (r != 0) {
                        if (r == 1 && f.type == BC_MSG_TRIGGER && f.len == sizeof(int)) {
                            int id;
                            uint8_t ack[16];
                            int am;
                            memcpy(&id, f.payload, sizeof id);
                            if (bc_link_dedupe_accept(&dd, f.seq)) applied[id]++;
                            am = bc_link_encode(BC_MSG_ACK, f.seq, NULL, 0, ack, sizeof ack);
                            chan_send(&to_host, ack, am);
                        }
                        r = bc_link_poll(&bdec, &f);
                    }
                }
            to_board.n = 0;
            {
                bc_link_frame f;
                while (bc_link_idle(&bdec, &f) != 0) {} /* the board's read timed out: drop a partial frame */
            }
            /* the host reads ACKs until its timeout */
            for (i = 0; i < to_host.n; i++)
                for (j = 0; j < to_host.len[i]; j++) {
                    bc_link_frame f;
                    int r = bc_link_feed(&hdec, to_host.q[i][j], &f);
                    while (r != 0) {
                        if (r == 1 && f.type == BC_MSG_ACK && f.seq == seq) acked = 1;
                        r = bc_link_poll(&hdec, &f);
                    }
                }
            to_host.n = 0;
            {
                bc_link_frame f;
                int r = bc_link_idle(&hdec, &f); /* the host's read timed out */
                while (r != 0) {
                    if (r == 1 && f.type == BC_MSG_ACK && f.seq == seq) acked = 1;
                    r = bc_link_poll(&hdec, &f);
                }
            }
        }
        if (!acked) failed++;
    }
    for (k = 0; k < NCMD; k++) {
        if (applied[k] > 1) twice++;
        if (applied[k] == 1) once++;
    }
    print_message("%d commands, %ld sends, %ld injected faults: %d applied once, %d reported failed, %d "
                  "applied twice\n",
                  NCMD, attempts, to_board.faults + to_host.faults, once, failed, twice);
    assert_true(to_board.faults + to_host.faults >= 10000);
    assert_int_equal(twice, 0);
    assert_true(once + failed >= NCMD); /* each applied once, or reported failed */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip_sizes),
        cmocka_unit_test(test_garbage_oversize_truncation_version),
        cmocka_unit_test(test_every_bit_flip_is_caught),
        cmocka_unit_test(test_commands_applied_once_under_faults),
    };
    return cmocka_run_group_tests_name("link", tests, NULL, NULL);
}
