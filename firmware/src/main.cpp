/*
 * main.cpp -- robot firmware for the ATmega328P (Arduino Uno / Nano), on the Arduino core.
 *
 * The Arduino core supplies main(), init() (timer 0 fast PWM + millis(), timer 1/2,
 * ADC prescaler) and millis(). Everything time-critical is direct register access:
 *   - UART0: a lean interrupt-driven driver with 32 B receive / 64 B transmit rings
 *     (Arduino's HardwareSerial needs 2 x 64 B of RAM and ~1 KB of flash);
 *   - motor outputs: compare registers and port bits from include/config.h;
 *   - battery: the ADC is polled, never waited for.
 * Protocol and state machine live in lib/protocol and lib/fwcore (also compiled for
 * the host). The main loop never blocks; when idle the CPU sleeps until an interrupt.
 * No dynamic allocation; every object is static and fixed-size.
 */
#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "config.h"
#include "fw_port.h"
#include "fwcore.h"
#include "protocol.h"

/* ---- pin helpers: pins are "letter, bit" pairs from config.h ---- */
#define PIN_HIGH_(l, b) (PORT##l |= (uint8_t)_BV(b))
#define PIN_LOW_(l, b) (PORT##l &= (uint8_t)~_BV(b))
#define PIN_OUTPUT_(l, b) (DDR##l |= (uint8_t)_BV(b))
#define PIN_HIGH(...) PIN_HIGH_(__VA_ARGS__)
#define PIN_LOW(...) PIN_LOW_(__VA_ARGS__)
#define PIN_OUTPUT(...) PIN_OUTPUT_(__VA_ARGS__)
#define OCR_(t, c) OCR##t##c
#define OCR(t, c) OCR_(t, c)
#define TCCRA_(t, c) TCCR##t##A
#define TCCRA(t, c) TCCRA_(t, c)
#define COMBIT_(t, c) COM##t##c##1
#define COMBIT(t, c) COMBIT_(t, c)
/* PWM on: set the compare value and connect the output; PWM off: disconnect, pin low */
#define PWM_SET(t, c, v) do { OCR(t, c) = (v); TCCRA(t, c) |= (uint8_t)_BV(COMBIT(t, c)); } while (0)
#define PWM_OFF(t, c, ...) do { TCCRA(t, c) &= (uint8_t)~_BV(COMBIT(t, c)); PIN_LOW(__VA_ARGS__); } while (0)

static fw_core_t core;
static proto_rx_t rx;

/* ---- UART0 ---- */
static volatile uint8_t rx_ring[FW_RX_RING];
static volatile uint8_t rx_head, rx_tail, rx_lost;
static volatile uint8_t tx_ring[FW_TX_RING];
static volatile uint8_t tx_head, tx_tail;

ISR(USART_RX_vect)
{
    uint8_t b = UDR0;
    uint8_t h = (uint8_t)((rx_head + 1u) & (FW_RX_RING - 1u));
    if (h == rx_tail) {
        rx_lost = 1;
    } else {
        rx_ring[rx_head] = b;
        rx_head = h;
    }
}

ISR(USART_UDRE_vect)
{
    uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_ring[t];
    tx_tail = (uint8_t)((t + 1u) & (FW_TX_RING - 1u));
}

/* fw_port.h: the transmit half of the HAL */
extern "C" uint8_t fw_port_tx(const uint8_t *wire, uint8_t len)
{
    uint8_t h = tx_head;
    uint8_t used = (uint8_t)((h - tx_tail) & (FW_TX_RING - 1u));
    uint8_t i;
    if ((uint8_t)(FW_TX_RING - 1u - used) < len) return 0;
    for (i = 0; i < len; i++) {
        tx_ring[h] = wire[i];
        h = (uint8_t)((h + 1u) & (FW_TX_RING - 1u));
    }
    tx_head = h;
    UCSR0B |= (uint8_t)_BV(UDRIE0);
    return 1;
}

