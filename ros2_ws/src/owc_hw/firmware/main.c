/* OWC transceiver firmware for an ATmega328P (Arduino Uno/Nano, 16 MHz).
 *
 * The host (Raspberry Pi, ROS node owc_transceiver) hands over a beacon payload; the MCU sends
 * it as one optical frame at the start of each of its TDMA slots, and reports every optical
 * frame it receives with a good CRC. Safety: the watchdog resets a hung MCU, and a dead-man
 * forgets the beacon (stops Tx) when no valid host packet arrived for DEADMAN_MS, so a crashed
 * host cannot leave a robot shouting stale positions. After a trip the host must send a new
 * TX_BEACON. */
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <string.h>
#include "config.h"
#include "optical.h"
#include "serial.h"

/* MCUSR survives in this variable; read before anything else so a watchdog reset is visible
 * to the host (BOOT and STATS). The watchdog stays on after a WDT reset: turn it off early. */
static uint8_t reset_flags __attribute__((section(".noinit")));
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    reset_flags = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static uint8_t beacon[MAX_PAYLOAD];
static uint8_t beacon_len;                      /* 0 = no beacon: Tx off */
static uint32_t last_host_ms;
static uint16_t tx_frames, tx_skipped, deadman_trips;
static uint8_t slot_index, slot_count = 1;
static uint16_t slot_ms = 200;

static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v) { put16(p, (uint16_t)v); put16(p + 2, (uint16_t)(v >> 16)); }

static void reply(uint8_t type, uint8_t seq, uint8_t nack_reason)
{
    uint8_t body[3] = { type, seq, nack_reason };
    serial_send(nack_reason ? PKT_NACK : PKT_ACK, body, nack_reason ? 3 : 2);
}

/* t_ms, frames_ok, crc_errors, decode_errors: the head of both RX_FRAME and STATS */
static uint8_t put_rx_head(uint8_t *p)
{
    optical_rx_stats_t s;
    optical_rx_stats(&s);
    put32(p, optical_millis());
    put16(p + 4, s.frames_ok);
    put16(p + 6, s.crc_errors);
    put16(p + 8, (uint16_t)(s.decode_errors + s.rx_overruns));
    return 10;
}

static void send_stats(void)
{
    uint8_t b[28];
    uint8_t n = put_rx_head(b);
    put16(b + n, tx_frames);            put16(b + n + 2, tx_skipped);
    put16(b + n + 4, serial_ok_count()); put16(b + n + 6, serial_error_count());
    put16(b + n + 8, deadman_trips);
    b[n + 10] = beacon_len ? 1 : 0;
    b[n + 11] = reset_flags;
    b[n + 12] = slot_index;
    b[n + 13] = slot_count;
    put16(b + n + 14, slot_ms);
    put16(b + n + 16, serial_version_error_count());
    serial_send(PKT_STATS, b, sizeof b);
}

static void on_packet(uint8_t type, uint8_t seq, const uint8_t *body, uint8_t len)
{
    last_host_ms = optical_millis();           /* any valid packet feeds the dead-man */
    switch (type) {
    case PKT_PING:
        reply(type, seq, 0);
        break;
    case PKT_SET_SLOT: {
        if (len != 4) { reply(type, seq, NACK_BAD_LENGTH); break; }
        uint16_t ms = (uint16_t)(body[2] | (body[3] << 8));
        if (!optical_set_slot(body[0], body[1], ms)) { reply(type, seq, NACK_BAD_VALUE); break; }
        slot_index = body[0]; slot_count = body[1]; slot_ms = ms;
        reply(type, seq, 0);
        break;
    }
    case PKT_TX_BEACON:
        if (len != BEACON_LEN) { reply(type, seq, NACK_BAD_LENGTH); break; }
        if (body[0] != BEACON_VERSION) { reply(type, seq, NACK_BAD_VALUE); break; }
        memcpy(beacon, body, len);             /* Tx copies at slot start: no tearing */
        beacon_len = len;
        reply(type, seq, 0);
        break;
    case PKT_GET_STATS:
        send_stats();
        break;
    case PKT_STOP_TX:
        beacon_len = 0;
        reply(type, seq, 0);
        break;
    default:
        reply(type, seq, NACK_UNKNOWN_TYPE);
    }
}

static void forward_rx_frame(void)
{
    uint8_t b[10 + MAX_PAYLOAD];
    uint8_t len = optical_rx_take(b + 10);    /* 0: the frame failed its CRC (counted) */
    if (len) {
        put_rx_head(b);
        serial_send(PKT_RX_FRAME, b, (uint8_t)(10 + len));
    }
}

static void on_slot_start(void)
{
    if (!beacon_len)
        return;
    if (FRAME_MS(beacon_len) > slot_ms) { tx_skipped++; return; }   /* would spill over */
    if (optical_tx_start(beacon, beacon_len))
        tx_frames++;
}

static void check_deadman(void)
{
    if (beacon_len && optical_millis() - last_host_ms > DEADMAN_MS) {
        beacon_len = 0;
        deadman_trips++;
    }
}

/* Sleep (idle mode: timers and UART run) until the next interrupt unless work is pending.
 * Checked with interrupts off so a wake-up between check and sleep is not lost. */
static void idle(void)
{
    cli();
    if (!serial_rx_pending() && !optical_rx_pending()) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}

int main(void)
{
    wdt_enable(WDTO_250MS);
    serial_init();
    optical_init();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    serial_write_byte(0x00);                   /* end any garbage the host holds */
    serial_send(PKT_BOOT, &reset_flags, 1);
    for (;;) {
        wdt_reset();
        serial_poll(on_packet);
        if (optical_rx_pending())
            forward_rx_frame();
        if (optical_ms_elapsed()) {            /* slot and dead-man work once a ms, not a tick */
            if (optical_slot_started())
                on_slot_start();
            check_deadman();
        }
        idle();
    }
}
