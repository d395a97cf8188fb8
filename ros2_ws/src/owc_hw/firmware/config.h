/* Build-time constants shared by the firmware modules. The formats they implement are
 * documented in docs/LINK.md and mirrored by the owc_hw.link Python modules. */
#ifndef OWC_CONFIG_H
#define OWC_CONFIG_H

#include <avr/io.h>

#ifndef F_CPU
#define F_CPU 16000000UL
#endif

/* Optical line: 2 kbit/s Manchester = 4000 chips/s; the receiver samples 4 times a chip, so
 * one timer tick (Timer1, CTC) = 62.5 us. Timer1 leaves Timer0 (millis-style code) and
 * Timer2 (tone(), PWM on pins 3/11) free. */
#define BIT_RATE          2000u
#define SAMPLES_PER_CHIP  4u
#define TICK_HZ           (BIT_RATE * 2u * SAMPLES_PER_CHIP)
#define TICKS_PER_MS      (TICK_HZ / 1000u)

/* IR LED driver on PD6 (Arduino pin 6), phototransistor comparator output on PD2 (pin 2).
 * RX_ACTIVE_LOW: set to 1 for a phototransistor pulling the pin low when lit. */
#define LED_DDR   DDRD
#define LED_PORT  PORTD
#define LED_BIT   PD6
#define RX_PINR   PIND
#define RX_BIT    PD2
#ifndef RX_ACTIVE_LOW
#define RX_ACTIVE_LOW 0
#endif

#define MAX_PAYLOAD   64u
/* TX_BEACON takes exactly one beacon (owc_hw/link/beacon.py, version 1, 15 bytes): anything
 * else is NACKed, so a wrong or cut payload is never put on the air. */
#define BEACON_LEN     15u
#define BEACON_VERSION 1u
#define FRAME_OVERHEAD 7u          /* preamble 2, sync 2, length 1, CRC 2 */
#define SYNC_HI 0xD3u
#define SYNC_LO 0x91u
/* ms on air for a payload of n bytes: 8 bits a byte at BIT_RATE */
#define FRAME_MS(n) ((uint16_t)(((FRAME_OVERHEAD + (n)) * 8000ul + BIT_RATE - 1) / BIT_RATE))

#define DEADMAN_MS 2000u           /* no valid host packet this long: stop optical Tx */
#define BAUD       115200ul

#endif
