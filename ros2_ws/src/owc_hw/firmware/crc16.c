#include "crc16.h"
#include <util/crc16.h>

/* avr-libc's _crc_xmodem_update is poly 0x1021 unreflected; with init 0xFFFF it is
 * CRC-16/CCITT-FALSE, the same as owc_hw.link.crc. */
uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    return _crc_xmodem_update(crc, byte);
}

uint16_t crc16(const uint8_t *data, uint8_t len)
{
    uint16_t crc = CRC16_INIT;
    while (len--)
        crc = _crc_xmodem_update(crc, *data++);
    return crc;
}
