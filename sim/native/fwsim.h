/* fwsim.h -- the real firmware core (firmware/lib/fwcore, lib/protocol) behind a simulated
 * serial wire on a virtual clock: what sim/firmware_model.py's FirmwareModel runs when the
 * compiled module is there (its Python port is the fallback and the reference). */
#ifndef FWSIM_H
#define FWSIM_H
#include <stdint.h>
#include "fwcore.h"
#include "protocol.h"

#define FWSIM_QUEUE 8192u /* bytes in flight each way (the Python model's deques are unbounded) */

typedef struct {
    double t[FWSIM_QUEUE];
    uint8_t b[FWSIM_QUEUE];
    uint32_t head, len;
} fwsim_queue_t;

typedef struct {
    fw_core_t core;
    proto_rx_t rx;
    fwsim_queue_t to_fw, to_host; /* (arrival time, byte) */
    double byte_s;                /* one byte's time on the wire, 10 bits */
    uint32_t tx_ring_bytes;       /* the firmware's transmit ring */
    double boot_delay_s;
    uint8_t board, driver;
    uint16_t battery_mv;
    double last_in_t, last_out_t, event_t, boot_t;
    uint32_t now_ms;
    uint8_t running;
    uint32_t lost_bytes;          /* dropped because a queue was full (never in a normal run) */
} fwsim_t;

void fwsim_init(fwsim_t *s, double now_s, double byte_s, uint32_t tx_ring_bytes, double boot_delay_s,
                uint8_t board, uint8_t driver, uint16_t battery_mv);
void fwsim_boot(fwsim_t *s, double t_s, uint8_t cause);
void fwsim_reset(fwsim_t *s, double t_s, uint8_t cause);   /* bytes to the firmware are lost */
void fwsim_set_battery(fwsim_t *s, uint16_t mv);
void fwsim_advance(fwsim_t *s, double t_from, double t_to); /* a VirtualClock hook */
void fwsim_host_write(fwsim_t *s, double now_s, const uint8_t *data, uint32_t n);
uint32_t fwsim_host_available(const fwsim_t *s, double now_s);
uint32_t fwsim_host_read(fwsim_t *s, double now_s, uint8_t *out, uint32_t size);
void fwsim_clear_to_host(fwsim_t *s);
void fwsim_motor_duty(const fwsim_t *s, double *out); /* (right, left) in [-1, 1] */
#endif
