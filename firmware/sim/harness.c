/*
 * harness.c -- runs the real firmware .elf in simavr (ATmega328P, 16 MHz) for CI and the sim.
 *
 *   simavr-harness FIRMWARE.elf [--port N] [--free] [--realtime] [--adc0 MV]
 *   simavr-harness --boot BOOTLOADER.hex [FIRMWARE.elf] --dtr-reset --free --realtime [--port N]
 *
 * UART0 is bridged to a TCP server on 127.0.0.1 (pyserial "socket://127.0.0.1:N"); the port
 * (ephemeral with --port 0, the default) is printed on stdout as "port N". One client at a
 * time; a new connection replaces the old one (host restarts and reconnects). Bytes from the
 * client enter the simulated UART at the simulated baud rate (simavr's receive FIFO, with
 * flow control), so the wire is as fast as a real line at the firmware's UART rate (FW_BAUD,
 * from its UBRR) in simulated time.
 *
 * Bootloader (--boot HEX): the .hex (Optiboot, or the old Nano's ATmegaBOOT) is loaded where it
 * lives (the boot section, 0x7E00 / 0x7800) and the reset vector points there, as the BOOTRST
 * fuse of an Uno does; the application flash is erased (0xFF) unless an .elf is given too.
 * The bootloader writes the flash itself (SPM) when avrdude programs it over the TCP port.
 * --dtr-reset: every new client connection is an external reset (MCUSR.EXTRF), as opening a
 * USB serial port pulses DTR on an Uno: that is what starts the bootloader for avrdude
 * ("-P net:127.0.0.1:N") and for the host (socket://127.0.0.1:N).
 *
 * Back-pressure (lockstep): the harness buffers PENDING_SIZE bytes from the client; when the
 * host is further ahead of the simulated UART than that, "run" does not wait for bytes that do
 * not fit: the rest stays in the socket (TCP back-pressure) and is read while the UART drains,
 * in the same order and at the same simulated instants, so the run stays deterministic.
 *
 * Control channel: line commands on stdin, one reply line each on stdout.
 *   run C N [P] lockstep: wait until the client whose local port is P (if given) is the
 *              current one and N bytes arrived from it (N < 0: don't wait), run until
 *              cycle C, send the UART output to the client,
 *              reply "ok CYCLE TX_TOTAL" (TX_TOTAL: bytes sent to the current client)
 *   regs       "regs CYCLE HEX" with the data space 0x20..0xFF (I/O registers: PORTx, OCRxx...)
 *   lat        "lat N MEDIAN MAX" command-to-output latency in cycles: from the cycle the UART
 *              raised RXC for a frame's 0x00 delimiter to the first change of a motor-output
 *              register (OCR0A/B, OCR1A/B, TCCR0A, TCCR1A, PORTB, PORTD) after it, if that
 *              change came within 10 ms (frames that change nothing give no sample)
 *   latreset   clear the latency samples
 *   adc CH MV  set the voltage on ADC channel CH (mV at the pin)
 *   reset      external reset of the AVR (as a DTR pulse does)
 *   stat       "stat cycle=.. resets=.. crashed=.. rx=.. tx=.. dropped=.. conns=.." (resets: the
 *              firmware restarted by itself -- watchdog, crash to the reset vector)
 *   quit       exit
 * Without --free the simulation only advances on "run" (deterministic lockstep with the host's
 * virtual clock). With --free it runs continuously, paced to the wall clock with --realtime.
 * The harness exits when stdin closes, so it never outlives its parent.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include <arpa/inet.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_hex.h>
#include <sim_io.h>
#include <sim_irq.h>
#include <avr_uart.h>
#include <avr_adc.h>

#define F_CPU_HZ 16000000ULL
#define CHUNK_CYCLES 16000ULL /* 1 ms of simulated time between I/O checks */
#define PENDING_SIZE 8192
#define OUT_SIZE 65536
#define LAT_MAX 4096
#define LAT_WINDOW 160000ULL /* cycles = 10 ms */

