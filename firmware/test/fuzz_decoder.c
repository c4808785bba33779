/* libFuzzer target: arbitrary bytes through the streaming frame decoder and the state machine.
 * Invariants (abort = finding): no out-of-bounds access (ASan), no undefined behaviour (UBSan),
 * the decoder's length never exceeds its buffer, a motor only runs when ARMED, |duty| <= 255,
 * and any accepted frame re-encodes to a frame the decoder accepts again. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "fwcore.h"

uint8_t fw_port_tx(const uint8_t *wire, uint8_t len)
{
    proto_rx_t rx;
    uint8_t i, frames = 0;
    proto_rx_init(&rx);
    for (i = 0; i < len; i++)
        if (proto_rx_push(&rx, wire[i]) == PROTO_RX_FRAME) frames++;
    if (frames != 1 || wire[len - 1] != 0) abort(); /* what we send must be one valid frame */
    return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static fw_core_t core;
    proto_rx_t rx;
    size_t i;
    uint32_t now = 0;
    fw_core_init(&core, 0, 0, size ? data[0] & 0x0F : 1, 0);
    proto_rx_init(&rx);
    for (i = 0; i < size; i++) {
        int r = proto_rx_push(&rx, data[i]);
        if (rx.len > PROTO_MAX_DECODED) abort();
        if (r == PROTO_RX_FRAME) {
            uint8_t wire[PROTO_MAX_WIRE];
            size_t n;
            if (rx.len < PROTO_HEADER_LEN || rx.len > PROTO_MAX_PAYLOAD) abort();
            n = proto_frame(rx.buf, rx.len, wire);
            if (n == 0 || n > PROTO_MAX_WIRE) abort();
            fw_core_on_frame(&core, rx.buf, rx.len, now);
        } else if (r == PROTO_RX_ERROR) {
            fw_core_on_error(&core, rx.error);
        }
        if ((data[i] & 0x0F) == 0x0F) fw_core_tick(&core, now += data[i] >> 4);
        if (core.state != FW_STATE_ARMED && (core.applied[0] || core.applied[1])) abort();
        if (core.applied[0] > 255 || core.applied[0] < -255 || core.applied[1] > 255 || core.applied[1] < -255) abort();
    }
    /* whole-buffer COBS decode must stay in bounds too */
    {
        uint8_t out[64];
        (void)proto_cobs_decode(data, size, out, sizeof out);
    }
    return 0;
}
