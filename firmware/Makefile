# Firmware build with Debian's gcc-avr + avr-libc + arduino-core-avr (no PlatformIO needed).
# The same sources, flags and pin configurations as platformio.ini (a test checks it).
#
#   make                 all firmware builds + avr-size + build/sizes.json + simavr harness
#   make test            host-compiled C unit tests (protocol, state machine, shared vectors)
#   make fuzz            libFuzzer + ASan + UBSan on the frame decoder for FUZZ_SECONDS
#   make flash PORT=/dev/ttyUSB0 [ENV=uno]   upload with avrdude (arduino bootloader)
#   make FW_BAUD=115200  the same builds with another UART rate, in build/baud-115200
#   make sizes           print the size table again
#   make pio-build       every env with PlatformIO too (../tools/pio.sh), and check the sizes agree
#   make optiboot        build/optiboot/optiboot_atmega328.hex, the Uno's bootloader, from source
#   make sim-upload [ENV=uno] [METHOD=make|pio]   upload through the bootloader in simavr, end to end
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR    := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/standard
# FW_BAUD=N: the UART rate of every firmware build (default: include/config.h, 250000); such
# builds go to build/baud-N so they never mix with the default ones
FW_BAUD     ?=
BUILD       ?= build$(if $(FW_BAUD),/baud-$(FW_BAUD))
BAUD_FLAGS  := $(if $(FW_BAUD),-DFW_BAUD=$(FW_BAUD)UL)
MCU         := atmega328p
F_CPU       := 16000000L
PYTHON      ?= python3
FUZZ_SECONDS ?= 20

# ---- builds: one per PlatformIO environment (name = env name) ------------------------------
ENVS := uno uno_tb6612 uno_dualpwm nanoatmega328 nanoatmega328old
ENV_FLAGS_uno              := -DFW_BOARD=1 -DFW_DRIVER=1 -DFW_WATCHDOG=1
ENV_FLAGS_uno_tb6612       := -DFW_BOARD=1 -DFW_DRIVER=2 -DFW_WATCHDOG=1
ENV_FLAGS_uno_dualpwm      := -DFW_BOARD=1 -DFW_DRIVER=3 -DFW_WATCHDOG=1
ENV_FLAGS_nanoatmega328    := -DFW_BOARD=2 -DFW_DRIVER=1 -DFW_WATCHDOG=1
ENV_FLAGS_nanoatmega328old := -DFW_BOARD=3 -DFW_DRIVER=1 -DFW_WATCHDOG=0
# the board macro the Arduino IDE / PlatformIO define (the core is the same for all of them)
BOARD_DEF_uno              := -DARDUINO_AVR_UNO
BOARD_DEF_uno_tb6612       := -DARDUINO_AVR_UNO
BOARD_DEF_uno_dualpwm      := -DARDUINO_AVR_UNO
BOARD_DEF_nanoatmega328    := -DARDUINO_AVR_NANO
BOARD_DEF_nanoatmega328old := -DARDUINO_AVR_NANO
UPLOAD_BAUD_uno              := 115200
UPLOAD_BAUD_uno_tb6612       := 115200
UPLOAD_BAUD_uno_dualpwm      := 115200
UPLOAD_BAUD_nanoatmega328    := 115200
UPLOAD_BAUD_nanoatmega328old := 57600
# the build that flash and sim-upload write
ENV ?= uno

# project sources and flags (platformio.ini: src_dir, lib_dir, include_dir, build_flags)
FW_SRCS  := src/main.cpp lib/protocol/protocol.c lib/fwcore/fwcore.c
FW_FLAGS := -Wall -Wextra -Iinclude -Ilib/protocol -Ilib/fwcore