static avr_t *avr;
static int trace; /* HARNESS_TRACE=1: log UART receive and output changes on stderr */
static FILE *ctl; /* control replies: the original stdout; simavr logs go to stderr */
static avr_uart_t *uart0;
static avr_irq_t *uart_in_irq;
static int listen_fd = -1, client_fd = -1;
static uint8_t pending[PENDING_SIZE];
static size_t pend_head, pend_len;
static uint8_t outbuf[OUT_SIZE];
static size_t out_len;
static int uart_xoff;
static long long conn_rx_total, conn_tx_total, dropped;
static int conns, resets, crashed, ext_resets;
static int client_port; /* peer port of the current client: identifies the connection */
static int dtr_reset;   /* --dtr-reset: a new connection resets the AVR (USB serial DTR) */
static long long run_need = -1; /* lockstep: bytes the host wrote before the current "run" */
static double wall_s(void);
static uint64_t last_delim_cycle, last_raise_time;
static int delim_open;
static unsigned rx_seen; /* uart0->input.read at the last check: bytes before it were looked at */
static uint32_t lat[LAT_MAX];
static int lat_n;
static uint8_t out_snap[8];
static const uint16_t out_regs[8] = {0x47, 0x48, 0x88, 0x8A, 0x44, 0x80, 0x25, 0x2B};
#define UCSR0B_ADDR 0xC1
#define RXEN0_BIT 4

static void die(const char *msg)
{
    fprintf(stderr, "simavr-harness: %s\n", msg);
    exit(2);
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (client_fd < 0) return; /* nobody listening: the byte is lost, as on a real wire */
    if (out_len < OUT_SIZE) outbuf[out_len++] = (uint8_t)value;
}
static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xoff = 1;
}
static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xoff = 0;
}
static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a; (void)how_long; /* never usleep inside simavr: we pace ourselves */
}

static void flush_out(void)
{
    size_t off = 0;
    if (client_fd < 0) { out_len = 0; return; }
    while (off < out_len) {
        ssize_t n = send(client_fd, outbuf + off, out_len - off, MSG_NOSIGNAL);
        if (n < 0) {
            if (errno == EINTR) continue;
            if (errno == EAGAIN || errno == EWOULDBLOCK) {
                struct pollfd p = {client_fd, POLLOUT, 0};
                poll(&p, 1, 100);
                continue;
            }
            close(client_fd);
            client_fd = -1;
            break;
        }
        off += (size_t)n;
        conn_tx_total += n;
    }
    out_len = 0;
}

static void feed_uart(void)
{
    while (pend_len > 0 && !uart_xoff) {
        uint8_t b = pending[pend_head];
        pend_head = (pend_head + 1) % PENDING_SIZE;
        pend_len--;
        if (!(avr->data[UCSR0B_ADDR] & (1u << RXEN0_BIT))) { /* receiver off: byte lost */
            dropped++;
            continue;
        }
        avr_raise_irq(uart_in_irq, b);
    }
}

static void accept_client(void)
{
    struct sockaddr_in peer;
    socklen_t plen = sizeof peer;
    int fd = accept(listen_fd, (struct sockaddr *)&peer, &plen);
    int one = 1;
    if (fd < 0) return;
    client_port = ntohs(peer.sin_port);
    if (client_fd >= 0) close(client_fd); /* newest client wins */
    client_fd = fd;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    conn_rx_total = conn_tx_total = 0;
    pend_len = 0;
    out_len = 0;
    conns++;
    if (dtr_reset) { /* opening the port pulses DTR: external reset, the bootloader runs */
        avr_reset(avr);
        rx_seen = uart0->input.read; /* the reset emptied the FIFO */
        avr->data[0x54] |= 0x02; /* MCUSR.EXTRF */
        ext_resets++;
    }
}

/* read what the client sent, as far as the pending buffer has room */
static void read_client(void)
{
    while (client_fd >= 0 && pend_len < PENDING_SIZE) {
        uint8_t tmp[1024];
        size_t room = PENDING_SIZE - pend_len, k;
        ssize_t n = recv(client_fd, tmp, room < sizeof tmp ? room : sizeof tmp, 0);
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
            close(client_fd);
            client_fd = -1;
            client_port = 0;
            conn_rx_total = conn_tx_total = 0;
            return;
        }
        if (n < 0) return;
        for (k = 0; k < (size_t)n; k++) pending[(pend_head + pend_len + k) % PENDING_SIZE] = tmp[k];
        pend_len += (size_t)n;
        conn_rx_total += n;
    }
}

