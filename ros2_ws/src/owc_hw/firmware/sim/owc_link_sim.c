/* Firmware in the loop: two simulated ATmega328P running the OWC firmware, each UART exposed
 * as a pty, MCU A's LED pin (PD6) wired to MCU B's phototransistor pin (PD2) and back through
 * an optical channel that stdin commands open and close.
 *
 *   owc_link_sim FIRMWARE.elf LINK_A LINK_B [--paused]
 *     creates symlinks LINK_A, LINK_B to the two ptys, prints "pty A <path>", "pty B <path>",
 *     "ready"; with --paused the MCUs power up only at a "start" line (so a host that opens
 *     the pty first sees the BOOT packet). Then reads stdin lines, answering "ok <cmd> ...":
 *       open | close          the optical channel between A and B (both directions)
 *       stats                 channel state, simulated time, lag behind real time, LED edges
 *       trace on | trace off  print "edge <A|B> <cycle> <level>" for every LED change
 *       inject <A|B> <cycles_per_chip> <chips 0/1...>   shine these chips at that MCU (the
 *                             host-side encoder driving the firmware decoder); use with the
 *                             channel closed
 *
 * Both cores run in one thread in lock-step quanta of simulated cycles, so the light one MCU
 * emits reaches the other at the right simulated time (events carry the sender's cycle) no
 * matter how the host schedules us. Sleep is fast-forwarded and the whole run throttled to
 * real time, so baud rates, slots and the dead-man behave as on hardware; if the host is too
 * slow the sim runs slower than real time ("stats" reports the lag). */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>
#include "sim_avr.h"
#include "sim_elf.h"
#include "avr_ioport.h"
#include "avr_uart.h"

#define F_CPU 16000000u
#define QUANTUM 64u                 /* cycles per lock-step round: 4 us, << one 250 us chip */
#define POLL_CYCLES 32000u          /* host I/O and throttle every 2 simulated ms */
#define NEV 8192u                  /* holds an injected frame: <= 1 edge a chip */
#define FIFO 4096u

typedef struct { avr_cycle_count_t at; uint8_t level; } light_event_t;

typedef struct mcu {
    char name;
    avr_t *avr;
    struct mcu *peer;
    int master, slave;
    uint8_t in[FIFO]; unsigned in_head, in_tail;  /* host -> UART bytes not yet accepted */
    int xoff;
    uint8_t led;
    unsigned long led_edges;
    light_event_t ev[NEV]; unsigned ev_head, ev_tail;  /* light arriving at this MCU */
    avr_irq_t *uart_in, *rx_pin;
} mcu_t;

static int channel_open = 1;
static int trace;

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long) { (void)avr; (void)how_long; }

static void push_light(mcu_t *to, avr_cycle_count_t at, uint8_t level)
{
    unsigned next = (to->ev_head + 1u) % NEV;
    if (next == to->ev_tail) { fprintf(stderr, "light event queue full\n"); exit(3); }
    to->ev[to->ev_head] = (light_event_t){ at, level };
    to->ev_head = next;
}

static void apply_light(mcu_t *m)
{
    while (m->ev_tail != m->ev_head && m->ev[m->ev_tail].at <= m->avr->cycle) {
        avr_raise_irq(m->rx_pin, m->ev[m->ev_tail].level);
        m->ev_tail = (m->ev_tail + 1u) % NEV;
    }
}

static void led_changed(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    mcu_t *m = param;
    if ((uint8_t)value == m->led) return;
    m->led = (uint8_t)value;
    m->led_edges++;
    if (trace)
        printf("edge %c %llu %u\n", m->name, (unsigned long long)m->avr->cycle, m->led);
    if (channel_open)
        push_light(m->peer, m->avr->cycle, m->led);
}

static void uart_out(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    mcu_t *m = param;
    uint8_t b = (uint8_t)value;
    if (write(m->master, &b, 1) < 0 && errno != EAGAIN) perror("pty write");
}

static void uart_xon(avr_irq_t *irq, uint32_t v, void *p) { (void)irq; (void)v; ((mcu_t *)p)->xoff = 0; }
static void uart_xoff(avr_irq_t *irq, uint32_t v, void *p) { (void)irq; (void)v; ((mcu_t *)p)->xoff = 1; }

static void open_pty(mcu_t *m, const char *link)
{
    m->master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (m->master < 0 || grantpt(m->master) || unlockpt(m->master)) { perror("pty"); exit(2); }
    const char *path = ptsname(m->master);
    /* Keep the slave open in raw mode: no echo of MCU output back into its own UART, and the
     * master never sees EIO while the test has the port closed. */
    m->slave = open(path, O_RDWR | O_NOCTTY);
    struct termios t;
    tcgetattr(m->slave, &t);
    cfmakeraw(&t);
    tcsetattr(m->slave, TCSANOW, &t);
    unlink(link);
    if (symlink(path, link)) { perror("symlink"); exit(2); }
    printf("pty %c %s\n", m->name, path);
}