# the Arduino IDE 1.8 / PlatformIO atmelavr compiler flags
CC_AVR  := avr-gcc
CXX_AVR := avr-g++
AR_AVR  := avr-gcc-ar
ARCH_FLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_ARCH_AVR
OPT_FLAGS  := -Os -g -ffunction-sections -fdata-sections -flto -fno-fat-lto-objects
CFLAGS_AVR   := $(ARCH_FLAGS) $(OPT_FLAGS) -std=gnu11
CXXFLAGS_AVR := $(ARCH_FLAGS) $(OPT_FLAGS) -std=gnu++11 -fpermissive -fno-exceptions \
                -fno-threadsafe-statics -Wno-error=narrowing -DDECIMAL_DIG=__DECIMAL_DIG__
LDFLAGS_AVR  := -mmcu=$(MCU) -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections
CORE_INC := -I$(CORE_DIR) -I$(VARIANT_DIR)

CORE_C   := $(wildcard $(CORE_DIR)/*.c)
CORE_CXX := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S   := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJS := $(patsubst $(CORE_DIR)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CXX) $(CORE_S))

# ---- host tools ----------------------------------------------------------------------------
HOST_CC     ?= gcc
HOST_CFLAGS := -std=c99 -O1 -g -Wall -Wextra -Werror -Ilib/protocol -Ilib/fwcore -Iinclude
SIMAVR_INC  ?= /usr/include/simavr
HARNESS     := $(BUILD)/simavr-harness
TESTS       := $(BUILD)/test_protocol $(BUILD)/test_fwcore
DRIVER      := $(BUILD)/fwcore_driver

.PHONY: all firmware sizes test fuzz harness host-tools flash clean test-elf pio-build optiboot sim-upload
all: firmware harness host-tools test-elf
	@$(MAKE) --no-print-directory sizes

firmware: $(foreach e,$(ENVS),$(BUILD)/$(e)/firmware.hex $(BUILD)/$(e)/pins.json)

sizes: firmware
	@$(PYTHON) tools/sizes.py $(BUILD) $(ENVS)

$(BUILD)/core/%.c.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(CC_AVR) -c $(CFLAGS_AVR) -DARDUINO_AVR_UNO -w $(CORE_INC) $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE_DIR)/%.cpp
	@mkdir -p $(@D)
	$(CXX_AVR) -c $(CXXFLAGS_AVR) -DARDUINO_AVR_UNO -w $(CORE_INC) $< -o $@
$(BUILD)/core/%.S.o: $(CORE_DIR)/%.S
	@mkdir -p $(@D)
	$(CC_AVR) -c -x assembler-with-cpp $(ARCH_FLAGS) -flto $(CORE_INC) $< -o $@
$(BUILD)/core/core.a: $(CORE_OBJS)
	rm -f $@
	$(AR_AVR) rcs $@ $^

define ENV_RULES
$(BUILD)/$(1)/main.cpp.o: src/main.cpp $(wildcard include/*.h lib/*/*.h) Makefile
	@mkdir -p $$(@D)
	$(CXX_AVR) -c $(CXXFLAGS_AVR) $(BOARD_DEF_$(1)) $(FW_FLAGS) $(ENV_FLAGS_$(1)) $(BAUD_FLAGS) $(CORE_INC) $$< -o $$@
$(BUILD)/$(1)/protocol.c.o: lib/protocol/protocol.c lib/protocol/protocol.h Makefile
	@mkdir -p $$(@D)
	$(CC_AVR) -c $(CFLAGS_AVR) $(BOARD_DEF_$(1)) $(FW_FLAGS) $(ENV_FLAGS_$(1)) $$< -o $$@
