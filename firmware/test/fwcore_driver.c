/* fwcore_driver -- runs lib/fwcore + lib/protocol on the host, driven by line commands, so the
 * Python firmware model can be checked against the real C state machine (tests/firmware).
 *   init CAUSE     re-initialise (reset cause, e.g. 1 power-on, 8 watchdog) at the current time
 *   t MS           advance the clock to MS, ticking every millisecond (as the firmware loop does)
 *   rx HEX         feed received bytes
 *   batt MV        battery voltage
 *   state          -> "state S R L SEQ RX_OK CRC FRAME REJECTED OVERFLOW FAILSAFES STALE"
 *   tx             -> "tx HEX" (bytes transmitted since the last "tx")
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fwcore.h"
#include "host_port.h"

static fw_core_t core;
static proto_rx_t rx;
static uint32_t now;
#define txbuf host_port_txbuf
#define txlen host_port_txlen

int main(void)
{
    static char line[70000];
    fw_core_init(&core, 0, 0, 1, 0);
    proto_rx_init(&rx);
    while (fgets(line, sizeof line, stdin)) {
        if (!strncmp(line, "init ", 5)) {
            host_port_cause = (uint8_t)atoi(line + 5);
            fw_core_init(&core, 0, 0, fw_port_reset_cause(), now);
            proto_rx_init(&rx);
        } else if (!strncmp(line, "t ", 2)) {
            uint32_t t = (uint32_t)strtoul(line + 2, NULL, 10);
            while (now < t) fw_core_tick(&core, ++now);
        } else if (!strncmp(line, "rx ", 3)) {
            const char *p = line + 3;
            unsigned v;
            while (sscanf(p, "%2x", &v) == 1) {
                int r = proto_rx_push(&rx, (uint8_t)v);
                if (r == PROTO_RX_FRAME) fw_core_on_frame(&core, rx.buf, rx.len, now);
                else if (r == PROTO_RX_ERROR) fw_core_on_error(&core, rx.error);
                p += 2;
            }
        } else if (!strncmp(line, "batt ", 5)) {
            fw_core_set_battery(&core, (uint16_t)atoi(line + 5));
        } else if (!strncmp(line, "state", 5)) {
            printf("state %u %d %d %u %u %u %u %u %u %u %u\n", core.state, core.applied[0], core.applied[1],
                   core.seq_applied, core.rx_ok, core.err_crc, core.err_frame, core.err_rejected, core.err_overflow,
                   core.failsafe_count, core.err_stale);
        } else if (!strncmp(line, "tx", 2)) {
            size_t i;
            printf("tx ");
            for (i = 0; i < txlen; i++) printf("%02x", txbuf[i]);
            printf("\n");
            txlen = 0;
        }
        fflush(stdout);
    }
    return 0;
}
