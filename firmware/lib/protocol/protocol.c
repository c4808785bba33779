/* protocol.c -- see protocol.h and docs/protocol.md. */
#include "protocol.h"
#ifdef __AVR__
#include <util/crc16.h>
#endif

uint16_t proto_crc16_update(uint16_t crc, uint8_t byte)
{
#ifdef __AVR__
    /* avr-libc's hand-written step for poly 0x1021 MSB first (XMODEM uses the same step
     * with init 0; with init 0xFFFF it is CCITT-FALSE): ~20 cycles a byte, no table. */
    return _crc_xmodem_update(crc, byte);
#else
    /* CRC-16/CCITT-FALSE (poly 0x1021, MSB first), table-free byte step. */
    crc = (uint16_t)((crc >> 8) | (crc << 8));
    crc ^= byte;
    crc ^= (uint16_t)((crc & 0xFFu) >> 4);
    crc ^= (uint16_t)(crc << 12);
    crc ^= (uint16_t)((crc & 0xFFu) << 5);
    return crc;
#endif
}

uint16_t proto_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    for (i = 0; i < len; i++) crc = proto_crc16_update(crc, data[i]);
    return crc;
}

size_t proto_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap)
{
    size_t code_at = 0, o = 1, i;
    uint8_t code = 1;
    if (cap == 0) return 0;
    for (i = 0; i < len; i++) {
        if (in[i] != 0) {
            if (o >= cap) return 0;
            out[o++] = in[i];
            code++;
        }
        if (in[i] == 0 || (code == 0xFFu && i + 1 < len)) {
            out[code_at] = code;
            code = 1;
            if (o >= cap) return 0;
            code_at = o++;
        }
    }
    out[code_at] = code;
    return o;
}

int proto_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap)
{
    size_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i++];
        uint8_t k;
        if (code == 0) return -1;
        for (k = 1; k < code; k++) {
            if (i >= len || in[i] == 0 || o >= cap) return -1;
            out[o++] = in[i++];
        }
        if (code != 0xFFu && i < len) {
            if (o >= cap) return -1;
            out[o++] = 0;
        }
    }
    return (int)o;
}

size_t proto_frame(const uint8_t *payload, size_t len, uint8_t *out)
{
    uint8_t tmp[PROTO_MAX_DECODED];
    uint16_t crc;
    size_t i, n;
    if (len < PROTO_HEADER_LEN || len > PROTO_MAX_PAYLOAD) return 0;
    for (i = 0; i < len; i++) tmp[i] = payload[i];
    crc = proto_crc16(payload, len);
    tmp[len] = (uint8_t)(crc >> 8);
    tmp[len + 1] = (uint8_t)crc;
    n = proto_cobs_encode(tmp, len + PROTO_CRC_LEN, out, PROTO_MAX_ENCODED);
    if (n == 0) return 0;
    out[n] = 0;
    return n + 1;
}

void proto_rx_init(proto_rx_t *rx)
{
    rx->len = 0;
    rx->code = 0;
    rx->left = 0;
    rx->nbytes = 0;
    rx->error = 0;
    rx->crc = 0xFFFFu;
}

static void rx_emit(proto_rx_t *rx, uint8_t b)
{
    if (rx->len >= PROTO_MAX_DECODED) {
        rx->error = PROTO_ERR_OVERSIZE;
        return;
    }
    rx->buf[rx->len++] = b;
    rx->crc = proto_crc16_update(rx->crc, b);
}

int proto_rx_push(proto_rx_t *rx, uint8_t b)
{
    if (b == 0) {
        uint8_t err = rx->error;
        if (rx->nbytes == 0) return PROTO_RX_NONE; /* empty frame: resync filler */
        rx->nbytes = 0;
        if (err == 0) {
            if (rx->left != 0) err = PROTO_ERR_COBS;
            else if (rx->len < PROTO_HEADER_LEN + PROTO_CRC_LEN) err = PROTO_ERR_SHORT;
            else if (rx->crc != 0) err = PROTO_ERR_CRC;
        }
        if (err != 0) {
            rx->error = err;
            rx->len = 0;
            return PROTO_RX_ERROR;
        }
        rx->len = (uint8_t)(rx->len - PROTO_CRC_LEN);
        return PROTO_RX_FRAME;
    }
    if (rx->nbytes == 0) { /* first byte of a new frame */
        rx->len = 0;
        rx->code = 0;
        rx->left = 0;
        rx->error = 0;
        rx->crc = 0xFFFFu;
    }
    if (rx->nbytes < 0xFFu) rx->nbytes++;
    if (rx->error != 0) return PROTO_RX_NONE; /* discard until the delimiter */
    if (rx->nbytes > PROTO_MAX_ENCODED) {
        rx->error = PROTO_ERR_OVERSIZE;
        return PROTO_RX_NONE;
    }
    if (rx->left == 0) { /* a code byte */
        if (rx->code != 0 && rx->code != 0xFFu) rx_emit(rx, 0);
        rx->code = b;
        rx->left = (uint8_t)(b - 1u);
    } else {
        rx_emit(rx, b);
        rx->left--;
    }
    return PROTO_RX_NONE;
}

uint8_t proto_put_config(uint8_t *p, const proto_config_t *c)
{
    proto_put_u16(p + 0, c->failsafe_ms);
    p[2] = c->pwm_limit;
    proto_put_u16(p + 3, c->slew_per_s);
    proto_put_u16(p + 5, c->telemetry_ms);
    proto_put_u16(p + 7, c->battery_min_mv);
    return BODY_LEN_CONFIG;
}

void proto_get_config(const uint8_t *p, proto_config_t *c)
{
    c->failsafe_ms = proto_get_u16(p + 0);
    c->pwm_limit = p[2];
    c->slew_per_s = proto_get_u16(p + 3);
    c->telemetry_ms = proto_get_u16(p + 5);
    c->battery_min_mv = proto_get_u16(p + 7);
}

uint8_t proto_put_telemetry(uint8_t *p, const proto_telemetry_t *t)
{
    p[0] = t->state;
    proto_put_u16(p + 1, t->seq_applied);
    proto_put_u16(p + 3, (uint16_t)t->duty_right);
    proto_put_u16(p + 5, (uint16_t)t->duty_left);
    proto_put_u16(p + 7, t->battery_mv);
    proto_put_u32(p + 9, t->time_ms);
    p[13] = t->last_error;
    proto_put_u16(p + 14, t->rx_ok);
    proto_put_u16(p + 16, t->err_crc);
    proto_put_u16(p + 18, t->err_frame);
    proto_put_u16(p + 20, t->err_rejected);
    proto_put_u16(p + 22, t->err_overflow);
    proto_put_u16(p + 24, t->failsafe_count);
    p[26] = t->reset_cause;
    return BODY_LEN_TELEMETRY;
}

uint8_t proto_put_info(uint8_t *p, const proto_info_t *i)
{
    p[0] = i->protocol_version;
    p[1] = i->fw_major;
    p[2] = i->fw_minor;
    p[3] = i->fw_patch;
    p[4] = i->board;
    p[5] = i->driver;
    p[6] = i->pwm_max;
    p[7] = i->state;
    p[8] = i->reset_cause;
    proto_put_config(p + 9, &i->config);
    return BODY_LEN_INFO;
}