$(BUILD)/$(1)/fwcore.c.o: lib/fwcore/fwcore.c $(wildcard lib/*/*.h) Makefile
	@mkdir -p $$(@D)
	$(CC_AVR) -c $(CFLAGS_AVR) $(BOARD_DEF_$(1)) $(FW_FLAGS) $(ENV_FLAGS_$(1)) $$< -o $$@
$(BUILD)/$(1)/firmware.elf: $(BUILD)/$(1)/main.cpp.o $(BUILD)/$(1)/protocol.c.o $(BUILD)/$(1)/fwcore.c.o $(BUILD)/core/core.a
	$(CC_AVR) $(LDFLAGS_AVR) -o $$@ $$^ -lm
	avr-size $$@
$(BUILD)/$(1)/firmware.hex: $(BUILD)/$(1)/firmware.elf
	avr-objcopy -O ihex -R .eeprom $$< $$@
$(BUILD)/$(1)/pins.json: tools/pins_dump.c include/config.h Makefile
	@mkdir -p $$(@D)
	$(HOST_CC) -std=c99 -Wall -Iinclude $(ENV_FLAGS_$(1)) -DFW_ENV_NAME='"$(1)"' $$< -o $(BUILD)/$(1)/pins_dump
	$(BUILD)/$(1)/pins_dump > $$@
endef
$(foreach e,$(ENVS),$(eval $(call ENV_RULES,$(e))))

# test-only build: the Uno L298N firmware plus a hook that hangs on message 0x7E, so the
# simavr tests can check that the watchdog resets the board (never flash this one)
ENV_FLAGS_uno_testhooks := $(ENV_FLAGS_uno) -DFW_TEST_HOOKS=1
BOARD_DEF_uno_testhooks := -DARDUINO_AVR_UNO
$(eval $(call ENV_RULES,uno_testhooks))
test-elf: $(BUILD)/uno_testhooks/firmware.hex $(BUILD)/uno_testhooks/pins.json

# ---- simavr harness ------------------------------------------------------------------------
harness: $(HARNESS)
$(HARNESS): sim/harness.c Makefile
	@mkdir -p $(@D)
	$(HOST_CC) -std=gnu99 -O2 -g -Wall -Wextra -I$(SIMAVR_INC) $< -o $@ -lsimavr -lelf -lm -lpthread

# ---- host-compiled tests -------------------------------------------------------------------
LIB_SRCS := lib/protocol/protocol.c lib/fwcore/fwcore.c
HOST_PORT := test/host_port.c   # the host implementation of lib/fwcore/fw_port.h
host-tools: $(TESTS) $(DRIVER)
$(BUILD)/test_protocol: test/test_protocol.c test/vectors.h lib/protocol/protocol.c lib/protocol/protocol.h
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -fsanitize=address,undefined $< lib/protocol/protocol.c -o $@
$(BUILD)/test_fwcore: test/test_fwcore.c $(LIB_SRCS) $(HOST_PORT) test/host_port.h $(wildcard lib/*/*.h)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -Itest -fsanitize=address,undefined $< $(LIB_SRCS) $(HOST_PORT) -o $@
$(DRIVER): test/fwcore_driver.c $(LIB_SRCS) $(HOST_PORT) test/host_port.h $(wildcard lib/*/*.h)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -Itest $< $(LIB_SRCS) $(HOST_PORT) -o $@

test: $(TESTS)
	$(BUILD)/test_protocol lib/protocol/test_vectors.json
	$(BUILD)/test_fwcore

# ---- fuzzer (clang libFuzzer + ASan + UBSan) -----------------------------------------------
FUZZER := $(BUILD)/fuzz_decoder
$(FUZZER): test/fuzz_decoder.c $(LIB_SRCS) $(HOST_PORT) test/host_port.h $(wildcard lib/*/*.h)
	@mkdir -p $(@D)
	clang -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	      -Ilib/protocol -Ilib/fwcore -Iinclude -Itest $< $(LIB_SRCS) $(HOST_PORT) -o $@
fuzz: $(FUZZER)
	@$(PYTHON) tools/fuzz_seeds.py lib/protocol/test_vectors.json $(BUILD)/fuzz-corpus
	$(FUZZER) -max_total_time=$(FUZZ_SECONDS) -max_len=256 -print_final_stats=1 -artifact_prefix=$(BUILD)/ $(BUILD)/fuzz-corpus

# ---- PlatformIO: the same envs, built by PlatformIO, compared with the builds above ---------
PIO ?= ../tools/pio.sh
pio-build: firmware
	$(PIO) run -d . $(foreach e,$(ENVS),-e $(e))
	$(PYTHON) tools/compare_builds.py $(BUILD) .pio/build $(ENVS)

