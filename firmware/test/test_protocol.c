/* Host-compiled unit tests of lib/protocol against the shared vectors (and a few edge cases).
 * Usage: test_protocol path/to/test_vectors.json. Exit status 0 = all passed. */
#include "protocol.h"
#include "vectors.h"

static int failures, checks;
#define CHECK(cond, ...) do { checks++; if (!(cond)) { failures++; fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); fprintf(stderr, __VA_ARGS__); fprintf(stderr, "\n"); } } while (0)

static char hexbuf[2048];
static unsigned char a[1024], b[1024], c[1024];

static void test_crc(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "crc16_ccitt_false", &cur))) {
        size_t len;
        unsigned want;
        vec_str(o, "data", hexbuf, sizeof hexbuf);
        len = vec_hex(hexbuf, a, sizeof a);
        vec_str(o, "crc", hexbuf, sizeof hexbuf);
        sscanf(hexbuf, "%x", &want);
        CHECK(proto_crc16(a, len) == want, "crc of %zu bytes: %04x != %04x", len, proto_crc16(a, len), want);
        n++;
    }
    CHECK(n >= 3, "crc vectors missing");
}

static void test_cobs(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "cobs", &cur))) {
        size_t dl, el, got;
        int dec;
        vec_str(o, "decoded", hexbuf, sizeof hexbuf);
        dl = vec_hex(hexbuf, a, sizeof a);
        vec_str(o, "encoded", hexbuf, sizeof hexbuf);
        el = vec_hex(hexbuf, b, sizeof b);
        got = proto_cobs_encode(a, dl, c, sizeof c);
        CHECK(got == el && memcmp(c, b, el) == 0, "cobs encode of %zu bytes", dl);
        dec = proto_cobs_decode(b, el, c, sizeof c);
        CHECK(dec == (int)dl && memcmp(c, a, dl) == 0, "cobs decode of %zu bytes", el);
        /* too small an output buffer is an error, never an overflow */
        CHECK(proto_cobs_encode(a, dl, c, el - 1) == 0, "cobs encode must fail when it does not fit");
        n++;
    }
    CHECK(n >= 6, "cobs vectors missing");
}

static size_t feed(proto_rx_t *rx, const unsigned char *w, size_t n, int *frames, int *errors, uint8_t *last_err)
{
    size_t i;
    *frames = *errors = 0;
    for (i = 0; i < n; i++) {
        int r = proto_rx_push(rx, w[i]);
        if (r == PROTO_RX_FRAME) (*frames)++;
        if (r == PROTO_RX_ERROR) { (*errors)++; *last_err = rx->error; }
    }
    return i;
}

static void test_frames(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "frames", &cur))) {
        size_t pl, wl, got;
        unsigned char wire[PROTO_MAX_WIRE];
        proto_rx_t rx;
        int frames, errors;
        uint8_t err = 0;
        char name[128];
        vec_str(o, "name", name, sizeof name);
        vec_str(o, "payload", hexbuf, sizeof hexbuf);
        pl = vec_hex(hexbuf, a, sizeof a);
        vec_str(o, "wire", hexbuf, sizeof hexbuf);
        wl = vec_hex(hexbuf, b, sizeof b);
        got = proto_frame(a, pl, wire);
        CHECK(got == wl && memcmp(wire, b, wl) == 0, "frame '%s' differs from the vector", name);
        proto_rx_init(&rx);
        feed(&rx, b, wl, &frames, &errors, &err);
        CHECK(frames == 1 && errors == 0, "'%s' not received", name);
        CHECK(rx.len == pl && memcmp(rx.buf, a, pl) == 0, "'%s' payload differs", name);
        /* resynchronisation: garbage then the frame still yields exactly the frame */
        proto_rx_init(&rx);
        {
            unsigned char junk[5] = {0x13, 0x37, 0x00, 0x00, 0x42};
            feed(&rx, junk, sizeof junk, &frames, &errors, &err);
            proto_rx_push(&rx, 0);
            feed(&rx, b, wl, &frames, &errors, &err);
            CHECK(frames == 1, "'%s' not received after garbage", name);
        }
        n++;
    }
    CHECK(n >= 10, "frame vectors missing");
}

