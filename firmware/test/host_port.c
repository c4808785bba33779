/* host_port.c -- see host_port.h. */
#include <string.h>
#include "host_port.h"

uint8_t host_port_txbuf[HOST_PORT_TX_CAP];
size_t host_port_txlen;
int host_port_tx_full;
uint8_t host_port_cause = 1u;
void (*host_port_tx_hook)(const uint8_t *wire, uint8_t len);

uint8_t fw_port_tx(const uint8_t *wire, uint8_t len)
{
    if (host_port_tx_hook) host_port_tx_hook(wire, len);
    if (host_port_tx_full || host_port_txlen + len > HOST_PORT_TX_CAP) return 0;
    memcpy(host_port_txbuf + host_port_txlen, wire, len);
    host_port_txlen += len;
    return 1;
}

uint8_t fw_port_reset_cause(void)
{
    return host_port_cause;
}
