# The generated controller and the replay harness, built on the host with the strict flags.
#
#   make -C codegen GEN=../generated                 # build/generated/liblqrdob.a and .../replay
#   make -C codegen GEN=../generated check TOL=1e-12 # replay vectors.csv, fail above TOL
#   make -C codegen GEN=../generated size            # text/data/bss of the controller objects
#
# GEN is the folder `lqrdob codegen -o` wrote (relative to codegen/ with -C); PREFIX its --prefix.
# Cross build of the library only (the harness needs a host C library):
#   make -C codegen GEN=... OUT=build-m4 CC=arm-none-eabi-gcc SIZE=arm-none-eabi-size \
#        ARCH="-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard" lib size

GEN    ?= ../generated
PREFIX ?= lqrdob
# One build folder per GEN: two generated folders never share (and silently reuse) an object.
OUT    ?= build/$(notdir $(abspath $(GEN)))
TOL    ?= 1e-12
ROWS   ?=
ARCH   ?=
OPT    ?= -O2
# The strict firmware flag set the generated code is tested with (tests/test_codegen_strict.py).
WARN   ?= -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Wshadow -Wcast-qual -Wstrict-prototypes \
          -Wmissing-prototypes -Werror
CFLAGS ?= -std=c99 $(WARN) $(OPT) $(ARCH)
SIZE   ?= size
AR     ?= ar

HERE      := $(dir $(lastword $(MAKEFILE_LIST)))
PREFIX_UC := $(shell echo '$(PREFIX)' | tr '[:lower:]' '[:upper:]')
LIB_OBJ   := $(OUT)/$(PREFIX).o
HEADERS   := $(GEN)/$(PREFIX).h

all: lib $(OUT)/replay
lib: $(OUT)/lib$(PREFIX).a

$(OUT):
	mkdir -p $(OUT)

$(OUT)/%.o: $(GEN)/%.c $(HEADERS) | $(OUT)
	$(CC) $(CFLAGS) -I$(GEN) -c $< -o $@

$(OUT)/lib$(PREFIX).a: $(LIB_OBJ)
	$(AR) rcs $@ $^

$(OUT)/replay: $(HERE)replay.c $(OUT)/lib$(PREFIX).a $(HEADERS)
	$(CC) $(CFLAGS) -I$(GEN) -DLQRDOB_REPLAY_PREFIX=$(PREFIX) -DLQRDOB_REPLAY_PREFIX_UC=$(PREFIX_UC) \
	    $< $(OUT)/lib$(PREFIX).a $(LDFLAGS) -o $@

check: $(OUT)/replay
	$(OUT)/replay $(GEN)/vectors.csv $(TOL) $(ROWS)

size: $(LIB_OBJ)
	$(SIZE) $(LIB_OBJ)

clean:
	rm -rf $(OUT)

.PHONY: all lib check size clean

# Processor-in-the-loop on QEMU's Cortex-M4F (codegen/PIL.md): make -C codegen GEN=... pil
include $(HERE)pil/pil.mk
