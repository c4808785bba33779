/* Host-compiled unit tests of the firmware state machine (lib/fwcore). */
#include <stdio.h>
#include <string.h>
#include "fwcore.h"
#include "host_port.h"

static int failures, checks;
#define CHECK(cond, ...) do { checks++; if (!(cond)) { failures++; fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); fprintf(stderr, __VA_ARGS__); fprintf(stderr, "\n"); } } while (0)

/* transmitted frames: the host port's capture buffer (test/host_port.c) */
#define txlog host_port_txbuf
#define txlen host_port_txlen
#define tx_full host_port_tx_full

/* decode the captured frames; count those of `type` (and the last NAK code) */
static int count_tx(uint8_t type, uint8_t *nak_code)
{
    proto_rx_t rx;
    size_t i;
    int n = 0;
    proto_rx_init(&rx);
    for (i = 0; i < txlen; i++)
        if (proto_rx_push(&rx, txlog[i]) == PROTO_RX_FRAME && rx.buf[0] == type) {
            n++;
            if (type == MSG_NAK && nak_code) *nak_code = rx.buf[4];
        }
    return n;
}

static fw_core_t c;
static uint32_t now;

static void send(uint8_t type, uint16_t seq, const uint8_t *body, uint8_t blen)
{
    uint8_t p[PROTO_MAX_PAYLOAD];
    p[0] = type;
    proto_put_u16(p + 1, seq);
    if (blen) memcpy(p + 3, body, blen);
    fw_core_on_frame(&c, p, (uint8_t)(3 + blen), now);
}
static void pwm(uint16_t seq, int16_t r, int16_t l)
{
    uint8_t b[4];
    proto_put_u16(b, (uint16_t)r);
    proto_put_u16(b + 2, (uint16_t)l);
    send(MSG_SET_PWM, seq, b, 4);
}
static void advance(uint32_t ms)
{
    uint32_t end = now + ms;
    while (now < end) fw_core_tick(&c, ++now);
}
static void config(uint16_t fs, uint8_t lim, uint16_t slew, uint16_t tel, uint16_t bmin)
{
    proto_config_t cfg = {fs, lim, slew, tel, bmin};
    uint8_t b[BODY_LEN_CONFIG];
    proto_put_config(b, &cfg);
    send(MSG_CONFIG, 50, b, sizeof b);
}
static void reset(uint8_t cause)
{
    now = 1000;
    txlen = 0;
    tx_full = 0;
    host_port_cause = cause;
    fw_core_init(&c, 0, 0, fw_port_reset_cause(), now);
}

