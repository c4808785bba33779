/*
 * fw_port.h -- what the firmware core needs from the platform: a small HAL.
 *
 * lib/fwcore (the state machine) and lib/protocol (the codec) never include a platform
 * header; they call these functions, which each platform implements once:
 *   src/main.cpp         the ATmega328P (UART transmit ring; MCUSR, r2 and the watchdog
 *                        interrupt's marker, classified by fw_reset_classify)
 *   test/host_port.c     the host-compiled unit tests, the fuzzer and the fwcore driver
 *                        (transmit capture buffer, a settable reset cause)
 * So the dependency runs one way: platform -> fwcore -> fw_port.h, never fwcore -> main.cpp.
 */
#ifndef FW_PORT_H
#define FW_PORT_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Queue one complete wire frame (COBS + CRC + 0x00) for transmission; return 1 if queued,
 * 0 if there was no room (the core counts it as PROTO_ERR_TX_OVERFLOW). Must not block. */
uint8_t fw_port_tx(const uint8_t *wire, uint8_t len);

/* The cause of the last reset, as MCUSR bits: 1 power-on, 2 external (DTR), 4 brown-out,
 * 8 watchdog of the firmware itself; 0 when a bootloader cleared MCUSR and passed nothing on
 * (Optiboot 4.4). Read once at boot and passed to fw_core_init (WDRF boots into FAULT). */
uint8_t fw_port_reset_cause(void);

#ifdef __cplusplus
}
#endif
#endif
