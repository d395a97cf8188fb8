# ATmega328P firmware, plain avr-libc. `make` builds build/owc_link.elf/.hex; `make flash
# PORT=/dev/ttyUSB0` programs an Arduino (optiboot) with avrdude; `make sim` builds the
# simavr harness in sim/.
MCU    ?= atmega328p
F_CPU  ?= 16000000UL
CC      = avr-gcc
OBJCOPY = avr-objcopy
SIZE    = avr-size
CFLAGS  = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror \
          -ffunction-sections -fdata-sections $(EXTRA_CFLAGS)
LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections
SRCS    = main.c optical.c serial.c crc16.c
BUILD   = build
OBJS    = $(SRCS:%.c=$(BUILD)/%.o)
PORT   ?= /dev/ttyUSB0

all: $(BUILD)/owc_link.hex

$(BUILD)/%.o: %.c config.h optical.h serial.h crc16.h | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/owc_link.elf: $(OBJS)
	$(CC) $(LDFLAGS) $^ -o $@
	$(SIZE) $@

$(BUILD)/owc_link.hex: $(BUILD)/owc_link.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD):
	mkdir -p $@

flash: $(BUILD)/owc_link.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -U flash:w:$<:i

sim:
	$(MAKE) -C sim

clean:
	rm -rf $(BUILD)
	$(MAKE) -C sim clean

.PHONY: all flash sim clean
