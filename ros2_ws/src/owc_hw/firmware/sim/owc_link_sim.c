/* Firmware in the loop: N = 2..4 simulated ATmega328P running the OWC firmware, each UART
 * exposed as a pty, every MCU's LED pin (PD6) wired to every other MCU's phototransistor pin
 * (PD2) through a directional optical gate per pair that stdin commands open and close. A
 * receiver sees the OR of the LEDs whose gates to it are open (two transmitters at once
 * collide, as light does).
 *
 *   owc_link_sim FIRMWARE.elf LINK_A LINK_B [LINK_C [LINK_D]] [--paused]
 *     creates symlinks LINK_A, LINK_B, ... to the ptys, prints "pty A <path>", "pty B <path>",
 *     ..., "ready"; with --paused the MCUs power up only at a "start" line (so a host that
 *     opens the pty first sees the BOOT packet). Then reads stdin lines, answering
 *     "ok <cmd> ...":
 *       open | close          every gate (all pairs, both directions)
 *       open I J | close I J  the gates between MCUs I and J, both directions (A..D or 0..3)
 *       gates MASK            all gates at once: bit (rx * N + tx) set = rx sees tx's LED
 *                             (the sim twin's heard[rx, tx], row-major; 0x.. hex or decimal)
 *       stats                 channel state, gates, simulated time, lag behind real time,
 *                             LED edges per MCU
 *       trace on | trace off  print "edge <A|B|..> <cycle> <level>" for every LED change
 *       inject <A|B|..> <cycles_per_chip> <chips 0/1...>   shine these chips at that MCU (the
 *                             host-side encoder driving the firmware decoder); use with its
 *                             gates closed
 *
 * All cores run in one thread in lock-step quanta of simulated cycles, so the light one MCU
 * emits reaches the others at the right simulated time (events carry the sender's cycle) no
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
#define MAXN 4
#define INJECT MAXN                 /* light source index of "inject" */

typedef struct { avr_cycle_count_t at; uint8_t from, level; } light_event_t;

typedef struct mcu {
    char name;
    int idx;
    avr_t *avr;
    int master, slave;
    uint8_t in[FIFO]; unsigned in_head, in_tail;  /* host -> UART bytes not yet accepted */
    int xoff;
    uint8_t led;
    unsigned long led_edges;
    light_event_t ev[NEV]; unsigned ev_head, ev_tail;  /* light arriving at this MCU */
    uint8_t lit[MAXN + 1];          /* level seen from each source; the pin is their OR */
    uint8_t rx_level;
    avr_irq_t *uart_in, *rx_pin;
} mcu_t;

static mcu_t mcus[MAXN];
static int n_mcu;
static uint8_t gate[MAXN][MAXN];    /* gate[rx][tx]: rx sees tx's LED */
static int trace;

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long) { (void)avr; (void)how_long; }

static void push_light(mcu_t *to, avr_cycle_count_t at, uint8_t from, uint8_t level)
{
    unsigned next = (to->ev_head + 1u) % NEV;
    if (next == to->ev_tail) { fprintf(stderr, "light event queue full\n"); exit(3); }
    to->ev[to->ev_head] = (light_event_t){ at, from, level };
    to->ev_head = next;
}