static void test_invalid(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "invalid", &cur))) {
        size_t wl;
        proto_rx_t rx;
        int frames, errors;
        uint8_t err = 0;
        char name[128];
        long want = vec_int(o, "error");
        vec_str(o, "name", name, sizeof name);
        vec_str(o, "wire", hexbuf, sizeof hexbuf);
        wl = vec_hex(hexbuf, b, sizeof b);
        proto_rx_init(&rx);
        feed(&rx, b, wl, &frames, &errors, &err);
        CHECK(frames == 0 && errors == 1 && err == want, "'%s': frames %d errors %d code %u, want code %ld", name,
              frames, errors, err, want);
        n++;
    }
    CHECK(n >= 5, "invalid vectors missing");
}

static void test_seq_newer(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "seq_newer", &cur))) {
        long seq = vec_int(o, "seq"), ref = vec_int(o, "ref"), want = vec_int(o, "newer");
        CHECK(proto_seq_newer((uint16_t)seq, (uint16_t)ref) == want, "seq %ld newer than %ld: want %ld", seq, ref,
              want);
        n++;
    }
    CHECK(n >= 8, "seq_newer vectors missing");
}

static void test_streams(const char *doc)
{
    const char *cur = NULL, *o;
    int n = 0;
    while ((o = vec_next(doc, "streams", &cur))) {
        size_t wl;
        proto_rx_t rx;
        int frames, errors;
        uint8_t err = 0;
        char name[128];
        long want_frames = vec_int(o, "frames"), want_errors = vec_int(o, "errors");
        vec_str(o, "name", name, sizeof name);
        vec_str(o, "wire", hexbuf, sizeof hexbuf);
        wl = vec_hex(hexbuf, b, sizeof b);
        proto_rx_init(&rx);
        feed(&rx, b, wl, &frames, &errors, &err);
        CHECK(frames == want_frames && errors == want_errors, "stream '%s': %d frames %d errors, want %ld %ld", name,
              frames, errors, want_frames, want_errors);
        n++;
    }
    CHECK(n >= 4, "stream vectors missing");
}

static void test_edges(void)
{
    proto_rx_t rx;
    int i, frames = 0, errors = 0;
    uint8_t err = 0;
    unsigned char p[PROTO_MAX_PAYLOAD + 1], w[PROTO_MAX_WIRE + 8];
    /* the largest payload fits, one more does not */
    for (i = 0; i < (int)sizeof p; i++) p[i] = (unsigned char)(i + 1);
    CHECK(proto_frame(p, PROTO_MAX_PAYLOAD, w) == PROTO_MAX_WIRE, "max payload frame size");
    CHECK(proto_frame(p, PROTO_MAX_PAYLOAD + 1, w) == 0, "oversize payload must be refused");
    CHECK(proto_frame(p, 2, w) == 0, "payload shorter than the header must be refused");
    /* a long run of non-zero bytes is discarded as oversize, and the next frame still works */
    proto_rx_init(&rx);
    for (i = 0; i < 1000; i++) proto_rx_push(&rx, 0x55);
    CHECK(proto_rx_push(&rx, 0) == PROTO_RX_ERROR && rx.error == PROTO_ERR_OVERSIZE, "oversize run");
    {
        size_t n = proto_frame(p, 10, w);
        feed(&rx, w, n, &frames, &errors, &err);
        CHECK(frames == 1 && errors == 0, "frame after an oversize run");
    }
    /* empty frames are ignored */
    CHECK(proto_rx_push(&rx, 0) == PROTO_RX_NONE, "empty frame ignored");
    /* every single-bit flip of a valid frame is rejected (CRC-16 detects all 1-bit errors) */
    {
        size_t n = proto_frame(p, 7, w), k;
        int bit, accepted = 0;
        for (k = 0; k + 1 < n; k++)
            for (bit = 0; bit < 8; bit++) {
                unsigned char x[PROTO_MAX_WIRE];
                memcpy(x, w, n);
                x[k] ^= (unsigned char)(1u << bit);
                proto_rx_init(&rx);
                feed(&rx, x, n, &frames, &errors, &err);
                proto_rx_push(&rx, 0);
                accepted += frames;
            }
        CHECK(accepted == 0, "%d bit-flipped frames accepted", accepted);
    }
}

int main(int argc, char **argv)
{
    char *doc;
    if (argc < 2) { fprintf(stderr, "usage: test_protocol test_vectors.json\n"); return 2; }
    doc = vec_load(argv[1]);
    test_crc(doc);
    test_cobs(doc);
    test_frames(doc);
    test_invalid(doc);
    test_seq_newer(doc);
    test_streams(doc);
    test_edges();
    free(doc);
    printf("test_protocol: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
