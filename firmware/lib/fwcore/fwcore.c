/* fwcore.c -- see fwcore.h. No allocation, no globals. */
#include "fwcore.h"

static void sat_inc(uint16_t *v)
{
    if (*v != 0xFFFFu) (*v)++;
}

static void send_payload(fw_core_t *c, uint8_t *payload, uint8_t len)
{
    uint8_t wire[PROTO_MAX_WIRE];
    uint8_t n = (uint8_t)proto_frame(payload, len, wire);
    if (n == 0 || !fw_port_tx(wire, n)) {
        sat_inc(&c->err_overflow);
        c->last_error = PROTO_ERR_TX_OVERFLOW;
    }
}

static void header(uint8_t *p, uint8_t type, uint16_t seq)
{
    p[0] = type;
    proto_put_u16(p + 1, seq);
}

static void send_ack(fw_core_t *c, uint8_t type, uint16_t seq)
{
    uint8_t p[PROTO_HEADER_LEN + BODY_LEN_ACK];
    header(p, MSG_ACK, seq);
    p[3] = type;
    send_payload(c, p, sizeof p);
}

static void send_nak(fw_core_t *c, uint8_t type, uint16_t seq, uint8_t err)
{
    uint8_t p[PROTO_HEADER_LEN + BODY_LEN_NAK];
    sat_inc(&c->err_rejected);
    c->last_error = err;
    header(p, MSG_NAK, seq);
    p[3] = type;
    p[4] = err;
    send_payload(c, p, sizeof p);
}

static void send_info(fw_core_t *c, uint16_t seq)
{
    uint8_t p[PROTO_HEADER_LEN + BODY_LEN_INFO];
    proto_info_t i;
    i.protocol_version = PROTO_VERSION;
    i.fw_major = FW_VERSION_MAJOR;
    i.fw_minor = FW_VERSION_MINOR;
    i.fw_patch = FW_VERSION_PATCH;
    i.board = c->board;
    i.driver = c->driver;
    i.pwm_max = FW_PWM_MAX;
    i.state = c->state;
    i.reset_cause = c->reset_cause;
    i.config = c->cfg;
    header(p, MSG_INFO, seq);
    proto_put_info(p + PROTO_HEADER_LEN, &i);
    send_payload(c, p, sizeof p);
}

void fw_core_send_telemetry(fw_core_t *c, uint32_t now_ms)
{
    uint8_t p[PROTO_HEADER_LEN + BODY_LEN_TELEMETRY];
    proto_telemetry_t t;
    t.state = c->state;
    t.seq_applied = c->seq_applied;
    t.duty_right = c->applied[FW_RIGHT];
    t.duty_left = c->applied[FW_LEFT];
    t.battery_mv = c->battery_mv;
    t.time_ms = now_ms;
    t.last_error = c->last_error;
    t.rx_ok = c->rx_ok;
    t.err_crc = c->err_crc;
    t.err_frame = c->err_frame;
    t.err_rejected = c->err_rejected;
    t.err_overflow = c->err_overflow;
    t.failsafe_count = c->failsafe_count;
    t.reset_cause = c->reset_cause;
    header(p, MSG_TELEMETRY, c->telem_seq++);
    proto_put_telemetry(p + PROTO_HEADER_LEN, &t);
    send_payload(c, p, sizeof p);
}

static void motors_off(fw_core_t *c)
{
    c->target[FW_RIGHT] = c->target[FW_LEFT] = 0;
    c->applied[FW_RIGHT] = c->applied[FW_LEFT] = 0;
    c->slew_acc = 0;
}

static void default_config(proto_config_t *cfg)
{
    cfg->failsafe_ms = FW_DEFAULT_FAILSAFE_MS;
    cfg->pwm_limit = FW_DEFAULT_PWM_LIMIT;
    cfg->slew_per_s = FW_DEFAULT_SLEW_PER_S;
    cfg->telemetry_ms = FW_DEFAULT_TELEMETRY_MS;
    cfg->battery_min_mv = FW_DEFAULT_BATTERY_MIN_MV;
}

void fw_core_init(fw_core_t *c, uint8_t board, uint8_t driver, uint8_t reset_cause, uint32_t now_ms)
{
    uint8_t *raw = (uint8_t *)c;
    uint16_t k;
    for (k = 0; k < sizeof *c; k++) raw[k] = 0;
    default_config(&c->cfg);
    c->board = board;
    c->driver = driver;
    c->reset_cause = reset_cause;
    c->state = (reset_cause & FW_RESET_WDRF) ? FW_STATE_FAULT : FW_STATE_DISARMED;
    c->last_cmd_ms = c->last_tick_ms = c->last_telem_ms = now_ms;
}

uint8_t fw_reset_r2_valid(uint16_t boot_version_word)
{
    return (uint8_t)(boot_version_word != 0xFFFFu && boot_version_word >= 0x0406u);
}