static void check_outputs(void)
{
    int i, changed = 0;
    for (i = 0; i < 8; i++) {
        uint8_t v = avr->data[out_regs[i]];
        if (v != out_snap[i]) { out_snap[i] = v; changed = 1; }
    }
    if (changed && trace) fprintf(stderr, "out %llu\n", (unsigned long long)avr->cycle);
    if (changed && delim_open) {
        uint64_t d = avr->cycle - last_delim_cycle;
        delim_open = 0;
        /* a change more than 10 ms after the last frame was not caused by it (failsafe, slew) */
        if (d < LAT_WINDOW && lat_n < LAT_MAX) lat[lat_n++] = (uint32_t)d;
    }
}

static void check_rx(void)
{
    if (uart0->rxc_raise_time != last_raise_time) {
        last_raise_time = uart0->rxc_raise_time;
        if (trace) fprintf(stderr, "rxc %llu now %llu head %02x n %d\n", (unsigned long long)last_raise_time, (unsigned long long)avr->cycle, uart0->input.read != uart0->input.write ? uart0->input.buffer[uart0->input.read] & 0xFF : 0x100, (int)((uart0->input.write - uart0->input.read) & 63));
    }
    /* every byte the firmware took from the UART since the last check: simavr hands over up to
     * two a RXC, so looking only at the byte under RXC misses every other delimiter (a frame
     * sent behind a leading 0x00 has an even length and its closing 0x00 is the one missed) */
    while (rx_seen != uart0->input.read) {
        if ((uart0->input.buffer[rx_seen] & 0xFF) == 0) {
            last_delim_cycle = avr->cycle;
            delim_open = 1;
        }
        rx_seen = (rx_seen + 1) & 63; /* the FIFO holds 64 */
    }
}

/* back-pressure: the host wrote `need` bytes before this step but only PENDING_SIZE fit; read
 * more as the UART drains. When the buffer ran empty, the next bytes must be read before the
 * UART could take them (they are on their way: the host wrote them before sending "run"). */
static void refill(long long need)
{
    double t0 = wall_s();
    read_client();
    while (pend_len == 0 && client_fd >= 0 && conn_rx_total < need) {
        struct pollfd p = {client_fd, POLLIN, 0};
        if (wall_s() - t0 > 10.0) {
            fprintf(stderr, "simavr-harness: the host wrote %lld bytes, only %lld arrived within 10 s\n", need,
                    conn_rx_total);
            run_need = -1;
            return;
        }
        poll(&p, 1, 100);
        read_client();
    }
}

static void run_until(uint64_t target)
{
    avr_flashaddr_t prev_pc = avr->pc;
    while (avr->cycle < target) {
        int st = avr_run(avr);
        if (st == cpu_Crashed) { crashed = 1; return; }
        if (avr->pc == avr->reset_pc && prev_pc != avr->reset_pc) {
            resets++;
            rx_seen = uart0->input.read; /* the reset emptied the FIFO */
        }
        prev_pc = avr->pc;
        check_rx();
        check_outputs();
        if (pend_len < PENDING_SIZE / 2 && client_fd >= 0 && conn_rx_total < run_need) refill(run_need);
        if (uart_xoff == 0 && pend_len) feed_uart();
    }
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return x < y ? -1 : x > y;
}

static double wall_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* wait (polling sockets) until the client with peer port `port` (0: any) is connected and has
 * sent `need` bytes, or as many of them as the pending buffer holds (back-pressure: the rest is
 * read while the UART drains, see refill); gives up after 10 s */
static void wait_rx(long long need, int port)
{
    double t0 = wall_s();
    while ((port > 0 && client_port != port) ||
           (conn_rx_total < need && pend_len < PENDING_SIZE && wall_s() - t0 < 10.0)) {
        if (wall_s() - t0 >= 10.0) break;
        struct pollfd p[2] = {{listen_fd, POLLIN, 0}, {client_fd, POLLIN, 0}};
        int n = poll(p, client_fd >= 0 ? 2 : 1, 100);
        if (n <= 0) continue;
        if (p[0].revents & POLLIN) accept_client();
        if (client_fd >= 0 && (p[1].revents & (POLLIN | POLLHUP | POLLERR))) read_client();
    }
}

static char line[256];
static size_t line_len;

/* handle one command; returns 1 if it was "run" (reply deferred), -1 on quit */
static uint64_t run_target;
static int run_pending;

