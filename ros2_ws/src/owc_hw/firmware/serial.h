/* Host serial link: UART 115200 8N1, packets = COBS(type, seq, body, CRC-16 MSB first) + 0x00,
 * as owc_hw/link/serial_proto.py. */
#ifndef OWC_SERIAL_H
#define OWC_SERIAL_H
#include <stdint.h>

#define MAX_BODY 80u

enum {
    PKT_PING = 0x01, PKT_SET_SLOT = 0x02, PKT_TX_BEACON = 0x03, PKT_GET_STATS = 0x04,
    PKT_STOP_TX = 0x05,
    PKT_ACK = 0x81, PKT_NACK = 0x82, PKT_RX_FRAME = 0x83, PKT_STATS = 0x84, PKT_BOOT = 0x85,
};
enum { NACK_BAD_LENGTH = 1, NACK_BAD_VALUE = 2, NACK_UNKNOWN_TYPE = 3 };

typedef void (*packet_handler_t)(uint8_t type, uint8_t seq, const uint8_t *body, uint8_t len);

void serial_init(void);
/* Decode all bytes received so far; call `handler` for each packet with a good CRC. */
void serial_poll(packet_handler_t handler);
uint8_t serial_rx_pending(void);
/* Send one packet with the next MCU sequence number (blocking, ~87 us a byte). */
void serial_send(uint8_t type, const uint8_t *body, uint8_t len);
void serial_write_byte(uint8_t b);
uint16_t serial_ok_count(void);
uint16_t serial_error_count(void);

#endif
