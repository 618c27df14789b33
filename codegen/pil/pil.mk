# Processor-in-the-loop under emulation, included by codegen/Makefile (GEN, PREFIX, PREFIX_UC, OUT,
# HEADERS, HERE come from there):
#
#   make -C codegen GEN=../generated/float pil [PIL_ROWS=20000] [PIL_JSON=figures.json]
#
# Builds the controller in GEN with pil_main.c and the first PIL_ROWS rows of GEN/vectors.csv
# compiled in, for the Cortex-M4F twice (-ffp-contract=off and =fast) and for the host
# (-ffp-contract=off); runs the M4F builds on QEMU's mps2-an386 and compares every u with the host
# run and with the Python model (codegen/PIL.md).

PIL_ROWS    ?= 20000
PIL_CC      ?= arm-none-eabi-gcc
PIL_HOSTCC  ?= $(CC)
QEMU        ?= qemu-system-arm
PYTHON      ?= python3
PIL_TIMEOUT ?= 120
PIL_JSON    ?=
PIL_ARCH    := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
PIL_CFLAGS  := -std=c99 -pedantic -Wall -Wextra -Werror -O2
PIL_DIR     := $(HERE)pil/
PIL_OUT     := $(OUT)/pil
PIL_TABLE   := $(PIL_OUT)/pil_table_$(PIL_ROWS).c
PIL_SRC     := $(GEN)/$(PREFIX).c $(PIL_DIR)pil_main.c $(PIL_TABLE)
# A two-axis step's header defines <PREFIX>_NU: the harness is built for its r[NU], u[NU].
PIL_NU      := $(shell sed -n 's/^\#define $(PREFIX_UC)_NU \([0-9][0-9]*\).*/\1/p' $(GEN)/$(PREFIX).h 2>/dev/null)
PIL_DEFS    := -I$(GEN) -DPIL_PREFIX=$(PREFIX) -DPIL_PREFIX_UC=$(PREFIX_UC) $(if $(PIL_NU),-DPIL_NU=$(PIL_NU))

$(PIL_OUT):
	mkdir -p $@

$(PIL_TABLE): $(GEN)/vectors.csv $(GEN)/$(PREFIX).h $(PIL_DIR)pil.py | $(PIL_OUT)
	$(PYTHON) $(PIL_DIR)pil.py table $< $(GEN)/$(PREFIX).h $@ --rows $(PIL_ROWS) --prefix $(PREFIX)

# -nostartfiles: startup.c is the reset handler; rdimon.specs brings newlib with semihosting I/O.
$(PIL_OUT)/m4-%-$(PIL_ROWS).elf: $(PIL_SRC) $(PIL_DIR)startup.c $(PIL_DIR)pil.ld $(HEADERS)
	$(PIL_CC) $(PIL_CFLAGS) $(PIL_ARCH) -ffp-contract=$* $(PIL_DEFS) --specs=rdimon.specs -nostartfiles \
	    -T$(PIL_DIR)pil.ld $(PIL_DIR)startup.c $(PIL_SRC) -o $@

$(PIL_OUT)/m4-%-$(PIL_ROWS).txt: $(PIL_OUT)/m4-%-$(PIL_ROWS).elf
	timeout $(PIL_TIMEOUT) $(QEMU) -M mps2-an386 -nographic -monitor none -semihosting -kernel $< > $@.tmp
	mv $@.tmp $@

$(PIL_OUT)/host-$(PIL_ROWS): $(PIL_SRC) $(HEADERS)
	$(PIL_HOSTCC) $(PIL_CFLAGS) -ffp-contract=off $(PIL_DEFS) $(PIL_SRC) -o $@

$(PIL_OUT)/host-$(PIL_ROWS).txt: $(PIL_OUT)/host-$(PIL_ROWS)
	$< > $@.tmp
	mv $@.tmp $@

pil: $(PIL_OUT)/host-$(PIL_ROWS).txt $(PIL_OUT)/m4-off-$(PIL_ROWS).txt $(PIL_OUT)/m4-fast-$(PIL_ROWS).txt
	$(PYTHON) $(PIL_DIR)pil.py compare $(GEN)/vectors.csv --rows $(PIL_ROWS) $(if $(PIL_JSON),--json $(PIL_JSON)) \
	    host=$(PIL_OUT)/host-$(PIL_ROWS).txt m4-off=$(PIL_OUT)/m4-off-$(PIL_ROWS).txt \
	    m4-fast=$(PIL_OUT)/m4-fast-$(PIL_ROWS).txt

.PRECIOUS: $(PIL_OUT)/m4-%-$(PIL_ROWS).elf
.PHONY: pil