static int handle_command(char *cmd)
{
    if (strncmp(cmd, "run ", 4) == 0) {
        unsigned long long c = 0;
        long long need = -1;
        int port = 0;
        sscanf(cmd + 4, "%llu %lld %d", &c, &need, &port);
        if (need > 0 || port > 0) wait_rx(need, port);
        read_client();
        run_need = need;
        run_target = c;
        run_pending = 1;
        return 1;
    } else if (strcmp(cmd, "regs") == 0) {
        int a;
        fprintf(ctl, "regs %llu ", (unsigned long long)avr->cycle);
        for (a = 0x20; a < 0x100; a++) fprintf(ctl, "%02x", avr->data[a]);
        fprintf(ctl, "\n");
    } else if (strcmp(cmd, "lat") == 0) {
        static uint32_t tmp[LAT_MAX];
        uint32_t med = 0, mx = 0;
        if (lat_n > 0) {
            memcpy(tmp, lat, sizeof(uint32_t) * (size_t)lat_n);
            qsort(tmp, (size_t)lat_n, sizeof(uint32_t), cmp_u32);
            med = tmp[lat_n / 2];
            mx = tmp[lat_n - 1];
        }
        fprintf(ctl, "lat %d %u %u\n", lat_n, med, mx);
    } else if (strcmp(cmd, "latreset") == 0) {
        lat_n = 0;
        delim_open = 0;
        fprintf(ctl, "ok\n");
    } else if (strncmp(cmd, "adc ", 4) == 0) {
        int ch = 0, mv = 0;
        sscanf(cmd + 4, "%d %d", &ch, &mv);
        if (ch >= 0 && ch < 8) avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + ch), (uint32_t)mv);
        fprintf(ctl, "ok\n");
    } else if (strcmp(cmd, "stat") == 0) {
        fprintf(ctl, "stat cycle=%llu resets=%d crashed=%d rx=%lld tx=%lld dropped=%lld conns=%d pending=%zu "
                     "cycles_per_byte=%llu\n",
               (unsigned long long)avr->cycle, resets, crashed, conn_rx_total, conn_tx_total, dropped, conns,
               pend_len, (unsigned long long)uart0->cycles_per_byte);
    } else if (strcmp(cmd, "reset") == 0) { /* external reset (DTR pulse): not counted in resets */
        avr_reset(avr);
        rx_seen = uart0->input.read; /* the reset emptied the FIFO */
        avr->data[0x54] |= 0x02; /* MCUSR.EXTRF */
        ext_resets++;
        fprintf(ctl, "ok\n");
    } else if (strcmp(cmd, "quit") == 0) {
        return -1;
    } else {
        fprintf(ctl, "error unknown command\n");
    }
    fflush(ctl);
    return 0;
}

/* read available control input; returns -1 on quit/EOF */
static int read_control(void)
{
    for (;;) {
        char c;
        ssize_t n = read(0, &c, 1);
        if (n == 0) return -1;
        if (n < 0) return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
        if (c == '\n') {
            int r;
            line[line_len] = 0;
            line_len = 0;
            r = handle_command(line);
            if (r != 0) return r;
        } else if (line_len < sizeof line - 1) {
            line[line_len++] = c;
        }
    }
}

