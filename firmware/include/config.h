/*
 * config.h -- the one build-time configuration header of the firmware.
 *
 * Selected per build with -D flags (firmware/Makefile and firmware/platformio.ini
 * pass the same ones; tests/firmware/test_build_consistency.py checks it):
 *   FW_BOARD   1 = Arduino Uno, 2 = Nano (new bootloader), 3 = Nano (old bootloader)
 *   FW_DRIVER  1 = L298N / L293D (EN + IN1 + IN2 per wheel)
 *              2 = TB6612FNG     (PWM + IN1 + IN2 per wheel, shared STBY)
 *              3 = dual-PWM      (two PWM inputs per wheel: DRV8833, L9110S, BTS7960)
 *   FW_INVERT_RIGHT, FW_INVERT_LEFT   0/1: swap the wheel's direction (motor wired backwards)
 *   FW_WATCHDOG   0/1: AVR watchdog (default 1; 0 on the old Nano bootloader, see docs/bench.md)
 *   FW_BAUD       UART baud rate (default 250000, 8N1: exact on a 16 MHz AVR, see docs/bench.md)
 *
 * Pins are Arduino pin numbers of the ATmega328P (Uno and Nano share them) and are
 * given as (port letter, bit) so the firmware can write the registers directly.
 * Wheel order is always (right, left). "Forward" = IN1 high, IN2 low (before inversion).
 */
#ifndef FW_CONFIG_H
#define FW_CONFIG_H

#ifndef FW_BOARD
#define FW_BOARD 1
#endif
#ifndef FW_DRIVER
#define FW_DRIVER 1
#endif
#ifndef FW_INVERT_RIGHT
#define FW_INVERT_RIGHT 0
#endif
#ifndef FW_INVERT_LEFT
#define FW_INVERT_LEFT 0
#endif
#ifndef FW_WATCHDOG
#define FW_WATCHDOG 1
#endif
#ifndef FW_TEST_HOOKS
#define FW_TEST_HOOKS 0 /* 1 only in the simavr test build (make -C firmware test-elf) */
#endif
#ifndef FW_BAUD
#define FW_BAUD 250000UL
#endif

#define FW_DRIVER_L298N 1
#define FW_DRIVER_TB6612 2
#define FW_DRIVER_DUALPWM 3

/* PWM outputs are (timer, channel): 0,B = OC0B = D5; 0,A = OC0A = D6;
 * 1,A = OC1A = D9; 1,B = OC1B = D10. Timer 0 runs fast PWM at 976 Hz (Arduino core),
 * timer 1 phase-correct 8-bit at 490 Hz. */
#if FW_DRIVER == FW_DRIVER_L298N
/* L298N / L293D: ENA D5 (right PWM), IN1 D7, IN2 D8; ENB D6 (left PWM), IN3 D9, IN4 D10 */
#define FW_R_PWM_TIMER 0
#define FW_R_PWM_CH B
#define FW_R_PWM_PIN D, 5
#define FW_R_IN1 D, 7
#define FW_R_IN2 B, 0
#define FW_L_PWM_TIMER 0
#define FW_L_PWM_CH A
#define FW_L_PWM_PIN D, 6
#define FW_L_IN1 B, 1
#define FW_L_IN2 B, 2
#elif FW_DRIVER == FW_DRIVER_TB6612
/* TB6612FNG: PWMA D5 (right), AIN1 D7, AIN2 D8; PWMB D6 (left), BIN1 D9, BIN2 D10; STBY D4 */
#define FW_R_PWM_TIMER 0
#define FW_R_PWM_CH B
#define FW_R_PWM_PIN D, 5
#define FW_R_IN1 D, 7
#define FW_R_IN2 B, 0
#define FW_L_PWM_TIMER 0
#define FW_L_PWM_CH A
#define FW_L_PWM_PIN D, 6
#define FW_L_IN1 B, 1
#define FW_L_IN2 B, 2
#define FW_STBY D, 4
#elif FW_DRIVER == FW_DRIVER_DUALPWM
/* dual-PWM: right forward D5 (OC0B), right reverse D6 (OC0A);
 *           left forward D9 (OC1A), left reverse D10 (OC1B). The idle input is held low. */
#define FW_R_PWM_TIMER 0
#define FW_R_PWM_CH B
#define FW_R_PWM_PIN D, 5
#define FW_R_PWM2_TIMER 0
#define FW_R_PWM2_CH A
#define FW_R_PWM2_PIN D, 6
#define FW_L_PWM_TIMER 1
#define FW_L_PWM_CH A
#define FW_L_PWM_PIN B, 1
#define FW_L_PWM2_TIMER 1
#define FW_L_PWM2_CH B
#define FW_L_PWM2_PIN B, 2
#else
#error "FW_DRIVER must be 1 (L298N/L293D), 2 (TB6612) or 3 (dual-PWM)"
#endif

/* Battery: A0 through a divider; FW_BATT_FULL_SCALE_MV is the battery voltage that reads
 * 1023 with the 5 V reference (20k over 10k divider: 3 x 5000 mV = 15000 mV). */
#define FW_BATT_ADC_CHANNEL 0
#ifndef FW_BATT_FULL_SCALE_MV
#define FW_BATT_FULL_SCALE_MV 15000UL
#endif

/* Buffers (bytes, powers of two): UART receive and transmit rings. */
#define FW_RX_RING 32
#define FW_TX_RING 64

#endif