static void init_mcu(mcu_t *m, char name, elf_firmware_t *fw, const char *link)
{
    m->name = name;
    m->avr = avr_make_mcu_by_name("atmega328p");
    if (!m->avr) { fprintf(stderr, "no atmega328p in libsimavr\n"); exit(2); }
    avr_init(m->avr);
    avr_load_firmware(m->avr, fw);
    m->avr->frequency = F_CPU;
    m->avr->sleep = no_sleep;
    m->avr->log = 0;
    uint32_t f = 0;
    avr_ioctl(m->avr, AVR_IOCTL_UART_GET_FLAGS('0'), &f);
    f &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(m->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &f);
    m->uart_in = avr_io_getirq(m->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(m->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, m);
    avr_irq_register_notify(avr_io_getirq(m->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon, m);
    avr_irq_register_notify(avr_io_getirq(m->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff, m);
    avr_irq_register_notify(avr_io_getirq(m->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 6), led_changed, m);
    m->rx_pin = avr_io_getirq(m->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
    open_pty(m, link);
}

/* Host bytes from the pty into the simulated UART, as fast as its input FIFO accepts them. */
static void pump_uart(mcu_t *m)
{
    if ((m->in_head + 1u) % FIFO != m->in_tail) {
        uint8_t buf[256];
        ssize_t n = read(m->master, buf, sizeof buf);
        for (ssize_t i = 0; i < n; i++) {
            unsigned next = (m->in_head + 1u) % FIFO;
            if (next == m->in_tail) break;      /* host flooding: drop, like a real UART overrun */
            m->in[m->in_head] = buf[i];
            m->in_head = next;
        }
    }
    while (!m->xoff && m->in_tail != m->in_head) {
        avr_raise_irq(m->uart_in, m->in[m->in_tail]);
        m->in_tail = (m->in_tail + 1u) % FIFO;
    }
}

static void set_channel(mcu_t *mcus, int open)
{
    if (open == channel_open) return;
    channel_open = open;
    for (int i = 0; i < 2; i++)     /* the receiver sees the sender's LED, or dark */
        push_light(mcus[i].peer, mcus[i].avr->cycle, open ? mcus[i].led : 0);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* "inject <A|B> <cycles_per_chip> <chips>": schedule the chips as light, then dark */
static int inject(mcu_t *mcus, const char *args)
{
    char who;
    unsigned cpc;
    int off = 0;
    if (sscanf(args, " %c %u %n", &who, &cpc, &off) < 2 || (who != 'A' && who != 'B') || cpc < 16)
        return 0;
    mcu_t *m = &mcus[who == 'B'];
    avr_cycle_count_t at = m->avr->cycle + 1000u;
    uint8_t level = 0;
    for (const char *c = args + off; *c == '0' || *c == '1'; c++, at += cpc)
        if ((uint8_t)(*c - '0') != level) { level = (uint8_t)(*c - '0'); push_light(m, at, level); }
    if (level) push_light(m, at, 0);
    return 1;
}

/* stdin commands; returns 0 on quit or EOF */
static int poll_stdin(mcu_t *mcus, double start)
{
    static char line[16384]; static size_t len;
    char c;
    ssize_t n;
    while ((n = read(STDIN_FILENO, &c, 1)) == 1) {
        if (c != '\n') { if (len < sizeof line - 1) line[len++] = c; continue; }
        line[len] = 0; len = 0;
        if (!strcmp(line, "open")) set_channel(mcus, 1);
        else if (!strcmp(line, "close")) set_channel(mcus, 0);
        else if (!strcmp(line, "quit")) return 0;
        else if (!strcmp(line, "trace on")) trace = 1;
        else if (!strcmp(line, "trace off")) trace = 0;
        else if (!strncmp(line, "inject ", 7)) {
            if (!inject(mcus, line + 7)) { printf("error bad inject\n"); fflush(stdout); continue; }
            line[6] = 0;
        }
        else if (strcmp(line, "stats")) { printf("error unknown command '%s'\n", line); fflush(stdout); continue; }
        double sim = (double)mcus[0].avr->cycle / F_CPU;
        printf("ok %s channel=%s sim_s=%.3f lag_s=%.3f edges_a=%lu edges_b=%lu\n", line,
               channel_open ? "open" : "closed", sim, (now_s() - start) - sim,
               mcus[0].led_edges, mcus[1].led_edges);
        fflush(stdout);
    }
    return !(n == 0);               /* EOF: the test went away */
}

int main(int argc, char **argv)
{
    if (argc < 4 || argc > 5 || (argc == 5 && strcmp(argv[4], "--paused"))) {
        fprintf(stderr, "usage: %s FIRMWARE.elf LINK_A LINK_B [--paused]\n", argv[0]);
        return 2;
    }
    signal(SIGPIPE, SIG_IGN);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw)) { fprintf(stderr, "cannot read %s\n", argv[1]); return 2; }
    static mcu_t mcus[2];
    mcus[0].peer = &mcus[1]; mcus[1].peer = &mcus[0];
    init_mcu(&mcus[0], 'A', &fw, argv[2]);
    init_mcu(&mcus[1], 'B', &fw, argv[3]);
    printf("ready\n");
    fflush(stdout);
    if (argc == 5) {                /* --paused: wait (blocking) for "start" */
        char line[64];
        while (fgets(line, sizeof line, stdin) && strcmp(line, "start\n"))
            ;
        printf("ok start\n");
        fflush(stdout);
    }
    fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
    double start = now_s();
    avr_cycle_count_t target = 0, next_poll = 0;
    for (;;) {
        target += QUANTUM;
        for (int i = 0; i < 2; i++) {
            mcu_t *m = &mcus[i];
            while (m->avr->cycle < target) {
                apply_light(m);
                int st = avr_run(m->avr);
                if (st == cpu_Done || st == cpu_Crashed) {
                    printf("crashed %c state=%d\n", m->name, st); fflush(stdout); return 1;
                }
            }
        }
        if (target < next_poll) continue;
        next_poll = target + POLL_CYCLES;
        pump_uart(&mcus[0]);
        pump_uart(&mcus[1]);
        if (!poll_stdin(mcus, start)) break;
        if (trace) fflush(stdout);
        double ahead = (double)target / F_CPU - (now_s() - start);
        if (ahead > 0.001) usleep((useconds_t)(ahead * 1e6));
    }
    unlink(argv[2]);
    unlink(argv[3]);
    return 0;
}
