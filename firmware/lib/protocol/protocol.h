/*
 * protocol.h -- wire protocol v1 between the host and the robot firmware.
 *
 * The one definition of the protocol is docs/protocol.md; this file and
 * host/link/protocol.py implement it and are kept byte-compatible by
 * firmware/lib/protocol/test_vectors.json, which both test suites read.
 *
 * Frame on the wire:   COBS( payload || crc16_be(payload) )  0x00
 *   payload = type (u8) | seq (u16 LE) | body (message specific, LE fields)
 *   CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0,
 *   check("123456789") = 0x29B1, appended most significant byte first, so the
 *   CRC over payload||crc is 0 (the receiver checks this residue while decoding).
 *
 * Sizes: payload 3..PROTO_MAX_PAYLOAD bytes, encoded frame (without the 0x00)
 * at most PROTO_MAX_ENCODED bytes. Longer frames are discarded (PROTO_ERR_OVERSIZE).
 *
 * Pure C99, no allocation, no globals: compiled for the AVR (firmware) and for
 * the host (unit tests, fuzzer, state-machine driver).
 */
#ifndef PROTOCOL_H
#define PROTOCOL_H

#include <stdint.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PROTO_VERSION 1u

#define PROTO_HEADER_LEN 3u         /* type + seq */
#define PROTO_CRC_LEN 2u
#define PROTO_MAX_PAYLOAD 30u       /* type + seq + body, bytes */
#define PROTO_MAX_DECODED (PROTO_MAX_PAYLOAD + PROTO_CRC_LEN)      /* 32 */
#define PROTO_MAX_ENCODED (PROTO_MAX_DECODED + 1u)                 /* 33, COBS adds 1 below 254 */
#define PROTO_MAX_WIRE (PROTO_MAX_ENCODED + 1u)                    /* with the 0x00 delimiter */

/* ---- message types: host -> firmware (0x01..0x7F) ---- */
#define MSG_HELLO 0x01u        /* body: none            -> INFO */
#define MSG_ARM 0x02u          /* body: none            -> ACK | NAK */
#define MSG_SET_PWM 0x03u      /* body: i16 right, i16 left (PWM counts, -255..255) -> nothing | NAK;
                                  seq must be newer than the last applied (or the ARM), else NAK 13 */
#define MSG_STOP 0x04u         /* body: none            -> ACK (always succeeds) */
#define MSG_CONFIG 0x05u       /* body: proto_config_t  -> ACK | NAK */
#define MSG_GET_TELEMETRY 0x06u/* body: none            -> TELEMETRY */
#define MSG_PING 0x07u         /* body: u32 token       -> PONG */

/* ---- message types: firmware -> host (0x81..0xFF) ---- */
#define MSG_INFO 0x81u         /* banner at boot (seq 0) and reply to HELLO */
#define MSG_ACK 0x82u          /* body: u8 acked type; seq = request seq */
#define MSG_NAK 0x83u          /* body: u8 rejected type, u8 error code; seq = request seq */
#define MSG_TELEMETRY 0x84u    /* periodic (seq = telemetry counter) and on request */
#define MSG_PONG 0x85u         /* body: u32 token, u32 firmware time ms */

/* body lengths (bytes after the 3-byte header) */
#define BODY_LEN_SET_PWM 4u
#define BODY_LEN_CONFIG 9u
#define BODY_LEN_PING 4u
#define BODY_LEN_INFO 18u
#define BODY_LEN_ACK 1u
#define BODY_LEN_NAK 2u
#define BODY_LEN_TELEMETRY 27u
#define BODY_LEN_PONG 8u

/* ---- numbered error codes (docs/protocol.md, "Error codes") ---- */
#define PROTO_OK 0u
#define PROTO_ERR_CRC 1u          /* CRC mismatch: frame discarded */
#define PROTO_ERR_COBS 2u         /* malformed COBS (code byte points past the end) */
#define PROTO_ERR_OVERSIZE 3u     /* more than PROTO_MAX_ENCODED bytes before 0x00 */
#define PROTO_ERR_SHORT 4u        /* decoded frame shorter than header + CRC */
#define PROTO_ERR_UNKNOWN_TYPE 5u /* valid frame, unknown message type */
#define PROTO_ERR_LENGTH 6u       /* valid frame, wrong body length for its type */
#define PROTO_ERR_NOT_ARMED 7u    /* SET_PWM while DISARMED/FAILSAFE/FAULT */
#define PROTO_ERR_RANGE 8u        /* a field is out of its documented range */
#define PROTO_ERR_FAULT 9u        /* ARM refused: FAULT state (low battery, watchdog reset) */
#define PROTO_ERR_RX_OVERFLOW 10u /* UART receive ring overflowed: bytes lost */
#define PROTO_ERR_TX_OVERFLOW 11u /* transmit ring full: an outgoing frame was dropped */
#define PROTO_ERR_FAILSAFE 12u    /* failsafe timeout expired: motors stopped */
#define PROTO_ERR_STALE 13u       /* SET_PWM whose seq is not newer than the last one applied */
#define PROTO_ERR_COUNT 14u

/* ---- firmware states (host.interfaces.FirmwareState) ---- */
#define FW_STATE_DISARMED 0u
#define FW_STATE_ARMED 1u
#define FW_STATE_FAILSAFE 2u
#define FW_STATE_FAULT 3u

