/* Host serial link: UART 115200 8N1, protocol v2 as owc_hw/link/serial_proto.py (docs/LINK.md):
 * packet = COBS(version byte, length N, length check -N, type, seq, body[N], CRC-16 MSB first)
 * + 0x00. The length field makes a byte lost or added on the line always fail (v1 had none, and
 * a trailing 0x00 gained or lost could pass its CRC). */
#ifndef OWC_SERIAL_H
#define OWC_SERIAL_H
#include <stdint.h>

#define PROTOCOL_VERSION 2u
#define VERSION_BYTE 0xA2u     /* 0xA0 | PROTOCOL_VERSION: no v1 type, above any COBS code */
#define PKT_HEADER 5u          /* version, length, length check, type, seq */
#define PKT_MIN (PKT_HEADER + 2u)
#define MAX_BODY 80u

enum {
    PKT_PING = 0x01, PKT_SET_SLOT = 0x02, PKT_TX_BEACON = 0x03, PKT_GET_STATS = 0x04,
    PKT_STOP_TX = 0x05,
    PKT_ACK = 0x81, PKT_NACK = 0x82, PKT_RX_FRAME = 0x83, PKT_STATS = 0x84, PKT_BOOT = 0x85,
};
enum { NACK_BAD_LENGTH = 1, NACK_BAD_VALUE = 2, NACK_UNKNOWN_TYPE = 3 };

typedef void (*packet_handler_t)(uint8_t type, uint8_t seq, const uint8_t *body, uint8_t len);

void serial_init(void);
/* Decode all bytes received so far; call `handler` for each v2 packet whose length and CRC
 * check. Anything else is counted in serial_error_count() (another protocol version, e.g. a v1
 * host, also in serial_version_error_count()). */
void serial_poll(packet_handler_t handler);
uint8_t serial_rx_pending(void);
/* Send one packet with the next MCU sequence number (blocking, ~87 us a byte). */
void serial_send(uint8_t type, const uint8_t *body, uint8_t len);
void serial_write_byte(uint8_t b);
uint16_t serial_ok_count(void);
uint16_t serial_error_count(void);
uint16_t serial_version_error_count(void);

#endif