uint8_t fw_reset_classify(const fw_boot_flags_t *b)
{
    uint8_t f = (uint8_t)((b->mcusr ? b->mcusr : (b->r2_valid ? b->r2 : 0u)) & 0x0Fu);
    if (f & FW_RESET_PORF)
        f = (uint8_t)(f & ~FW_RESET_WDRF); /* power-on: RAM (the interrupt's marker) is noise */
    else if (b->wdt_fired)
        f = (uint8_t)(f | FW_RESET_WDRF); /* the firmware hung: its watchdog interrupt saw it */
    else if (b->mcusr == 0u || (f & FW_RESET_EXTRF))
        /* WDRF that a bootloader passed on (Optiboot 6: alone; 8: with EXTRF) without the
         * interrupt having run is the bootloader leaving its upload window, not a fault */
        f = (uint8_t)(f & ~FW_RESET_WDRF);
    return f;
}

void fw_core_banner(fw_core_t *c)
{
    send_info(c, 0);
}

static uint8_t config_valid(const proto_config_t *n)
{
    if (n->failsafe_ms < FW_FAILSAFE_MIN_MS || n->failsafe_ms > FW_FAILSAFE_MAX_MS) return 0;
    if (n->telemetry_ms != 0 &&
        (n->telemetry_ms < FW_TELEMETRY_MIN_MS || n->telemetry_ms > FW_TELEMETRY_MAX_MS))
        return 0;
    return 1;
}

static int16_t clamp_limit(int16_t v, uint8_t lim)
{
    if (v > (int16_t)lim) return (int16_t)lim;
    if (v < -(int16_t)lim) return (int16_t)-(int16_t)lim;
    return v;
}

static uint8_t body_len_ok(uint8_t type, uint8_t blen)
{
    switch (type) {
    case MSG_SET_PWM: return blen == BODY_LEN_SET_PWM;
    case MSG_CONFIG: return blen == BODY_LEN_CONFIG;
    case MSG_PING: return blen == BODY_LEN_PING;
    default: return blen == 0;
    }
}

void fw_core_on_frame(fw_core_t *c, const uint8_t *p, uint8_t len, uint32_t now_ms)
{
    uint8_t type, blen;
    uint16_t seq;
    const uint8_t *body;
    if (len < PROTO_HEADER_LEN) { /* cannot happen after proto_rx_push, kept for safety */
        fw_core_on_error(c, PROTO_ERR_SHORT);
        return;
    }
    type = p[0];
    seq = proto_get_u16(p + 1);
    body = p + PROTO_HEADER_LEN;
    blen = (uint8_t)(len - PROTO_HEADER_LEN);
    c->rx_ok++; /* wraps: the host uses differences */
    if (type < MSG_HELLO || type > MSG_PING) {
        send_nak(c, type, seq, PROTO_ERR_UNKNOWN_TYPE);
        return;
    }
    if (!body_len_ok(type, blen)) {
        send_nak(c, type, seq, PROTO_ERR_LENGTH);
        return;
    }
    switch (type) {
    case MSG_SET_PWM: {
        int16_t r = proto_get_i16(body), l = proto_get_i16(body + 2);
        if (r > FW_PWM_MAX || r < -FW_PWM_MAX || l > FW_PWM_MAX || l < -FW_PWM_MAX) {
            send_nak(c, type, seq, PROTO_ERR_RANGE);
            return;
        }
        if (c->state != FW_STATE_ARMED) {
            send_nak(c, type, seq, PROTO_ERR_NOT_ARMED);
            return;
        }
        if (!proto_seq_newer(seq, c->seq_fresh)) { /* replayed or reordered: not newer */
            sat_inc(&c->err_stale);
            send_nak(c, type, seq, PROTO_ERR_STALE);
            return;
        }
        c->target[FW_RIGHT] = clamp_limit(r, c->cfg.pwm_limit);
        c->target[FW_LEFT] = clamp_limit(l, c->cfg.pwm_limit);
        if (c->cfg.slew_per_s == 0) {
            c->applied[FW_RIGHT] = c->target[FW_RIGHT];
            c->applied[FW_LEFT] = c->target[FW_LEFT];
        }
        c->seq_applied = seq;
        c->seq_fresh = seq;
        c->last_cmd_ms = now_ms;
        return;
    }
    case MSG_ARM:
        if (c->state == FW_STATE_FAULT) {
            send_nak(c, type, seq, PROTO_ERR_FAULT);
            return;
        }
        motors_off(c);
        c->state = FW_STATE_ARMED;
        c->seq_fresh = seq; /* a new window: only SET_PWM sent after this ARM count */
        c->last_cmd_ms = now_ms;
        c->last_tick_ms = now_ms;
        send_ack(c, type, seq);
        return;
    case MSG_STOP:
        motors_off(c);
        if (!(c->state == FW_STATE_FAULT && c->low_batt &&
              (uint32_t)(now_ms - c->low_batt_since_ms) >= FW_LOW_BATTERY_MS))
            c->state = FW_STATE_DISARMED;
        send_ack(c, type, seq);
        return;
    case MSG_CONFIG: {
        proto_config_t n;
        proto_get_config(body, &n);
        if (!config_valid(&n)) {
            send_nak(c, type, seq, PROTO_ERR_RANGE);
            return;
        }
        c->cfg = n;
        c->target[FW_RIGHT] = clamp_limit(c->target[FW_RIGHT], n.pwm_limit);
        c->target[FW_LEFT] = clamp_limit(c->target[FW_LEFT], n.pwm_limit);
        c->applied[FW_RIGHT] = clamp_limit(c->applied[FW_RIGHT], n.pwm_limit);
        c->applied[FW_LEFT] = clamp_limit(c->applied[FW_LEFT], n.pwm_limit);
        send_ack(c, type, seq);
        return;
    }
    case MSG_GET_TELEMETRY:
        fw_core_send_telemetry(c, now_ms);
        return;
    case MSG_PING: {
        uint8_t q[PROTO_HEADER_LEN + BODY_LEN_PONG];
        header(q, MSG_PONG, seq);
        q[3] = body[0]; q[4] = body[1]; q[5] = body[2]; q[6] = body[3];
        proto_put_u32(q + 7, now_ms);
        send_payload(c, q, sizeof q);
        return;
    }
    default: /* MSG_HELLO */
        send_info(c, seq);
        return;
    }
}

