/* host_port.h -- the host-compiled implementation of the firmware's HAL (lib/fwcore/fw_port.h),
 * shared by the unit tests, the fuzzer and the fwcore driver: transmitted frames go to a capture
 * buffer, the reset cause is a variable. */
#ifndef HOST_PORT_H
#define HOST_PORT_H

#include <stddef.h>
#include <stdint.h>
#include "fw_port.h"

#define HOST_PORT_TX_CAP 65536u

extern uint8_t host_port_txbuf[HOST_PORT_TX_CAP]; /* bytes sent since the last clear */
extern size_t host_port_txlen;
extern int host_port_tx_full;     /* 1: every fw_port_tx fails, as a full transmit ring does */
extern uint8_t host_port_cause;   /* what fw_port_reset_cause() returns (default 1, power-on) */
/* optional: called with every frame before it is queued (the fuzzer checks each one) */
extern void (*host_port_tx_hook)(const uint8_t *wire, uint8_t len);

static inline void host_port_tx_clear(void) { host_port_txlen = 0; }

#endif
