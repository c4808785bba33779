/* Prints the pin configuration of one build as JSON (build/<env>/pins.json), compiled for
 * the host with the build's -D flags, so sim/avr.py decodes the outputs with the exact
 * configuration the firmware was built with. */
#include <stdio.h>
#include "config.h"

#define STR_(x) #x
#define STR(x) STR_(x)
#define PIN_JSON_(l, b) "[\"" #l "\", " #b "]"
#define PIN_JSON(...) PIN_JSON_(__VA_ARGS__)
#define PWM_JSON(t, c) "\"OCR" STR(t) STR(c) "\""

int main(void)
{
    printf("{\n  \"env\": \"%s\",\n  \"board\": %d,\n  \"driver\": %d,\n", FW_ENV_NAME, FW_BOARD, FW_DRIVER);
    printf("  \"invert_right\": %d,\n  \"invert_left\": %d,\n  \"watchdog\": %d,\n", FW_INVERT_RIGHT,
           FW_INVERT_LEFT, FW_WATCHDOG);
    printf("  \"baud\": %lu,\n  \"batt_adc_channel\": %d,\n  \"batt_full_scale_mv\": %lu,\n",
           (unsigned long)FW_BAUD, FW_BATT_ADC_CHANNEL, (unsigned long)FW_BATT_FULL_SCALE_MV);
    printf("  \"right\": {\"pwm\": %s, \"pwm_pin\": %s", PWM_JSON(FW_R_PWM_TIMER, FW_R_PWM_CH), PIN_JSON(FW_R_PWM_PIN));
#if FW_DRIVER == FW_DRIVER_DUALPWM
    printf(", \"pwm2\": %s, \"pwm2_pin\": %s},\n", PWM_JSON(FW_R_PWM2_TIMER, FW_R_PWM2_CH), PIN_JSON(FW_R_PWM2_PIN));
    printf("  \"left\": {\"pwm\": %s, \"pwm_pin\": %s", PWM_JSON(FW_L_PWM_TIMER, FW_L_PWM_CH), PIN_JSON(FW_L_PWM_PIN));
    printf(", \"pwm2\": %s, \"pwm2_pin\": %s},\n", PWM_JSON(FW_L_PWM2_TIMER, FW_L_PWM2_CH), PIN_JSON(FW_L_PWM2_PIN));
#else
    printf(", \"in1\": %s, \"in2\": %s},\n", PIN_JSON(FW_R_IN1), PIN_JSON(FW_R_IN2));
    printf("  \"left\": {\"pwm\": %s, \"pwm_pin\": %s", PWM_JSON(FW_L_PWM_TIMER, FW_L_PWM_CH), PIN_JSON(FW_L_PWM_PIN));
    printf(", \"in1\": %s, \"in2\": %s},\n", PIN_JSON(FW_L_IN1), PIN_JSON(FW_L_IN2));
#endif
#ifdef FW_STBY
    printf("  \"stby\": %s\n}\n", PIN_JSON(FW_STBY));
#else
    printf("  \"stby\": null\n}\n");
#endif
    return 0;
}
