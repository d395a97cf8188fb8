/* Optical link: Manchester Tx on the LED pin, sampled Rx with edge-locked clock recovery,
 * and the TDMA slot clock. All timing comes from one Timer1 interrupt at TICK_HZ. */
#ifndef OWC_OPTICAL_H
#define OWC_OPTICAL_H
#include <stdint.h>
#include "config.h"

typedef struct {
    uint16_t frames_ok, crc_errors, decode_errors, rx_overruns;
} optical_rx_stats_t;

void optical_init(void);
uint32_t optical_millis(void);
/* 1 if a millisecond tick passed since the last call (then cleared). */
uint8_t optical_ms_elapsed(void);

/* Start sending one frame with this payload (1..MAX_PAYLOAD bytes); 0 if Tx busy or bad len. */
uint8_t optical_tx_start(const uint8_t *payload, uint8_t len);
uint8_t optical_tx_busy(void);

/* Own slot = [index * slot_ms, (index + 1) * slot_ms) of a cycle of count * slot_ms, counted
 * from this call. Returns 0 (and changes nothing) on bad values. */
uint8_t optical_set_slot(uint8_t index, uint8_t count, uint16_t slot_ms);
/* 1 once per own slot start (then cleared). */
uint8_t optical_slot_started(void);

/* A received frame with good CRC: copies the payload, returns its length; 0 if none.
 * Frames with a bad CRC are counted and dropped here. */
uint8_t optical_rx_take(uint8_t *payload);
uint8_t optical_rx_pending(void);
void optical_rx_stats(optical_rx_stats_t *out);

#endif