void fw_core_on_error(fw_core_t *c, uint8_t err)
{
    c->last_error = err;
    if (err == PROTO_ERR_CRC) sat_inc(&c->err_crc);
    else if (err == PROTO_ERR_RX_OVERFLOW || err == PROTO_ERR_TX_OVERFLOW) sat_inc(&c->err_overflow);
    else sat_inc(&c->err_frame);
}

void fw_core_set_battery(fw_core_t *c, uint16_t mv)
{
    c->battery_mv = mv;
}

static int16_t step_toward(int16_t cur, int16_t target, uint16_t step)
{
    int16_t d = (int16_t)(target - cur);
    if (d > 0) return (uint16_t)d <= step ? target : (int16_t)(cur + (int16_t)step);
    if (d < 0) return (uint16_t)(-d) <= step ? target : (int16_t)(cur - (int16_t)step);
    return cur;
}

void fw_core_tick(fw_core_t *c, uint32_t now_ms)
{
    uint32_t elapsed = now_ms - c->last_tick_ms;
    c->last_tick_ms = now_ms;

    /* battery fault: below the minimum for FW_LOW_BATTERY_MS */
    if (c->cfg.battery_min_mv != 0 && c->battery_mv < c->cfg.battery_min_mv) {
        if (!c->low_batt) {
            c->low_batt = 1;
            c->low_batt_since_ms = now_ms;
        } else if ((uint32_t)(now_ms - c->low_batt_since_ms) >= FW_LOW_BATTERY_MS &&
                   c->state != FW_STATE_FAULT) {
            motors_off(c);
            c->state = FW_STATE_FAULT;
            c->last_error = PROTO_ERR_FAULT;
            fw_core_send_telemetry(c, now_ms);
        }
    } else {
        c->low_batt = 0;
    }

    if (c->state == FW_STATE_ARMED) {
        if ((uint32_t)(now_ms - c->last_cmd_ms) > c->cfg.failsafe_ms) {
            motors_off(c);
            c->state = FW_STATE_FAILSAFE;
            c->last_error = PROTO_ERR_FAILSAFE;
            sat_inc(&c->failsafe_count);
            fw_core_send_telemetry(c, now_ms);
        } else if (c->cfg.slew_per_s == 0) {
            c->applied[FW_RIGHT] = c->target[FW_RIGHT];
            c->applied[FW_LEFT] = c->target[FW_LEFT];
        } else if (elapsed != 0) {
            uint32_t acc;
            uint16_t step;
            if (elapsed > 1000u) elapsed = 1000u;
            acc = (uint32_t)c->slew_acc + (uint32_t)c->cfg.slew_per_s * elapsed;
            step = (uint16_t)((acc / 1000u) > 510u ? 510u : (acc / 1000u));
            c->slew_acc = (uint16_t)(acc % 1000u);
            c->applied[FW_RIGHT] = step_toward(c->applied[FW_RIGHT], c->target[FW_RIGHT], step);
            c->applied[FW_LEFT] = step_toward(c->applied[FW_LEFT], c->target[FW_LEFT], step);
        }
    } else {
        motors_off(c);
    }

    if (c->cfg.telemetry_ms != 0 && (uint32_t)(now_ms - c->last_telem_ms) >= c->cfg.telemetry_ms) {
        c->last_telem_ms = now_ms;
        fw_core_send_telemetry(c, now_ms);
    }
}