int main(void)
{
    uint8_t code = 0;

    /* boots disarmed; banner; wheel commands rejected with NAK 7 and no motion */
    reset(1);
    CHECK(c.state == FW_STATE_DISARMED, "boot state");
    fw_core_banner(&c);
    CHECK(count_tx(MSG_INFO, NULL) == 1, "banner");
    pwm(1, 100, 100);
    CHECK(c.applied[0] == 0 && c.applied[1] == 0, "disarmed must not move");
    CHECK(count_tx(MSG_NAK, &code) == 1 && code == PROTO_ERR_NOT_ARMED, "NAK not armed");

    /* arm, drive, seq_applied */
    send(MSG_ARM, 2, NULL, 0);
    CHECK(c.state == FW_STATE_ARMED && count_tx(MSG_ACK, NULL) == 1, "arm");
    pwm(3, 100, -200);
    CHECK(c.applied[0] == 100 && c.applied[1] == -200 && c.seq_applied == 3, "drive");
    /* out of range: rejected, previous command stays */
    pwm(4, 256, 0);
    CHECK(c.applied[0] == 100 && c.seq_applied == 3 && count_tx(MSG_NAK, &code) == 2 && code == PROTO_ERR_RANGE,
          "range");
    /* failsafe: alive at 250 ms, FAILSAFE after */
    advance(250);
    CHECK(c.state == FW_STATE_ARMED && c.applied[0] == 100, "still armed at the timeout");
    advance(1);
    CHECK(c.state == FW_STATE_FAILSAFE && c.applied[0] == 0 && c.applied[1] == 0 && c.failsafe_count == 1,
          "failsafe stops at once");
    pwm(5, 50, 50);
    CHECK(c.applied[0] == 0, "failsafe needs re-arm");
    send(MSG_ARM, 6, NULL, 0);
    pwm(7, 50, 50);
    CHECK(c.state == FW_STATE_ARMED && c.applied[0] == 50, "re-armed");
    /* commands keep it alive */
    {
        int k;
        for (k = 0; k < 20; k++) { advance(200); pwm((uint16_t)(8 + k), 60, 60); }
        CHECK(c.state == FW_STATE_ARMED, "regular commands keep it armed");
    }
    /* stop disarms and zeroes */
    send(MSG_STOP, 40, NULL, 0);
    CHECK(c.state == FW_STATE_DISARMED && c.applied[0] == 0, "stop");

    /* freshness: SET_PWM must be newer than the last applied one, or than the ARM (int16 wrap) */
    reset(1);
    send(MSG_ARM, 100, NULL, 0);
    pwm(100, 50, 50);
    CHECK(c.applied[0] == 0 && count_tx(MSG_NAK, &code) == 1 && code == PROTO_ERR_STALE, "seq of the ARM is stale");
    pwm(99, 50, 50);
    CHECK(c.applied[0] == 0 && c.err_stale == 2, "older than the ARM is stale");
    pwm(101, 50, 50);
    CHECK(c.applied[0] == 50 && c.seq_applied == 101, "newer applied");
    pwm(101, 80, 80);
    CHECK(c.applied[0] == 50 && c.err_stale == 3 && c.last_error == PROTO_ERR_STALE, "replay of the last frame");
    pwm(60, 80, 80);
    CHECK(c.applied[0] == 50 && c.err_stale == 4 && c.err_rejected == 4, "old frame rejected, counted as a NAK too");
    pwm(103, 70, 70); /* a gap is fine (frames lost on the way) */
    CHECK(c.applied[0] == 70 && c.seq_applied == 103, "gap accepted");
    {
        /* a bridge re-sending old frames does not hold off the failsafe */
        int k;
        for (k = 0; k < 30; k++) { advance(10); pwm((uint16_t)(101 + (k % 3)), 90, 90); }
        CHECK(c.state == FW_STATE_FAILSAFE && c.applied[0] == 0, "stale frames do not feed the failsafe");
    }
    send(MSG_ARM, 65530, NULL, 0);
    pwm(65535, 10, 10);
    CHECK(c.applied[0] == 10, "window reset on ARM (any seq)");
    pwm(1, 20, 20);
    CHECK(c.applied[0] == 20 && c.seq_applied == 1, "wrap-around 65535 -> 1 is newer");
    pwm(65534, 30, 30);
    CHECK(c.applied[0] == 20, "65534 after 1 is stale");
    send(MSG_STOP, 2, NULL, 0);
    send(MSG_ARM, 3, NULL, 0); /* a restarted host counts from 1 again: ARM opens a new window */
    pwm(4, 40, 40);
    CHECK(c.applied[0] == 40, "after re-ARM a low seq is accepted");

    /* configuration: ranges, pwm limit, slew */
    reset(1);
    config(10, 255, 0, 50, 0);
    CHECK(count_tx(MSG_NAK, &code) == 1 && code == PROTO_ERR_RANGE && c.cfg.failsafe_ms == 250, "failsafe 10 ms rejected");
    config(100, 255, 0, 5, 0);
    CHECK(count_tx(MSG_NAK, NULL) == 2, "telemetry 5 ms rejected");
    config(100, 120, 0, 0, 0);
    CHECK(c.cfg.failsafe_ms == 100 && c.cfg.pwm_limit == 120, "config applied");
    send(MSG_ARM, 1, NULL, 0);
    pwm(2, 255, -255);
    CHECK(c.applied[0] == 120 && c.applied[1] == -120, "pwm limit");
    advance(101);
    CHECK(c.state == FW_STATE_FAILSAFE, "configured failsafe 100 ms");
    config(250, 255, 1000, 0, 0); /* 1000 counts/s = 1 count per ms */
    send(MSG_ARM, 3, NULL, 0);
    pwm(4, 100, -100);
    CHECK(c.applied[0] == 0, "slew: no jump");
    advance(50);
    CHECK(c.applied[0] == 50 && c.applied[1] == -50, "slew 1 count/ms: %d %d", c.applied[0], c.applied[1]);
    pwm(5, 100, -100);
    advance(100);
    CHECK(c.applied[0] == 100 && c.applied[1] == -100, "slew reaches the target");
    send(MSG_STOP, 6, NULL, 0);
    CHECK(c.applied[0] == 0, "stop bypasses slew");

    /* periodic telemetry: 20 ms period -> 5 frames in 100 ms */
    reset(1);
    config(250, 255, 0, 20, 0);
    txlen = 0;
    advance(100);
    CHECK(count_tx(MSG_TELEMETRY, NULL) == 5, "telemetry rate: %d", count_tx(MSG_TELEMETRY, NULL));
    txlen = 0;
    send(MSG_GET_TELEMETRY, 9, NULL, 0);
    CHECK(count_tx(MSG_TELEMETRY, NULL) == 1, "telemetry on request");

    /* watchdog reset -> FAULT; ARM refused; STOP clears */
    reset(FW_RESET_WDRF);
    CHECK(c.state == FW_STATE_FAULT, "watchdog reset boots into FAULT");
    send(MSG_ARM, 1, NULL, 0);
    CHECK(c.state == FW_STATE_FAULT && count_tx(MSG_NAK, &code) == 1 && code == PROTO_ERR_FAULT, "arm refused in fault");
    send(MSG_STOP, 2, NULL, 0);
    CHECK(c.state == FW_STATE_DISARMED, "stop clears a watchdog fault");

    /* low battery: FAULT after 500 ms below the minimum, stays while low */
    reset(1);
    config(250, 255, 0, 0, 6000);
    fw_core_set_battery(&c, 7400);
    send(MSG_ARM, 1, NULL, 0);
    advance(100);
    pwm(2, 80, 80);
    fw_core_set_battery(&c, 5000);
    advance(200);
    pwm(3, 80, 80);
    advance(200);
    pwm(4, 80, 80);
    CHECK(c.state == FW_STATE_ARMED, "short dip tolerated");
    advance(101);
    CHECK(c.state == FW_STATE_FAULT && c.applied[0] == 0, "low battery fault");
    send(MSG_STOP, 5, NULL, 0);
    CHECK(c.state == FW_STATE_FAULT, "fault persists while the battery is low");
    fw_core_set_battery(&c, 7000);
    advance(1);
    send(MSG_STOP, 6, NULL, 0);
    CHECK(c.state == FW_STATE_DISARMED, "fault cleared when the battery recovered");

    /* unknown type, wrong length, ping */
    reset(1);
    send(0x42, 1, NULL, 0);
    CHECK(count_tx(MSG_NAK, &code) == 1 && code == PROTO_ERR_UNKNOWN_TYPE, "unknown type");
    send(MSG_ARM, 2, (const uint8_t *)"x", 1);
    CHECK(count_tx(MSG_NAK, &code) == 2 && code == PROTO_ERR_LENGTH && c.state == FW_STATE_DISARMED, "length");
    {
        const uint8_t tok[4] = {1, 2, 3, 4};
        send(MSG_PING, 3, tok, 4);
        CHECK(count_tx(MSG_PONG, NULL) == 1, "pong");
    }
    /* a full transmit buffer is counted, never blocks */
    tx_full = 1;
    send(MSG_HELLO, 4, NULL, 0);
    CHECK(c.err_overflow == 1 && c.last_error == PROTO_ERR_TX_OVERFLOW, "tx overflow counted");
    /* error counters saturate */
    {
        int k;
        for (k = 0; k < 70000; k++) fw_core_on_error(&c, PROTO_ERR_CRC);
        CHECK(c.err_crc == 0xFFFF, "saturating counter");
    }
    /* the reset cause behind a bootloader (fw_reset_classify): {mcusr, r2, r2_valid, wdt_fired} */
    {
        static const struct {
            fw_boot_flags_t b;
            uint8_t cause;
            const char *what;
        } cases[] = {
            {{0x02, 0x00, 0, 0}, 0x02, "no bootloader or ATmegaBOOT: DTR reset, MCUSR as found"},
            {{0x08, 0x08, 0, 1}, 0x08, "no bootloader: the firmware's hang (interrupt ran)"},
            {{0x08, 0x00, 0, 0}, 0x08, "no bootloader: a hang with interrupts off (MCUSR still says so)"},
            {{0x00, 0x08, 0, 0}, 0x00, "Optiboot 4.4 DTR reset: MCUSR cleared, r2 stale (WDRF): not a fault"},
            {{0x00, 0x09, 0, 0}, 0x00, "Optiboot 4.4: r2 is never read"},
            {{0x00, 0x55, 0, 1}, 0x08, "Optiboot 4.4: the firmware's hang (interrupt ran)"},
            {{0x00, 0x08, 1, 0}, 0x00, "Optiboot 6 DTR reset: r2 = WDRF of its own window's timeout"},
            {{0x00, 0x08, 1, 1}, 0x08, "Optiboot 6: the firmware's hang"},
            {{0x00, 0x04, 1, 0}, 0x04, "Optiboot 6: brown-out passed in r2"},
            {{0x00, 0x01, 1, 0}, 0x01, "Optiboot 6: power-on passed in r2"},
            {{0x0A, 0x0A, 1, 0}, 0x02, "Optiboot 8 DTR reset: EXTRF|WDRF = its window's timeout"},
            {{0x08, 0x08, 1, 0}, 0x08, "Optiboot 8: a hang with interrupts off (WDRF alone in MCUSR)"},
            {{0x01, 0x00, 0, 1}, 0x01, "power-on: a marker in uninitialised RAM is noise"},
            {{0x05, 0x00, 0, 1}, 0x05, "power-on with brown-out: still no watchdog"},
        };
        size_t k;
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            uint8_t got = fw_reset_classify(&cases[k].b);
            CHECK(got == cases[k].cause, "%s: cause 0x%02x, expected 0x%02x", cases[k].what, got, cases[k].cause);
            reset(got);
            CHECK((c.state == FW_STATE_FAULT) == ((cases[k].cause & FW_RESET_WDRF) != 0), "%s: boot state", cases[k].what);
        }
        CHECK(!fw_reset_r2_valid(0x0404u), "Optiboot 4.4 (the Uno's) does not pass r2");
        CHECK(fw_reset_r2_valid(0x0406u) && fw_reset_r2_valid(0x0602u) && fw_reset_r2_valid(0x0800u), "4.6, 6.2, 8.0 do");
        CHECK(!fw_reset_r2_valid(0xFFFFu), "erased flash (no Optiboot there, or ATmegaBOOT) does not");
    }
    printf("test_fwcore: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
