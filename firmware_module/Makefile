# mavid firmware core: host libraries (ctypes), 24-hour drift check, and the target harness
# for Cortex-M7 (QEMU) and ATmega2560 (simavr). mavid/bench/firmware_driver.py drives this file.
#   make host                       shared libraries + long_flight (float and double)
#   make m7 SAMPLES=path/samples.h  Cortex-M7 harness ELF (+ host harness, same samples)
#   make avr SAMPLES=path/samples.h ATmega2560 harness ELF
BUILD ?= build
SAMPLES ?= $(BUILD)/samples.h
SAMPLES_DIR = $(dir $(SAMPLES))

CORE = core/mavid_id.c
CORE_H = core/mavid_id.h
HARNESS = harness/harness.c harness/plat.h $(SAMPLES)

# Bit-for-bit reproducibility across targets: no contraction into FMA, no fast math,
# sqrt inlined as the IEEE instruction (no errno path).
FPFLAGS = -ffp-contract=off -fno-fast-math -fno-math-errno
WARN = -std=c99 -Wall -Wextra -pedantic -Wdouble-promotion
CC ?= gcc
HOST_CFLAGS = -O2 $(WARN) $(FPFLAGS) -fPIC -Icore
# x86-64 uses SSE for float (never x87 extended precision): pin it for the bit-exact check.
ifeq ($(shell uname -m),x86_64)
HOST_CFLAGS += -msse2 -mfpmath=sse
endif

ARM_CC = arm-none-eabi-gcc
ARM_CFLAGS = -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard -O2 $(WARN) $(FPFLAGS) \
	-ffunction-sections -fdata-sections -Icore -Iharness
AVR_CC = avr-gcc
AVR_CFLAGS = -mmcu=atmega2560 -O2 -std=gnu99 -Wall -Wextra $(FPFLAGS) -ffunction-sections \
	-fdata-sections -Icore -Iharness

.PHONY: host m7 avr all clean
all: host

host: $(BUILD)/host/libmavid_id.so $(BUILD)/host/libmavid_id_double.so \
      $(BUILD)/host/long_flight $(BUILD)/host/long_flight_double $(BUILD)/host/update_cost

$(BUILD)/host/libmavid_id.so: $(CORE) $(CORE_H) host/mavid_host.c
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -shared -o $@ $(CORE) host/mavid_host.c -lm

$(BUILD)/host/libmavid_id_double.so: $(CORE) $(CORE_H) host/mavid_host.c
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -DMAVID_DOUBLE=1 -shared -o $@ $(CORE) host/mavid_host.c -lm

$(BUILD)/host/long_flight: $(CORE) $(CORE_H) host/long_flight.c
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -o $@ $(CORE) host/long_flight.c -lm

$(BUILD)/host/long_flight_double: $(CORE) $(CORE_H) host/long_flight.c
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -DMAVID_DOUBLE=1 -o $@ $(CORE) host/long_flight.c -lm

$(BUILD)/host/update_cost: $(CORE) $(CORE_H) host/update_cost.c
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -o $@ $(CORE) host/update_cost.c -lm

# The harness on the host: the reference the targets are compared with.
$(SAMPLES_DIR)harness_host: $(CORE) $(CORE_H) $(HARNESS) harness/plat_host.c
	$(CC) $(HOST_CFLAGS) -I$(SAMPLES_DIR) -o $@ $(CORE) harness/harness.c harness/plat_host.c -lm

m7: $(SAMPLES_DIR)harness_m7.elf $(SAMPLES_DIR)mavid_id_m7.o $(SAMPLES_DIR)harness_host
$(SAMPLES_DIR)harness_m7.elf: $(CORE) $(CORE_H) $(HARNESS) harness/plat_m7.c \
		harness/startup_m7.c harness/m7.ld
	$(ARM_CC) $(ARM_CFLAGS) -I$(SAMPLES_DIR) -nostartfiles -specs=nano.specs -Wl,--gc-sections \
		-T harness/m7.ld -o $@ $(CORE) harness/harness.c harness/plat_m7.c harness/startup_m7.c
$(SAMPLES_DIR)mavid_id_m7.o: $(CORE) $(CORE_H)
	$(ARM_CC) $(ARM_CFLAGS) -fstack-usage -c -o $@ $(CORE)

avr: $(SAMPLES_DIR)harness_avr.elf $(SAMPLES_DIR)mavid_id_avr.o $(SAMPLES_DIR)harness_host
$(SAMPLES_DIR)harness_avr.elf: $(CORE) $(CORE_H) $(HARNESS) harness/plat_avr.c
	$(AVR_CC) $(AVR_CFLAGS) -I$(SAMPLES_DIR) -Wl,--gc-sections -o $@ $(CORE) harness/harness.c \
		harness/plat_avr.c -lm
$(SAMPLES_DIR)mavid_id_avr.o: $(CORE) $(CORE_H)
	$(AVR_CC) $(AVR_CFLAGS) -fstack-usage -c -o $@ $(CORE)

clean:
	rm -rf $(BUILD)