/* CONFIG body (all little endian). Ranges are checked by the firmware. */
typedef struct {
    uint16_t failsafe_ms;     /* 20..5000 ms, default 250 */
    uint8_t pwm_limit;        /* 0..255 counts: |applied duty| <= pwm_limit, default 255 */
    uint16_t slew_per_s;      /* 0 = off, else max change in counts per second, default 0 */
    uint16_t telemetry_ms;    /* 0 = only on request, else 10..1000 ms, default 50 */
    uint16_t battery_min_mv;  /* 0 = off, else FAULT below this for 500 ms, default 0 */
} proto_config_t;

/* TELEMETRY body */
typedef struct {
    uint8_t state;            /* FW_STATE_* */
    uint16_t seq_applied;     /* seq of the last SET_PWM applied */
    int16_t duty_right;       /* applied duty after limit and slew, counts -255..255 */
    int16_t duty_left;
    uint16_t battery_mv;      /* battery voltage, mV */
    uint32_t time_ms;         /* firmware clock (millis), ms */
    uint8_t last_error;       /* most recent PROTO_ERR_* (0 = none) */
    uint16_t rx_ok;           /* valid frames received (wraps) */
    uint16_t err_crc;         /* PROTO_ERR_CRC count (saturating) */
    uint16_t err_frame;       /* COBS/OVERSIZE/SHORT count (saturating) */
    uint16_t err_rejected;    /* NAKs sent (saturating), stale SET_PWM (NAK 13) included */
    uint16_t err_overflow;    /* RX + TX overflow count (saturating) */
    uint16_t failsafe_count;  /* times the failsafe fired (saturating) */
    uint8_t reset_cause;      /* MCUSR at boot: 1 PORF, 2 EXTRF, 4 BORF, 8 WDRF */
} proto_telemetry_t;

/* INFO body */
typedef struct {
    uint8_t protocol_version; /* PROTO_VERSION */
    uint8_t fw_major, fw_minor, fw_patch;
    uint8_t board;            /* 1 uno, 2 nano (new bootloader), 3 nano (old bootloader), 0 host */
    uint8_t driver;           /* 1 L298N/L293D, 2 TB6612, 3 dual-PWM, 0 none */
    uint8_t pwm_max;          /* 255 */
    uint8_t state;            /* FW_STATE_* */
    uint8_t reset_cause;      /* as in telemetry */
    proto_config_t config;    /* active configuration */
} proto_info_t;

/* CRC-16/CCITT-FALSE, incremental: crc = proto_crc16_update(crc, byte), start 0xFFFF. */
uint16_t proto_crc16_update(uint16_t crc, uint8_t byte);
uint16_t proto_crc16(const uint8_t *data, size_t len);

/* COBS encode `len` bytes into `out` (capacity `cap`); returns encoded length
 * (no delimiter) or 0 if it does not fit. Output never contains 0x00. */
size_t proto_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);
/* COBS decode (input without delimiter); returns decoded length, or -1 on malformed
 * input or if the output does not fit in `cap`. */
int proto_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);

/* Build a complete wire frame (COBS + CRC + trailing 0x00) from a payload of
 * `len` bytes (3..PROTO_MAX_PAYLOAD); returns the wire length or 0 on error.
 * `out` must hold PROTO_MAX_WIRE bytes. */
size_t proto_frame(const uint8_t *payload, size_t len, uint8_t *out);

/* Streaming receiver: decodes COBS and checks the CRC byte by byte, so a frame is
 * ready as soon as its 0x00 delimiter arrives. Fixed-size state, no allocation. */
typedef struct {
    uint8_t buf[PROTO_MAX_DECODED]; /* decoded payload || crc */
    uint8_t len;                    /* decoded bytes so far */
    uint8_t code;                   /* current COBS code byte (0 = expecting one) */
    uint8_t left;                   /* data bytes left in the current COBS group */
    uint8_t nbytes;                 /* encoded bytes seen in this frame */
    uint8_t error;                  /* sticky error for the current frame */
    uint16_t crc;                   /* running CRC over decoded bytes */
} proto_rx_t;

#define PROTO_RX_NONE 0   /* byte consumed, no frame yet */
#define PROTO_RX_FRAME 1  /* a valid frame: payload in rx->buf[0..rx->len) */
#define PROTO_RX_ERROR 2  /* a frame was discarded: code in rx->error */

void proto_rx_init(proto_rx_t *rx);
/* Feed one received byte. Returns PROTO_RX_*. After PROTO_RX_FRAME, rx->buf holds
 * the payload (rx->len bytes, CRC stripped) until the next call. An empty frame
 * (0x00 0x00) is ignored, so senders may prefix a 0x00 to resynchronise. */
int proto_rx_push(proto_rx_t *rx, uint8_t byte);

/* Little-endian field helpers. */
static inline uint16_t proto_get_u16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static inline int16_t proto_get_i16(const uint8_t *p) { return (int16_t)proto_get_u16(p); }
static inline uint32_t proto_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline void proto_put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static inline void proto_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}

/* The freshness rule for SET_PWM (docs/protocol.md, "Sequence numbers"): 1 if `seq` is newer
 * than `ref` in 16-bit wrap-around order, i.e. (int16_t)(seq - ref) > 0. */
static inline uint8_t proto_seq_newer(uint16_t seq, uint16_t ref)
{
    return (int16_t)(uint16_t)(seq - ref) > 0;
}

/* Body encoders/decoders (body = bytes after the header). Return body length. */
uint8_t proto_put_config(uint8_t *body, const proto_config_t *c);
void proto_get_config(const uint8_t *body, proto_config_t *c);
uint8_t proto_put_telemetry(uint8_t *body, const proto_telemetry_t *t);
uint8_t proto_put_info(uint8_t *body, const proto_info_t *i);

#ifdef __cplusplus
}
#endif
#endif /* PROTOCOL_H */
