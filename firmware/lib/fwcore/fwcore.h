/*
 * fwcore.h -- the firmware's safety state machine, independent of the hardware.
 *
 * Compiled into the AVR firmware (firmware/src/main.cpp supplies the UART, the
 * motor outputs and the clock) and into host programs (unit tests, the fuzzer and
 * the state-machine driver that the Python model is checked against). What it needs
 * from the platform is declared in fw_port.h.
 *
 * States (docs/protocol.md, "State machine"):
 *   DISARMED  boot state; motors off; SET_PWM rejected (NAK 7).
 *   ARMED     SET_PWM applied (clamped to pwm_limit, slewed); a valid SET_PWM must
 *             arrive within failsafe_ms or the state becomes FAILSAFE. Freshness: a SET_PWM
 *             whose seq is not newer (int16 wrap-around difference <= 0) than the last one
 *             applied, or than the ARM that opened the window, is rejected (NAK 13), so a
 *             bridge that buffers and re-sends old frames cannot keep the robot driving.
 *   FAILSAFE  motors off at once (no slew); ARM needed to drive again.
 *   FAULT     motors off; entered at boot after a watchdog reset of the firmware itself
 *             (fw_reset_classify: not a bootloader's watchdog exit) and when the battery
 *             stays below battery_min_mv for 500 ms; ARM refused (NAK 9); STOP clears
 *             it once the cause is gone.
 * Units: time in ms of the firmware clock (millis), duties in PWM counts -255..255
 * (positive = wheel forward), battery in mV.
 */
#ifndef FWCORE_H
#define FWCORE_H

#include <stdint.h>
#include "fw_port.h"
#include "protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FW_VERSION_MAJOR 1u
#define FW_VERSION_MINOR 1u
#define FW_VERSION_PATCH 0u

#define FW_PWM_MAX 255
#define FW_DEFAULT_FAILSAFE_MS 250u
#define FW_DEFAULT_PWM_LIMIT 255u
#define FW_DEFAULT_SLEW_PER_S 0u
#define FW_DEFAULT_TELEMETRY_MS 50u
#define FW_DEFAULT_BATTERY_MIN_MV 0u
#define FW_LOW_BATTERY_MS 500u      /* battery below the minimum this long -> FAULT */
#define FW_FAILSAFE_MIN_MS 20u
#define FW_FAILSAFE_MAX_MS 5000u
#define FW_TELEMETRY_MIN_MS 10u
#define FW_TELEMETRY_MAX_MS 1000u

#define FW_RIGHT 0
#define FW_LEFT 1

#define FW_RESET_PORF 0x01u
#define FW_RESET_EXTRF 0x02u
#define FW_RESET_BORF 0x04u
#define FW_RESET_WDRF 0x08u

/* What the platform found at boot, before anything cleared it (main.cpp, .init3). A bootloader
 * between the reset and the firmware changes what MCUSR says:
 *   Optiboot 4.4 (Uno, new Nano, the Arduino IDE's hex) clears MCUSR and passes nothing on; it
 *     leaves its own upload window through a watchdog reset, so every DTR reset reaches the
 *     firmware as "MCUSR 0", and r2 holds whatever the firmware had in it before the reset;
 *   Optiboot >= 4.6 clears MCUSR and passes the flags it read in r2 (6.x: WDRF alone after its
 *     own window timed out; 8.0 keeps MCUSR and passes EXTRF|WDRF for that);
 *   ATmegaBOOT (old Nano) leaves MCUSR alone and jumps to the firmware.
 * So WDRF from MCUSR or r2 alone cannot tell the firmware's own hang from the bootloader's exit;
 * the firmware's watchdog interrupt (it runs before the watchdog reset) can, and sets wdt_fired. */
typedef struct {
    uint8_t mcusr;     /* MCUSR as the firmware found it (0: a bootloader cleared it) */
    uint8_t r2;        /* r2 at the reset vector */
    uint8_t r2_valid;  /* 1: the bootloader passes its MCUSR in r2 (fw_reset_r2_valid) */
    uint8_t wdt_fired; /* 1: the firmware's watchdog interrupt ran just before this reset */
} fw_boot_flags_t;

/* 1 when the bootloader's version word (the last flash word: Optiboot's .version, major in the
 * high byte) is that of an Optiboot that passes the reset flags in r2 (4.6 and later). 0xFFFF
 * (erased: no bootloader there, or ATmegaBOOT) and 4.4 do not. */
uint8_t fw_reset_r2_valid(uint16_t boot_version_word);
/* The reset cause to report (FW_RESET_* bits) from what the platform found at boot: WDRF only for
 * a watchdog reset of the firmware itself, never for a bootloader leaving through its watchdog. */
uint8_t fw_reset_classify(const fw_boot_flags_t *b);

typedef struct {
    proto_config_t cfg;
    uint8_t state;            /* FW_STATE_* */
    uint8_t board, driver, reset_cause;
    uint8_t last_error;
    uint8_t low_batt;         /* battery below minimum since low_batt_since_ms */
    uint16_t seq_applied;
    uint16_t seq_fresh;       /* SET_PWM must be newer than this: the last applied or the ARM seq */
    uint16_t err_stale;       /* stale SET_PWM rejected (saturating; also counted in err_rejected) */
    uint16_t telem_seq;
    int16_t target[2];        /* requested duty after pwm_limit, counts (right, left) */
    int16_t applied[2];       /* duty driven now, after slew, counts */
    uint16_t slew_acc;        /* slew remainder, counts*ms/s */
    uint16_t battery_mv;
    uint16_t rx_ok, err_crc, err_frame, err_rejected, err_overflow, failsafe_count;
    uint32_t last_cmd_ms, last_tick_ms, last_telem_ms, low_batt_since_ms;
} fw_core_t;

/* The platform (fw_port.h) supplies fw_port_tx() and fw_port_reset_cause(). */

void fw_core_init(fw_core_t *c, uint8_t board, uint8_t driver, uint8_t reset_cause, uint32_t now_ms);
/* Sends INFO with seq 0: the banner the host waits for after opening the port. */
void fw_core_banner(fw_core_t *c);
/* A valid frame (CRC checked) from proto_rx_push. */
void fw_core_on_frame(fw_core_t *c, const uint8_t *payload, uint8_t len, uint32_t now_ms);
/* A discarded frame or a lost byte: PROTO_ERR_CRC, _COBS, _OVERSIZE, _SHORT, _RX_OVERFLOW. */
void fw_core_on_error(fw_core_t *c, uint8_t err);
/* Call often (every loop): failsafe, slew, battery fault, periodic telemetry. */
void fw_core_tick(fw_core_t *c, uint32_t now_ms);
void fw_core_set_battery(fw_core_t *c, uint16_t mv);
void fw_core_send_telemetry(fw_core_t *c, uint32_t now_ms);

#ifdef __cplusplus
}
#endif
#endif
