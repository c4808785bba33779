/* fwsim.c -- see fwsim.h. A line-by-line port of FirmwareModel's wire and clock in
 * sim/firmware_model.py (same float expressions, so the timing is the same to the bit),
 * around the C state machine and frame decoder the board runs. */
#include <math.h>
#include "fwsim.h"

/* fwcore's platform hook has no context argument: the model being run (one thread). */
static fwsim_t *current;

static void q_push(fwsim_t *s, fwsim_queue_t *q, double t, uint8_t b)
{
    if (q->len == FWSIM_QUEUE) {
        s->lost_bytes++;
        return;
    }
    q->t[(q->head + q->len) % FWSIM_QUEUE] = t;
    q->b[(q->head + q->len) % FWSIM_QUEUE] = b;
    q->len++;
}

static uint8_t q_pop(fwsim_queue_t *q)
{
    uint8_t b = q->b[q->head];
    q->head = (q->head + 1u) % FWSIM_QUEUE;
    q->len--;
    return b;
}

static double q_front(const fwsim_queue_t *q) { return q->t[q->head]; }

uint8_t fw_port_tx(const uint8_t *wire, uint8_t len)
{
    fwsim_t *s = current;
    fwsim_queue_t *q = &s->to_host;
    double t = s->event_t, start;
    uint32_t in_flight = 0, i;
    /* arrival times only grow: count the bytes still on the wire from the newest back */
    while (in_flight < q->len && q->t[(q->head + q->len - 1u - in_flight) % FWSIM_QUEUE] > t + 1e-12)
        in_flight++;
    if (in_flight + len > s->tx_ring_bytes - 1u) return 0;
    start = t > s->last_out_t ? t : s->last_out_t;
    for (i = 0; i < len; i++) q_push(s, q, start + (i + 1) * s->byte_s, wire[i]);
    s->last_out_t = start + len * s->byte_s;
    return 1;
}

void fwsim_init(fwsim_t *s, double now_s, double byte_s, uint32_t tx_ring_bytes, double boot_delay_s,
                uint8_t board, uint8_t driver, uint16_t battery_mv)
{
    s->to_fw.head = s->to_fw.len = 0;
    s->to_host.head = s->to_host.len = 0;
    s->byte_s = byte_s;
    s->tx_ring_bytes = tx_ring_bytes;
    s->boot_delay_s = boot_delay_s;
    s->board = board;
    s->driver = driver;
    s->battery_mv = battery_mv;
    s->last_in_t = s->last_out_t = -INFINITY;
    s->event_t = now_s;
    s->lost_bytes = 0;
    fwsim_boot(s, now_s, 0x01u);
}

void fwsim_boot(fwsim_t *s, double t_s, uint8_t cause)
{
    current = s;
    s->boot_t = t_s + s->boot_delay_s;
    s->now_ms = 0;
    s->running = s->boot_delay_s <= 0;
    s->event_t = t_s;
    fw_core_init(&s->core, s->board, s->driver, cause, 0);
    proto_rx_init(&s->rx);
    fw_core_set_battery(&s->core, s->battery_mv);
    if (s->running) fw_core_banner(&s->core);
}

void fwsim_reset(fwsim_t *s, double t_s, uint8_t cause)
{
    s->to_fw.head = s->to_fw.len = 0;
    fwsim_boot(s, t_s, cause);
}

void fwsim_set_battery(fwsim_t *s, uint16_t mv)
{
    s->battery_mv = mv;
    fw_core_set_battery(&s->core, mv);
}

void fwsim_advance(fwsim_t *s, double t_from, double t_to)
{
    const double eps = 1e-12;
    (void)t_from;
    current = s;
    for (;;) {
        double next_tick, next_byte, t;
        if (!s->running) {
            if (s->boot_t <= t_to + eps) {
                s->event_t = s->boot_t;
                s->running = 1;
                fw_core_banner(&s->core);
                continue;
            }
            /* bytes sent to a board that is still in its bootloader are lost */
            while (s->to_fw.len && q_front(&s->to_fw) <= t_to + eps) q_pop(&s->to_fw);
            break;
        }
        next_tick = s->boot_t + (s->now_ms + 1) / 1000.0;
        next_byte = s->to_fw.len ? q_front(&s->to_fw) : INFINITY;
        t = next_tick < next_byte ? next_tick : next_byte;
        if (t > t_to + eps) break;
        s->event_t = t;
        if (next_byte <= next_tick) {
            int r = proto_rx_push(&s->rx, q_pop(&s->to_fw));
            if (r == PROTO_RX_FRAME) fw_core_on_frame(&s->core, s->rx.buf, s->rx.len, s->now_ms);
            else if (r == PROTO_RX_ERROR) fw_core_on_error(&s->core, s->rx.error);
        } else {
            s->now_ms++;
            fw_core_tick(&s->core, s->now_ms);
        }
    }
    s->event_t = t_to;
}

void fwsim_host_write(fwsim_t *s, double now_s, const uint8_t *data, uint32_t n)
{
    double start = now_s > s->last_in_t ? now_s : s->last_in_t;
    uint32_t i;
    for (i = 0; i < n; i++) q_push(s, &s->to_fw, start + (i + 1) * s->byte_s, data[i]);
    s->last_in_t = start + n * s->byte_s;
}

uint32_t fwsim_host_available(const fwsim_t *s, double now_s)
{
    const fwsim_queue_t *q = &s->to_host;
    double now = now_s + 1e-12;
    uint32_t n = 0;
    while (n < q->len && !(q->t[(q->head + n) % FWSIM_QUEUE] > now)) n++;
    return n;
}

uint32_t fwsim_host_read(fwsim_t *s, double now_s, uint8_t *out, uint32_t size)
{
    uint32_t n = fwsim_host_available(s, now_s), i;
    if (size < n) n = size;
    for (i = 0; i < n; i++) out[i] = q_pop(&s->to_host);
    return n;
}

void fwsim_clear_to_host(fwsim_t *s) { s->to_host.head = s->to_host.len = 0; }

void fwsim_motor_duty(const fwsim_t *s, double *out)
{
    if (!s->running) {
        out[0] = out[1] = 0.0;
        return;
    }
    out[0] = s->core.applied[FW_RIGHT] / (double)FW_PWM_MAX;
    out[1] = s->core.applied[FW_LEFT] / (double)FW_PWM_MAX;
}
