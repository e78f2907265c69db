# The C testbed (README.md). GNU make; every output goes to $(BUILD).
#   make                      $(BUILD)/crane-testbed (simulated crane) and $(BUILD)/testbed-selftest
#   make HARDWARE=my_rig.c    crane-testbed with the rig's hardware.h functions
#   make SANITIZE=1           with AddressSanitizer and UndefinedBehaviorSanitizer
SRC := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
CC ?= cc
BUILD ?= build
HARDWARE ?= $(SRC)hardware_sim.c
SANITIZE ?=

# -ffp-contract=off and no -ffast-math: the simulated crane must do Python's arithmetic to the bit
CFLAGS = -std=c99 -D_POSIX_C_SOURCE=200809L -O2 -Wall -Wextra -Werror -ffp-contract=off
LDLIBS = -lcrypto -lm -lpthread
ifeq ($(SANITIZE),1)
CFLAGS += -fsanitize=address,undefined -fno-omit-frame-pointer -g
LDFLAGS += -fsanitize=address,undefined
endif

HEADERS := $(wildcard $(SRC)*.h)
HARDWARE_OBJECT := $(BUILD)/hardware-$(notdir $(basename $(HARDWARE))).o

all: $(BUILD)/crane-testbed $(BUILD)/testbed-selftest

$(BUILD)/crane-testbed: $(BUILD)/crane_testbed.o $(BUILD)/protocol.o $(BUILD)/receiver.o $(BUILD)/keyfile.o \
		$(HARDWARE_OBJECT)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

# the self-test checks the simulated crane's drive, whatever crane the program is built with
SIM_OBJECT := $(BUILD)/hardware-hardware_sim.o
$(BUILD)/testbed-selftest: $(BUILD)/selftest.o $(BUILD)/protocol.o $(BUILD)/receiver.o $(SIM_OBJECT)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BUILD)/%.o: $(SRC)%.c $(HEADERS) $(BUILD)/flags
	$(CC) $(CFLAGS) -c -o $@ $<

# the rig's file may live anywhere; it includes "hardware.h" from here
$(HARDWARE_OBJECT): $(HARDWARE) $(HEADERS) $(BUILD)/flags
	$(CC) $(CFLAGS) -I$(SRC) -c -o $@ $<

ifneq ($(SIM_OBJECT),$(HARDWARE_OBJECT))
$(SIM_OBJECT): $(SRC)hardware_sim.c $(HEADERS) $(BUILD)/flags
	$(CC) $(CFLAGS) -c -o $@ $<
endif

# rewritten when the compiler or its flags change, so that objects of another build are rebuilt
$(BUILD)/flags: FORCE
	@mkdir -p $(BUILD)
	@echo '$(CC) $(CFLAGS) $(LDFLAGS) $(LDLIBS)' | cmp -s - $@ || echo '$(CC) $(CFLAGS) $(LDFLAGS) $(LDLIBS)' > $@

clean:
	rm -rf $(BUILD)

.PHONY: all clean FORCE
