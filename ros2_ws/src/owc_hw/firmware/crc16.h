#ifndef OWC_CRC16_H
#define OWC_CRC16_H
#include <stdint.h>
/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, check 0x29B1 ("123456789"). */
#define CRC16_INIT 0xFFFFu
uint16_t crc16_update(uint16_t crc, uint8_t byte);
uint16_t crc16(const uint8_t *data, uint8_t len);
#endif
