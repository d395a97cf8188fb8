/* UART with an interrupt-driven receive ring, and the COBS packet layer (protocol v2) on top.
 * Garbage never reaches the handler: a packet is handed on only after its COBS, version byte,
 * length field and CRC check; anything else is counted in serial_errors and the decoder resyncs
 * at the next 0x00. */
#include <avr/interrupt.h>
#include <util/atomic.h>
#include "config.h"
#include "serial.h"
#include "crc16.h"

#define RING 128u                               /* power of two */
#define MAX_RAW (PKT_MIN + MAX_BODY)
#define MAX_ENC (MAX_RAW + 1u)                  /* COBS adds one byte below 254 */

static volatile uint8_t ring[RING];
static volatile uint8_t ring_head, ring_tail;   /* ISR writes head, main reads tail */
static uint8_t enc[MAX_ENC];
static uint8_t enc_n, discarding;
static uint8_t tx_seq;
static uint16_t ok_count, err_count, version_err_count;

void serial_init(void)
{
    UCSR0A = _BV(U2X0);                         /* double speed: 16 MHz / (8 * 17) = 117.6 k */
    UBRR0 = (uint16_t)((F_CPU / (8ul * BAUD)) - 1ul);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);         /* 8N1 */
}

ISR(USART_RX_vect)
{
    uint8_t b = UDR0;
    uint8_t next = (uint8_t)((ring_head + 1u) & (RING - 1u));
    if (next != ring_tail) {                    /* full: the byte is lost; CRC will catch it */
        ring[ring_head] = b;
        ring_head = next;
    }
}

uint8_t serial_rx_pending(void) { return ring_head != ring_tail; }
uint16_t serial_ok_count(void) { return ok_count; }
uint16_t serial_error_count(void) { return err_count; }
uint16_t serial_version_error_count(void) { return version_err_count; }

void serial_write_byte(uint8_t b)
{
    while (!(UCSR0A & _BV(UDRE0)))
        ;
    UDR0 = b;
}

/* COBS-decode enc[0..n) in place; returns the decoded length or -1 if malformed. */
static int16_t cobs_decode_inplace(uint8_t n)
{
    uint8_t in = 0, out = 0;
    while (in < n) {
        uint8_t code = enc[in++];
        if (code == 0 || (uint16_t)in + code - 1u > n)
            return -1;
        for (uint8_t k = 1; k < code; k++)
            enc[out++] = enc[in++];
        if (code != 0xFF && in < n)
            enc[out++] = 0;
    }
    return out;
}

/* The same checks, in the same order, as owc_hw.link.serial_proto.decode_frame. Every COBS
 * decode of E bytes gives E - 1, so a byte lost or added changes n by one and n no longer
 * matches the length field; the check byte catches a length field shifted by such a byte. */
static void finish_packet(packet_handler_t handler)
{
    int16_t n = cobs_decode_inplace(enc_n);
    if (n < 1) {                                /* not COBS, or empty */
        err_count++;
        return;
    }
    if (enc[0] != VERSION_BYTE) {               /* a v1 host (its type comes first) or noise */
        err_count++;
        version_err_count++;
        return;
    }
    uint8_t len = enc[1];
    if (n < (int16_t)PKT_MIN || len > MAX_BODY || (uint8_t)(len + enc[2]) != 0
        || n != (int16_t)(PKT_MIN + len) || crc16(enc, (uint8_t)n) != 0) {
        err_count++;
        return;
    }
    ok_count++;
    handler(enc[3], enc[4], &enc[PKT_HEADER], len);
}

void serial_poll(packet_handler_t handler)
{
    while (ring_tail != ring_head) {
        uint8_t b = ring[ring_tail];
        ring_tail = (uint8_t)((ring_tail + 1u) & (RING - 1u));
        if (b != 0) {
            if (discarding) continue;
            if (enc_n >= MAX_ENC) { err_count++; discarding = 1; enc_n = 0; continue; }
            enc[enc_n++] = b;
            continue;
        }
        if (!discarding && enc_n)
            finish_packet(handler);
        discarding = 0;
        enc_n = 0;
    }
}

void serial_send(uint8_t type, const uint8_t *body, uint8_t len)
{
    static uint8_t raw[MAX_RAW];
    if (len > MAX_BODY)
        return;
    raw[0] = VERSION_BYTE;
    raw[1] = len;
    raw[2] = (uint8_t)-len;                     /* length check: len + raw[2] = 0 (mod 256) */
    raw[3] = type;
    raw[4] = tx_seq++;
    for (uint8_t i = 0; i < len; i++)
        raw[PKT_HEADER + i] = body[i];
    uint8_t n = (uint8_t)(len + PKT_HEADER);
    uint16_t crc = crc16(raw, n);
    raw[n++] = (uint8_t)(crc >> 8);
    raw[n++] = (uint8_t)crc;
    /* COBS: each block = code (1 + length of the run of non-zero bytes), then the run. A
     * packet is at most MAX_RAW = 87 bytes, so no run reaches the 254-byte block limit. */
    uint8_t start = 0, end;
    do {
        end = start;
        while (end < n && raw[end] != 0)
            end++;
        serial_write_byte((uint8_t)(end - start + 1u));
        for (uint8_t i = start; i < end; i++)
            serial_write_byte(raw[i]);
        start = (uint8_t)(end + 1u);
    } while (end < n);
    serial_write_byte(0x00);
}
