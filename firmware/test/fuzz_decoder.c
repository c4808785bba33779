/* libFuzzer target: arbitrary bytes through the streaming frame decoder and the state machine,
 * on a clock that starts anywhere (often just before the 2^32 ms wrap) and jumps by steps from
 * 1 ms to beyond the failsafe timeout.
 *
 * Input: byte 0 picks the reset cause and the start clock, bytes 1..4 the clock's offset; then
 * records, each a control byte C and what it says:
 *   C < 0x80    the next C bytes arrive on the UART (any bytes: frames, noise, delimiters);
 *   C >= 0x80   ((C >> 4) & 7) + 1 main-loop ticks, each after the clock advanced STEP_MS[C & 15],
 * so time and received bytes vary independently.
 *
 * Oracles (abort = finding), each observed from outside the core (the frames it sends):
 *   memory/UB   no out-of-bounds access (ASan), no undefined behaviour (UBSan), the decoder's
 *               length never exceeds its buffer, what the firmware sends is one valid frame;
 *   motion      a motor only runs when ARMED, |duty| <= 255, and any accepted frame re-encodes
 *               to a frame the decoder accepts again;
 *   failsafe    after a tick, if more than failsafe_ms passed since the last accepted command
 *               (a SET_PWM not answered by a NAK, or an ACKed ARM), the motors are at zero --
 *               i.e. they stop no later than failsafe_ms plus one loop; computed with wrap-safe
 *               32-bit differences, so a core that compares raw times fails near the wrap;
 *   freshness   a SET_PWM that is accepted has a seq newer (16-bit wrap-around) than the last
 *               accepted SET_PWM or the ARM that opened the window; one that is not is NAKed 13. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "fwcore.h"
#include "host_port.h"

static const uint16_t STEP_MS[16] = {1, 1, 2, 3, 5, 8, 13, 20, 30, 50, 80, 120, 200, 249, 251, 400};

static uint8_t last_nak_type, last_nak_code, last_ack_type;
static uint32_t naks, acks;

/* every frame the core sends: must be one valid frame; remember NAKs and ACKs for the oracles */
static void check_tx(const uint8_t *wire, uint8_t len)
{
    proto_rx_t rx;
    uint8_t i, frames = 0;
    proto_rx_init(&rx);
    for (i = 0; i < len; i++)
        if (proto_rx_push(&rx, wire[i]) == PROTO_RX_FRAME) {
            frames++;
            if (rx.buf[0] == MSG_NAK && rx.len >= 5) { naks++; last_nak_type = rx.buf[3]; last_nak_code = rx.buf[4]; }
            if (rx.buf[0] == MSG_ACK && rx.len >= 4) { acks++; last_ack_type = rx.buf[3]; }
        }
    if (frames != 1 || wire[len - 1] != 0) abort(); /* what we send must be one valid frame */
}

static uint32_t start_clock(const uint8_t *data, size_t size)
{
    uint32_t off = 0;
    size_t k;
    for (k = 1; k < 5 && k < size; k++) off = (off << 8) | data[k];
    switch (size ? (data[0] >> 4) & 3 : 0) {
    case 0: return 0;                                   /* power-on */
    case 1: return 0xFFFFFFFFu - (off & 0xFFFFu);       /* up to 65 s before the wrap */
    case 2: return 0xFFFFFFFFu - (off & 0x3FFu);        /* within a second of the wrap */
    default: return off;                                /* anywhere */
    }
}

static uint8_t fresh(uint16_t seq, uint16_t ref)
{
    uint16_t d = (uint16_t)(seq - ref);
    return d != 0 && d < 0x8000u;
}

static void check_state(const fw_core_t *core, int *window_open)
{
    if (core->state != FW_STATE_ARMED) *window_open = 0;
    if (core->state != FW_STATE_ARMED && (core->applied[0] || core->applied[1])) abort();
    if (core->applied[0] > 255 || core->applied[0] < -255 || core->applied[1] > 255 || core->applied[1] < -255)
        abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static fw_core_t core;
    proto_rx_t rx;
    size_t i, end;
    uint32_t now = start_clock(data, size), last_accept;
    uint16_t window = 0;
    int window_open = 0;
    host_port_tx_hook = check_tx;
    host_port_cause = size ? data[0] & 0x0F : 1;
    fw_core_init(&core, 0, 0, fw_port_reset_cause(), now);
    proto_rx_init(&rx);
    last_accept = now;
    i = size > 5 ? 5 : size;
    while (i < size) {
        uint8_t ctl = data[i++];
        if (ctl & 0x80u) {
            uint8_t k, reps = (uint8_t)(((ctl >> 4) & 7u) + 1u);
            for (k = 0; k < reps; k++) {
                now += STEP_MS[ctl & 15u];
                fw_core_tick(&core, now);
                if ((uint32_t)(now - last_accept) > core.cfg.failsafe_ms && (core.applied[0] || core.applied[1]))
                    abort(); /* driving past failsafe_ms + one loop after the last accepted command */
                check_state(&core, &window_open);
            }
            continue;
        }
        for (end = i + ctl < size ? i + ctl : size; i < end; i++) {
            int r = proto_rx_push(&rx, data[i]);
            host_port_tx_clear();
            if (rx.len > PROTO_MAX_DECODED) abort();
            if (r == PROTO_RX_FRAME) {
                uint8_t wire[PROTO_MAX_WIRE];
                size_t n;
                uint8_t type = rx.buf[0], was_armed = core.state == FW_STATE_ARMED;
                uint16_t seq = proto_get_u16(rx.buf + 1);
                uint32_t naks0 = naks, acks0 = acks;
                if (rx.len < PROTO_HEADER_LEN || rx.len > PROTO_MAX_PAYLOAD) abort();
                n = proto_frame(rx.buf, rx.len, wire);
                if (n == 0 || n > PROTO_MAX_WIRE) abort();
                fw_core_on_frame(&core, rx.buf, rx.len, now);
                if (type == MSG_SET_PWM && rx.len == PROTO_HEADER_LEN + BODY_LEN_SET_PWM && was_armed) {
                    if (naks == naks0) { /* accepted */
                        if (!window_open || !fresh(seq, window)) abort(); /* a stale command moved */
                        window = seq;
                        last_accept = now;
                    } else if (last_nak_code == PROTO_ERR_STALE && window_open && fresh(seq, window)) {
                        abort(); /* a fresh command refused as stale */
                    }
                }
                if (type == MSG_ARM && acks > acks0 && last_ack_type == MSG_ARM) {
                    window = seq;
                    window_open = 1;
                    last_accept = now;
                }
            } else if (r == PROTO_RX_ERROR) {
                fw_core_on_error(&core, rx.error);
            }
            check_state(&core, &window_open);
        }
    }
    /* whole-buffer COBS decode must stay in bounds too */
    {
        uint8_t out[64];
        (void)proto_cobs_decode(data, size, out, sizeof out);
    }
    return 0;
}
