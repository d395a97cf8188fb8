# simavr harness: 2..4 ATmega328P + optical channel + pty UARTs (see owc_link_sim.c).
CC      ?= gcc
CFLAGS  ?= -O2 -Wall -Wextra
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr)
SIMAVR_LIBS   := $(shell pkg-config --libs simavr) -lelf

all: build/owc_link_sim

build/owc_link_sim: owc_link_sim.c | build
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) $< -o $@ $(SIMAVR_LIBS)

build:
	mkdir -p $@

clean:
	rm -rf build

.PHONY: all clean