static void apply_light(mcu_t *m)
{
    while (m->ev_tail != m->ev_head && m->ev[m->ev_tail].at <= m->avr->cycle) {
        light_event_t *e = &m->ev[m->ev_tail];
        m->lit[e->from] = e->level;
        uint8_t level = 0;
        for (int k = 0; k <= MAXN; k++) level |= m->lit[k];
        if (level != m->rx_level) { m->rx_level = level; avr_raise_irq(m->rx_pin, level); }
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
    for (int rx = 0; rx < n_mcu; rx++)
        if (gate[rx][m->idx])
            push_light(&mcus[rx], m->avr->cycle, (uint8_t)m->idx, m->led);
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

static void init_mcu(mcu_t *m, int idx, elf_firmware_t *fw, const char *link)
{
    m->name = (char)('A' + idx);
    m->idx = idx;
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

static void set_gate(int rx, int tx, int open)
{
    if (rx == tx || gate[rx][tx] == open) return;
    gate[rx][tx] = (uint8_t)open;   /* the receiver sees the sender's LED, or dark */
    push_light(&mcus[rx], mcus[tx].avr->cycle, (uint8_t)tx, open ? mcus[tx].led : 0);
}

static void set_all(int open)
{
    for (int rx = 0; rx < n_mcu; rx++)
        for (int tx = 0; tx < n_mcu; tx++)
            set_gate(rx, tx, open);
}

static unsigned long gate_mask(void)
{
    unsigned long mask = 0;
    for (int rx = 0; rx < n_mcu; rx++)
        for (int tx = 0; tx < n_mcu; tx++)
            if (gate[rx][tx]) mask |= 1ul << (rx * n_mcu + tx);
    return mask;
}

/* "A".."D" or "0".."3" -> index, -1 if not an MCU of this run */
static int mcu_index(const char *s)
{
    int i = -1;
    if (s[0] >= 'A' && s[0] <= 'D' && !s[1]) i = s[0] - 'A';
    else if (s[0] >= '0' && s[0] <= '3' && !s[1]) i = s[0] - '0';
    return i < n_mcu ? i : -1;
}

/* "open I J" / "close I J" -> 1, or 0 on bad names */
static int pair_cmd(const char *args, int open)
{
    char a[8], b[8];
    if (sscanf(args, " %7s %7s", a, b) != 2) return 0;
    int i = mcu_index(a), j = mcu_index(b);
    if (i < 0 || j < 0 || i == j) return 0;
    set_gate(i, j, open);
    set_gate(j, i, open);
    return 1;
}

static int gates_cmd(const char *args)
{
    char *end;
    unsigned long mask = strtoul(args, &end, 0);
    if (end == args || *end || (n_mcu * n_mcu < 32 && mask >> (n_mcu * n_mcu))) return 0;
    for (int rx = 0; rx < n_mcu; rx++)
        for (int tx = 0; tx < n_mcu; tx++)
            set_gate(rx, tx, (int)((mask >> (rx * n_mcu + tx)) & 1u));
    return 1;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* "inject <A|B|..> <cycles_per_chip> <chips>": schedule the chips as light, then dark */
static int inject(const char *args)
{
    char who[2] = { 0, 0 };
    unsigned cpc;
    int off = 0;
    if (sscanf(args, " %c %u %n", &who[0], &cpc, &off) < 2 || mcu_index(who) < 0 || cpc < 16)
        return 0;
    mcu_t *m = &mcus[mcu_index(who)];
    avr_cycle_count_t at = m->avr->cycle + 1000u;
    uint8_t level = 0;
    for (const char *c = args + off; *c == '0' || *c == '1'; c++, at += cpc)
        if ((uint8_t)(*c - '0') != level) { level = (uint8_t)(*c - '0'); push_light(m, at, INJECT, level); }
    if (level) push_light(m, at, INJECT, 0);
    return 1;
}

/* stdin commands; returns 0 on quit or EOF */
static int poll_stdin(double start)
{
    static char line[16384]; static size_t len;
    char c;
    ssize_t n;
    while ((n = read(STDIN_FILENO, &c, 1)) == 1) {
        if (c != '\n') { if (len < sizeof line - 1) line[len++] = c; continue; }
        line[len] = 0; len = 0;
        if (!strcmp(line, "open")) set_all(1);
        else if (!strcmp(line, "close")) set_all(0);
        else if (!strncmp(line, "open ", 5) || !strncmp(line, "close ", 6)) {
            int open = line[0] == 'o';
            if (!pair_cmd(line + (open ? 5 : 6), open)) {
                printf("error bad pair '%s' (MCUs A..%c)\n", line, 'A' + n_mcu - 1); fflush(stdout); continue;
            }
        }
        else if (!strncmp(line, "gates ", 6)) {
            if (!gates_cmd(line + 6)) {
                printf("error bad gates mask '%s' (%d bits)\n", line + 6, n_mcu * n_mcu); fflush(stdout); continue;
            }
        }
        else if (!strcmp(line, "quit")) return 0;
        else if (!strcmp(line, "trace on")) trace = 1;
        else if (!strcmp(line, "trace off")) trace = 0;
        else if (!strncmp(line, "inject ", 7)) {
            if (!inject(line + 7)) { printf("error bad inject\n"); fflush(stdout); continue; }
            line[6] = 0;
        }
        else if (strcmp(line, "stats")) { printf("error unknown command '%s'\n", line); fflush(stdout); continue; }
        double sim = (double)mcus[0].avr->cycle / F_CPU;
        unsigned long mask = gate_mask(), all = 0;
        for (int rx = 0; rx < n_mcu; rx++)
            for (int tx = 0; tx < n_mcu; tx++)
                if (rx != tx) all |= 1ul << (rx * n_mcu + tx);
        printf("ok %s channel=%s gates=0x%lx sim_s=%.3f lag_s=%.3f", line,
               mask == all ? "open" : mask ? "partial" : "closed", mask, sim,
               (now_s() - start) - sim);
        for (int i = 0; i < n_mcu; i++) printf(" edges_%c=%lu", 'a' + i, mcus[i].led_edges);
        printf("\n");
        fflush(stdout);
    }
    return !(n == 0);               /* EOF: the test went away */
}

int main(int argc, char **argv)
{
    int paused = argc > 1 && !strcmp(argv[argc - 1], "--paused");
    int nargs = argc - paused;
    n_mcu = nargs - 2;
    if (n_mcu < 2 || n_mcu > MAXN) {
        fprintf(stderr, "usage: %s FIRMWARE.elf LINK_A LINK_B [LINK_C [LINK_D]] [--paused]\n",
                argv[0]);
        return 2;
    }
    signal(SIGPIPE, SIG_IGN);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw)) { fprintf(stderr, "cannot read %s\n", argv[1]); return 2; }
    for (int i = 0; i < n_mcu; i++)
        init_mcu(&mcus[i], i, &fw, argv[2 + i]);
    for (int rx = 0; rx < n_mcu; rx++)   /* all gates open, all LEDs dark */
        for (int tx = 0; tx < n_mcu; tx++)
            gate[rx][tx] = rx != tx;
    printf("ready\n");
    fflush(stdout);
    if (paused) {                   /* --paused: wait (blocking) for "start" */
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
        for (int i = 0; i < n_mcu; i++) {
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
        for (int i = 0; i < n_mcu; i++)
            pump_uart(&mcus[i]);
        if (!poll_stdin(start)) break;
        if (trace) fflush(stdout);
        double ahead = (double)target / F_CPU - (now_s() - start);
        if (ahead > 0.001) usleep((useconds_t)(ahead * 1e6));
    }
    for (int i = 0; i < n_mcu; i++)
        unlink(argv[2 + i]);
    return 0;
}