static void uart_init(void)
{
    /* U2X mode, as the Arduino core and bootloaders do: 250000 -> UBRR 7 (exact),
     * 115200 -> UBRR 16 (117647 baud, 2.1 % fast) */
    uint16_t ubrr = (uint16_t)(((F_CPU / 4UL / FW_BAUD) - 1UL) / 2UL);
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

/* ---- motor outputs ---- */
static int16_t out_applied[2];
static uint8_t out_state = 0xFFu;

#if FW_DRIVER == FW_DRIVER_L298N || FW_DRIVER == FW_DRIVER_TB6612
#define WHEEL_FN(name, PT, PC, PPIN, IN1, IN2, INV)                                  \
    static void name(int16_t d)                                                  \
    {                                                                            \
        uint8_t mag;                                                             \
        if (d == 0) {                                                            \
            PWM_OFF(PT, PC, PPIN);                                               \
            PIN_LOW(IN1);                                                        \
            PIN_LOW(IN2);                                                        \
            return;                                                              \
        }                                                                        \
        mag = (uint8_t)(d < 0 ? -d : d);                                         \
        if ((d > 0) != (INV != 0)) { PIN_LOW(IN2); PIN_HIGH(IN1); }              \
        else { PIN_LOW(IN1); PIN_HIGH(IN2); }                                    \
        PWM_SET(PT, PC, mag);                                              \
    }
WHEEL_FN(wheel_right, FW_R_PWM_TIMER, FW_R_PWM_CH, FW_R_PWM_PIN, FW_R_IN1, FW_R_IN2, FW_INVERT_RIGHT)
WHEEL_FN(wheel_left, FW_L_PWM_TIMER, FW_L_PWM_CH, FW_L_PWM_PIN, FW_L_IN1, FW_L_IN2, FW_INVERT_LEFT)
static void outputs_init(void)
{
    PIN_LOW(FW_R_PWM_PIN); PIN_LOW(FW_R_IN1); PIN_LOW(FW_R_IN2);
    PIN_LOW(FW_L_PWM_PIN); PIN_LOW(FW_L_IN1); PIN_LOW(FW_L_IN2);
    PIN_OUTPUT(FW_R_PWM_PIN); PIN_OUTPUT(FW_R_IN1); PIN_OUTPUT(FW_R_IN2);
    PIN_OUTPUT(FW_L_PWM_PIN); PIN_OUTPUT(FW_L_IN1); PIN_OUTPUT(FW_L_IN2);
#if FW_DRIVER == FW_DRIVER_TB6612
    PIN_LOW(FW_STBY);
    PIN_OUTPUT(FW_STBY);
#endif
}
#else /* dual-PWM */
#define WHEEL_FN(name, AT, AC, APIN, BT, BC, BPIN, INV)                              \
    static void name(int16_t d)                                                  \
    {                                                                            \
        uint8_t mag = (uint8_t)(d < 0 ? -d : d);                                 \
        if (d == 0) { PWM_OFF(AT, AC, APIN); PWM_OFF(BT, BC, BPIN); return; }    \
        if ((d > 0) != (INV != 0)) { PWM_OFF(BT, BC, BPIN); PWM_SET(AT, AC, mag); } \
        else { PWM_OFF(AT, AC, APIN); PWM_SET(BT, BC, mag); }              \
    }
WHEEL_FN(wheel_right, FW_R_PWM_TIMER, FW_R_PWM_CH, FW_R_PWM_PIN, FW_R_PWM2_TIMER, FW_R_PWM2_CH,
         FW_R_PWM2_PIN, FW_INVERT_RIGHT)
WHEEL_FN(wheel_left, FW_L_PWM_TIMER, FW_L_PWM_CH, FW_L_PWM_PIN, FW_L_PWM2_TIMER, FW_L_PWM2_CH,
         FW_L_PWM2_PIN, FW_INVERT_LEFT)
static void outputs_init(void)
{
    PIN_LOW(FW_R_PWM_PIN); PIN_LOW(FW_R_PWM2_PIN); PIN_LOW(FW_L_PWM_PIN); PIN_LOW(FW_L_PWM2_PIN);
    PIN_OUTPUT(FW_R_PWM_PIN); PIN_OUTPUT(FW_R_PWM2_PIN);
    PIN_OUTPUT(FW_L_PWM_PIN); PIN_OUTPUT(FW_L_PWM2_PIN);
}
#endif

static void outputs_update(void)
{
    if (core.applied[FW_RIGHT] != out_applied[FW_RIGHT]) {
        out_applied[FW_RIGHT] = core.applied[FW_RIGHT];
        wheel_right(out_applied[FW_RIGHT]);
    }
    if (core.applied[FW_LEFT] != out_applied[FW_LEFT]) {
        out_applied[FW_LEFT] = core.applied[FW_LEFT];
        wheel_left(out_applied[FW_LEFT]);
    }
    if (core.state != out_state) {
        out_state = core.state;
#if FW_DRIVER == FW_DRIVER_TB6612
        if (out_state == FW_STATE_ARMED) PIN_HIGH(FW_STBY);
        else PIN_LOW(FW_STBY);
#endif
    }
}

/* ---- reset cause (fw_reset_classify in lib/fwcore): MCUSR, r2, and the watchdog interrupt's
 * marker, saved before the C runtime runs (.init3: after the stack, before .data/.bss), since a
 * bootloader may have cleared MCUSR and C code may reuse r2 ---- */
#define WDT_MARKER 0x57444F47UL /* written only by the watchdog interrupt, just before its reset */
static volatile uint32_t wdt_marker __attribute__((section(".noinit")));
static fw_boot_flags_t boot_flags __attribute__((section(".noinit")));
extern "C" void fw_early_init(void) __attribute__((naked, used, section(".init3")));
extern "C" void fw_early_init(void)
{
    uint8_t r2;
    __asm__ __volatile__("mov %0, r2" : "=r"(r2));
    boot_flags.r2 = r2;
    boot_flags.mcusr = MCUSR;
    boot_flags.wdt_fired = (uint8_t)(wdt_marker == WDT_MARKER);
    wdt_marker = 0;
    MCUSR = 0;
    wdt_disable(); /* a watchdog reset leaves the watchdog running at 16 ms */
}

/* fw_port.h: the classified reset cause. The bootloader's version word is the last flash word
 * (Optiboot's .version; 0xFFFF without Optiboot): it says whether r2 means anything. */
extern "C" uint8_t fw_port_reset_cause(void)
{
    fw_boot_flags_t b = boot_flags;
    b.r2_valid = fw_reset_r2_valid(pgm_read_word((uint16_t)(FLASHEND - 1u)));
    return fw_reset_classify(&b);
}

#if FW_WATCHDOG
/* Interrupt-and-reset mode: the first timeout of the watchdog (the main loop stopped feeding it
 * for 120 ms) runs this, and the reset follows within 16 ms. It stops the motors at once and
 * leaves the marker by which the next boot tells its own hang from a bootloader's watchdog exit
 * (Optiboot leaves its upload window through a watchdog reset, and hides MCUSR). A hang with
 * interrupts off skips it: the reset still comes (WDE), reported only when MCUSR survives. */
ISR(WDT_vect)
{
    wdt_marker = WDT_MARKER;
    wheel_right(0);
    wheel_left(0);
#if FW_DRIVER == FW_DRIVER_TB6612
    PIN_LOW(FW_STBY);
#endif
    wdt_enable(WDTO_15MS);
    for (;;) {
    }
}

static void watchdog_start(void)
{
    /* WDTO_120MS with WDIE: interrupt first, then reset. WDE and the prescaler change only in
     * the 4 cycles after WDCE|WDE is written, hence the two stores back to back. */
    uint8_t sreg = SREG;
    cli();
    __asm__ __volatile__("wdr\n\t"
                         "sts %0, %1\n\t"
                         "sts %0, %2\n\t"
                         :
                         : "n"(_SFR_MEM_ADDR(WDTCSR)), "r"((uint8_t)(_BV(WDCE) | _BV(WDE))),
                           "r"((uint8_t)(_BV(WDIE) | _BV(WDE) | _BV(WDP1) | _BV(WDP0))));
    SREG = sreg;
}
#endif

/* ---- battery ADC (polled) ---- */
static uint16_t batt_mv;

/* every 16 ms: read the finished conversion, filter, start the next one. The scale is a
 * multiply and shift (no 32-bit division in the main loop: it would delay commands). */
#define BATT_SCALE_Q16 ((uint32_t)((FW_BATT_FULL_SCALE_MV * 65536UL + 511UL) / 1023UL))
static void adc_poll(uint32_t now_ms)
{
    static uint8_t last_ms;
    if ((uint8_t)((uint8_t)now_ms - last_ms) < 16u || (ADCSRA & _BV(ADSC))) return;
    last_ms = (uint8_t)now_ms;
    {
        uint16_t raw = ADC;
        uint16_t mv = (uint16_t)(((uint32_t)raw * BATT_SCALE_Q16) >> 16);
        batt_mv = batt_mv == 0 ? mv : (uint16_t)(((uint32_t)batt_mv * 3u + mv) >> 2);
        fw_core_set_battery(&core, batt_mv);
    }
    ADCSRA |= _BV(ADSC);
}

void setup(void)
{
    outputs_init();
#if FW_DRIVER != FW_DRIVER_DUALPWM
    TCCR1B = 0; /* timer 1 and 2 are unused: stop them (saves power and simulation time) */
#endif
    TCCR2B = 0;
    ADMUX = _BV(REFS0) | FW_BATT_ADC_CHANNEL;
    ADCSRA |= _BV(ADEN) | _BV(ADSC);
    uart_init();
    fw_core_init(&core, FW_BOARD, FW_DRIVER, fw_port_reset_cause(), millis());
    proto_rx_init(&rx);
    outputs_update();
#if FW_WATCHDOG
    watchdog_start();
#endif
    fw_core_banner(&core);
}

void loop(void)
{
    while (rx_tail != rx_head) {
        uint8_t t = rx_tail;
        uint8_t b = rx_ring[t];
        int r;
        rx_tail = (uint8_t)((t + 1u) & (FW_RX_RING - 1u));
        r = proto_rx_push(&rx, b);
        if (r == PROTO_RX_FRAME) {
#if FW_TEST_HOOKS
            /* test builds only (make -C firmware test-elf): type 0x7E hangs the main loop so
             * the simavr tests can watch the watchdog reset the board; type 0x7D leaves WDRF in
             * r2 and waits (feeding the watchdog) for an external reset, the stale r2 that
             * Optiboot 4.4 hands on (tests/firmware/test_reset_cause.py) */
            if (rx.buf[0] == 0x7Eu)
                for (;;) {
                }
            if (rx.buf[0] == 0x7Du) {
                __asm__ __volatile__("ldi r24, 0x08\n\tmov r2, r24" ::: "r24", "r2");
                for (;;) wdt_reset();
            }
#endif
            fw_core_on_frame(&core, rx.buf, rx.len, millis());
            outputs_update();
        } else if (r == PROTO_RX_ERROR) {
            fw_core_on_error(&core, rx.error);
        }
    }
    if (rx_lost) {
        rx_lost = 0;
        fw_core_on_error(&core, PROTO_ERR_RX_OVERFLOW);
    }
    {
        uint32_t now = millis();
        fw_core_tick(&core, now);
        outputs_update();
        adc_poll(now);
    }
#if FW_WATCHDOG
    wdt_reset();
#endif
    /* sleep until the next interrupt (UART byte, 1 ms timer tick) unless bytes wait */
    set_sleep_mode(SLEEP_MODE_IDLE);
    cli();
    if (rx_tail == rx_head) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}
