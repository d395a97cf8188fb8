/* Optical link on Timer1: the same frame and Manchester convention as owc_hw/link/frame.py.
 *
 * Tx: every SAMPLES_PER_CHIP ticks the next chip goes to the LED. IEEE 802.3 Manchester:
 * bit 0 -> chips 1,0; bit 1 -> chips 0,1 (second chip = bit), MSB first. Dark when idle.
 * Rx: the pin is sampled every tick. A level change restarts the sample counter, and a chip
 * is taken in the middle of each chip period (counter % SPC == SPC / 2): Manchester has an
 * edge at least every two chips, which keeps this locked under clock drift between robots.
 * Chips go through the frame state machine (hunt for the 32 sync chips, then chip pairs).
 * The ISR only collects bytes; the CRC is checked in the main loop (optical_rx_take). */
#include <avr/interrupt.h>
#include <util/atomic.h>
#include <string.h>
#include "optical.h"
#include "crc16.h"

#define SYNC_CHIPS 0x59A569A9ul   /* Manchester of 0xD3 0x91 (pinned in the Python tests) */
#define RX_BUF (1u + MAX_PAYLOAD + 2u)
enum { RX_HUNT, RX_LEN, RX_DATA };

/* Tx state (ISR reads, main writes only while idle) */
static uint8_t tx_buf[FRAME_OVERHEAD + MAX_PAYLOAD];
static volatile uint8_t tx_len, tx_pos;
static uint8_t tx_bit, tx_half, tx_tick;
/* time and slot */
static volatile uint32_t millis_count;
static uint8_t ms_tick;
static volatile uint16_t slot_phase, slot_cycle_ms = 200, slot_start_ms = 0;
static volatile uint8_t slot_flag, ms_flag;
/* Rx: double buffer, ISR fills rx_buf[rx_w], main reads rx_buf[rx_w ^ 1] when rx_ready */
static uint8_t rx_buf[2][RX_BUF];
static uint8_t rx_w, rx_n, rx_need, rx_state, rx_half, rx_have_half, rx_byte, rx_bits;
static uint8_t rx_last, rx_count;
static uint32_t rx_shift;
static volatile uint8_t rx_ready, rx_ready_len;
static volatile optical_rx_stats_t stats;

void optical_init(void)
{
    LED_DDR |= _BV(LED_BIT);
    LED_PORT &= ~_BV(LED_BIT);
    TCCR1A = 0;
    TCCR1B = _BV(WGM12) | _BV(CS10);          /* CTC, no prescaler */
    OCR1A = (uint16_t)(F_CPU / TICK_HZ - 1u);  /* 999 at 16 MHz */
    TIMSK1 = _BV(OCIE1A);
}

uint32_t optical_millis(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = millis_count; }
    return t;
}

uint8_t optical_tx_busy(void) { return tx_pos < tx_len; }

uint8_t optical_tx_start(const uint8_t *payload, uint8_t len)
{
    if (optical_tx_busy() || len == 0 || len > MAX_PAYLOAD)
        return 0;
    tx_buf[0] = 0x00; tx_buf[1] = 0x00;        /* preamble: chips 1010... */
    tx_buf[2] = SYNC_HI; tx_buf[3] = SYNC_LO;
    tx_buf[4] = len;
    memcpy(&tx_buf[5], payload, len);
    uint16_t crc = crc16(&tx_buf[4], (uint8_t)(len + 1u));
    tx_buf[5 + len] = (uint8_t)(crc >> 8);     /* MSB first: CRC residue 0 at the receiver */
    tx_buf[6 + len] = (uint8_t)crc;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        tx_bit = 0; tx_half = 0; tx_pos = 0; tx_len = (uint8_t)(FRAME_OVERHEAD + len);
    }
    return 1;
}

uint8_t optical_set_slot(uint8_t index, uint8_t count, uint16_t slot_ms)
{
    uint32_t cycle = (uint32_t)count * slot_ms;
    if (count == 0 || index >= count || slot_ms == 0 || cycle > 0xFFFFu)
        return 0;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        slot_cycle_ms = (uint16_t)cycle;
        slot_start_ms = (uint16_t)(index * slot_ms);
        slot_phase = 0;
        slot_flag = (index == 0);
    }
    return 1;
}

uint8_t optical_slot_started(void)
{
    uint8_t f;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { f = slot_flag; slot_flag = 0; }
    return f;
}