int main(int argc, char **argv)
{
    const char *elf = NULL;
    int port = 0, free_run = 0, realtime = 0, adc0 = -1, i;
    const char *boot = NULL;
    elf_firmware_t fw;
    struct sockaddr_in addr;
    socklen_t alen = sizeof addr;
    int one = 1;
    avr_io_t *io;

    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--port") && i + 1 < argc) port = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--free")) free_run = 1;
        else if (!strcmp(argv[i], "--realtime")) realtime = 1;
        else if (!strcmp(argv[i], "--adc0") && i + 1 < argc) adc0 = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--boot") && i + 1 < argc) boot = argv[++i];
        else if (!strcmp(argv[i], "--dtr-reset")) dtr_reset = 1;
        else if (argv[i][0] != '-') elf = argv[i];
        else die("usage: simavr-harness FIRMWARE.elf [--port N] [--free] [--realtime] [--adc0 MV]");
    }
    if (!elf && !boot)
        die("usage: simavr-harness FIRMWARE.elf [--port N] [--free] [--realtime] [--adc0 MV] [--boot HEX] "
            "[--dtr-reset]");
    trace = getenv("HARNESS_TRACE") != NULL;
    ctl = fdopen(dup(1), "w");
    dup2(2, 1);
    signal(SIGPIPE, SIG_IGN);
    memset(&fw, 0, sizeof fw);
    if (elf && elf_read_firmware(elf, &fw) != 0) die("cannot read the firmware .elf");
    if (!fw.mmcu[0]) strcpy(fw.mmcu, "atmega328p");
    fw.frequency = (uint32_t)F_CPU_HZ;
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) die("simavr does not know the MCU");
    avr_init(avr);
    avr->log = 0;
    if (elf) avr_load_firmware(avr, &fw);
    avr->frequency = (uint32_t)F_CPU_HZ;
    if (boot) { /* BOOTRST: the reset vector is the bootloader's first word */
        ihex_chunk_p chunks = NULL;
        uint32_t base = 0xFFFFFFFFu;
        int k, n = read_ihex_chunks(boot, &chunks); /* data records; type 03 (start address) is skipped */
        if (n <= 0) die("cannot read the bootloader .hex");
        for (k = 0; k < n; k++) {
            if (chunks[k].baseaddr + chunks[k].size > avr->flashend + 1u) die("bootloader .hex beyond the flash");
            memcpy(avr->flash + chunks[k].baseaddr, chunks[k].data, chunks[k].size);
            if (chunks[k].baseaddr < base) base = chunks[k].baseaddr;
        }
        free_ihex_chunks(chunks);
        base &= ~0x1FFu; /* the boot section starts on a 512-byte boundary (BOOTSZ) */
        avr->reset_pc = base;
        avr->pc = base;
        avr->codeend = avr->flashend; /* the application is written at run time (SPM) */
    }
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->sleep = no_sleep;

    for (io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0') uart0 = (avr_uart_t *)io;
    if (!uart0) die("no UART0 in this MCU model");
    {
        uint32_t flags = 0;
        avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
        flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
        avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    }
    uart_in_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, NULL);
    if (adc0 >= 0) avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0), (uint32_t)adc0);
    for (i = 0; i < 8; i++) out_snap[i] = avr->data[out_regs[i]];

    listen_fd = socket(AF_INET, SOCK_STREAM, 0);
    setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = htons((uint16_t)port);
    if (bind(listen_fd, (struct sockaddr *)&addr, sizeof addr) != 0) die("cannot bind the TCP port");
    listen(listen_fd, 4);
    fcntl(listen_fd, F_SETFL, fcntl(listen_fd, F_GETFL) | O_NONBLOCK);
    getsockname(listen_fd, (struct sockaddr *)&addr, &alen);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    fprintf(ctl, "port %d\n", ntohs(addr.sin_port));
    fflush(ctl);

    {
        double t0 = wall_s();
        uint64_t c0 = avr->cycle;
        for (;;) {
            struct pollfd p[3] = {{0, POLLIN, 0}, {listen_fd, POLLIN, 0}, {client_fd, POLLIN, 0}};
            int busy = free_run || run_pending;
            int n = poll(p, client_fd >= 0 ? 3 : 2, busy ? 0 : 200);
            if (n > 0) {
                if (p[1].revents & POLLIN) accept_client();
                if (free_run && client_fd >= 0 && (p[2].revents & (POLLIN | POLLHUP | POLLERR))) read_client();
                if (p[0].revents & (POLLIN | POLLHUP)) {
                    if (read_control() < 0) break;
                }
            }
            if (run_pending) {
                run_until(run_target);
                flush_out();
                run_pending = 0;
                fprintf(ctl, "ok %llu %lld\n", (unsigned long long)avr->cycle, conn_tx_total);
                fflush(ctl);
                if (crashed) break;
                continue;
            }
            if (free_run) {
                run_until(avr->cycle + CHUNK_CYCLES);
                flush_out();
                if (crashed) break;
                if (realtime) {
                    double ahead = (double)(avr->cycle - c0) / (double)F_CPU_HZ - (wall_s() - t0);
                    if (ahead > 0.0005) {
                        struct timespec ts = {0, (long)(ahead * 1e9)};
                        nanosleep(&ts, NULL);
                    } else if (ahead < -0.5) { /* too slow to keep up: do not try to catch up */
                        t0 = wall_s() - (double)(avr->cycle - c0) / (double)F_CPU_HZ;
                    }
                }
            }
        }
    }
    if (client_fd >= 0) close(client_fd);
    close(listen_fd);
    return crashed ? 3 : 0;
}