# ---- bootloaders for the simulated upload ---------------------------------------------------
# Debian's optiboot_atmega328.hex does not fit: rebuilt with gcc 5.4 it is 532 B, past the 512 B
# boot section (its last 20 B land beyond the 32 KB flash, and its version word overwrites code).
# Built here from the same optiboot.c (4.4) with the Uno's settings and the flags that make it fit.
OPTIBOOT_DIR := $(ARDUINO_DIR)/bootloaders/optiboot
OPTIBOOT_HEX := $(BUILD)/optiboot/optiboot_atmega328.hex
OPTIBOOT_CFLAGS := -g -Wall -Os -fno-inline-small-functions -fno-split-wide-types -mrelax \
                   -fno-tree-scev-cprop -fno-jump-tables -fno-move-loop-invariants -mmcu=atmega328p \
                   -DF_CPU=16000000L -DLED_START_FLASHES=3 -DBAUD_RATE=115200 -I$(OPTIBOOT_DIR)
optiboot: $(OPTIBOOT_HEX)
$(OPTIBOOT_HEX): $(OPTIBOOT_DIR)/optiboot.c Makefile
	@mkdir -p $(@D)
	$(CC_AVR) $(OPTIBOOT_CFLAGS) -c $< -o $(@D)/optiboot.o
	$(CC_AVR) $(OPTIBOOT_CFLAGS) -Wl,--section-start=.text=0x7e00 -Wl,--section-start=.version=0x7ffe \
	    -Wl,--relax -Wl,--gc-sections -nostartfiles -nostdlib $(@D)/optiboot.o -o $(@D)/optiboot.elf
	@size=$$(avr-size -A $(@D)/optiboot.elf | awk '$$1==".text"{print $$2}'); \
	 test "$$size" -le 510 || { echo "optiboot: $$size B of code does not fit the 512 B boot section"; exit 1; }
	avr-objcopy -j .text -j .data -j .version --set-section-flags .version=alloc,load -O ihex $(@D)/optiboot.elf $@
# the old Nano's bootloader (ATmegaBOOT, 57600 baud, 2 KB boot section) fits as Debian ships it
BOOT_HEX_uno              := $(OPTIBOOT_HEX)
BOOT_HEX_uno_tb6612       := $(OPTIBOOT_HEX)
BOOT_HEX_uno_dualpwm      := $(OPTIBOOT_HEX)
BOOT_HEX_nanoatmega328    := $(OPTIBOOT_HEX)
BOOT_HEX_nanoatmega328old := $(ARDUINO_DIR)/bootloaders/atmega/ATmegaBOOT_168_atmega328.hex

# ---- the upload, end to end, in simavr: the bootloader runs with its UART on TCP, avrdude (or
# PlatformIO) writes the firmware through it, then `host doctor` talks to the firmware it started.
METHOD   ?= make
HOST_CLI ?= $(abspath ../.venv/bin/host)
sim-upload: $(BUILD)/$(ENV)/firmware.hex $(HARNESS) $(BOOT_HEX_$(ENV))
	@$(PYTHON) tools/sim_upload.py --env $(ENV) --method $(METHOD) --harness $(HARNESS) \
	    --boot $(BOOT_HEX_$(ENV)) --baud $(UPLOAD_BAUD_$(ENV)) --host-cli $(HOST_CLI) --pio $(PIO)

# ---- flashing ------------------------------------------------------------------------------
flash: $(BUILD)/$(ENV)/firmware.hex
	@test -n "$(PORT)" || { echo "flash: give the port, e.g. make -C firmware flash PORT=/dev/ttyUSB0 [ENV=uno] (or PORT=net:HOST:PORT)"; exit 2; }
	@command -v avrdude >/dev/null || { echo "flash: avrdude not found (sudo apt-get install avrdude)"; exit 2; }
	avrdude -p m328p -c arduino -P $(PORT) -b $(UPLOAD_BAUD_$(ENV)) -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)