static void rx_reset(void)
{
    rx_state = RX_HUNT; rx_shift = 0; rx_have_half = 0;
}

/* One received byte of a frame (length, payload, CRC). */
static void rx_got_byte(uint8_t b)
{
    rx_buf[rx_w][rx_n++] = b;
    if (rx_state == RX_LEN) {
        if (b == 0 || b > MAX_PAYLOAD) { stats.decode_errors++; rx_reset(); return; }
        rx_state = RX_DATA;
        rx_need = (uint8_t)(1u + b + 2u);
        return;
    }
    if (rx_n < rx_need)
        return;
    if (rx_ready) {
        stats.rx_overruns++;                   /* main loop too slow: drop, count */
    } else {
        rx_ready_len = rx_n;
        rx_w ^= 1;
        rx_ready = 1;
    }
    rx_reset();
}

static void rx_chip(uint8_t chip)
{
    if (rx_state == RX_HUNT) {
        rx_shift = (rx_shift << 1) | chip;
        if (rx_shift == SYNC_CHIPS) {
            rx_state = RX_LEN; rx_n = 0; rx_bits = 0; rx_byte = 0; rx_have_half = 0;
        }
        return;
    }
    if (!rx_have_half) { rx_half = chip; rx_have_half = 1; return; }
    rx_have_half = 0;
    if (rx_half == chip) { stats.decode_errors++; rx_reset(); return; }   /* 00 or 11 */
    rx_byte = (uint8_t)((rx_byte << 1) | chip);
    if (++rx_bits == 8) { rx_bits = 0; rx_got_byte(rx_byte); rx_byte = 0; }
}

static inline void tx_step(void)
{
    if (tx_pos >= tx_len) { LED_PORT &= ~_BV(LED_BIT); return; }
    uint8_t bit = (uint8_t)((tx_buf[tx_pos] >> (7u - tx_bit)) & 1u);
    uint8_t chip = tx_half ? bit : (uint8_t)!bit;
    if (chip) LED_PORT |= _BV(LED_BIT); else LED_PORT &= ~_BV(LED_BIT);
    if (tx_half && ++tx_bit == 8) { tx_bit = 0; tx_pos++; }
    tx_half ^= 1;
}

static inline void time_step(void)
{
    if (++ms_tick < TICKS_PER_MS)
        return;
    ms_tick = 0;
    millis_count++;
    ms_flag = 1;
    if (++slot_phase >= slot_cycle_ms)
        slot_phase = 0;
    if (slot_phase == slot_start_ms)
        slot_flag = 1;
}

ISR(TIMER1_COMPA_vect)
{
    uint8_t level = (RX_PINR & _BV(RX_BIT)) ? 1 : 0;
#if RX_ACTIVE_LOW
    level ^= 1;
#endif
    if (++tx_tick >= SAMPLES_PER_CHIP) { tx_tick = 0; tx_step(); }
    time_step();
    if (tx_pos < tx_len) {                      /* half duplex: ignore our own light */
        rx_reset();
        return;
    }
    if (level != rx_last) { rx_last = level; rx_count = 0; } else { rx_count++; }
    if ((rx_count % SAMPLES_PER_CHIP) == SAMPLES_PER_CHIP / 2u)
        rx_chip(level);
}

uint8_t optical_rx_pending(void) { return rx_ready; }

uint8_t optical_ms_elapsed(void)
{
    uint8_t f = ms_flag;                        /* single byte: atomic on AVR */
    ms_flag = 0;
    return f;
}

uint8_t optical_rx_take(uint8_t *payload)
{
    if (!rx_ready)
        return 0;
    const uint8_t *buf = rx_buf[rx_w ^ 1];     /* the ISR writes the other one */
    uint8_t n = rx_ready_len, len = 0;
    if (crc16(buf, n) == 0) {
        len = buf[0];
        memcpy(payload, buf + 1, len);
        stats.frames_ok++;
    } else {
        stats.crc_errors++;
    }
    rx_ready = 0;
    return len;
}

void optical_rx_stats(optical_rx_stats_t *out)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        out->frames_ok = stats.frames_ok;
        out->crc_errors = stats.crc_errors;
        out->decode_errors = stats.decode_errors;
        out->rx_overruns = stats.rx_overruns;
    }
}
