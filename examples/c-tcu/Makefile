# A C TCU on dct-sil's C API: plain cc, the static library and the header.
#   make                                 cargo builds libdct_sil_c.a, then cc builds ./tcu
#   make tcu LIB=/path/libdct_sil_c.a    a library built elsewhere, no cargo
ROOT ?= ../..
LIB ?= $(ROOT)/target/debug/libdct_sil_c.a
OUT ?= tcu
CFLAGS ?= -O2 -std=c11 -Wall -Wextra -Werror
# What a Rust static library needs from the C library (cargo rustc -- --print native-static-libs).
LDLIBS ?= -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc

all: lib tcu

# The test profile (optimised, target/debug): the one the workspace's tests build, so the
# library's dependencies are not compiled a second time.
lib:
	cd $(ROOT) && cargo build --profile test -p dct-sil-c

tcu: tcu.c $(ROOT)/include/dct_sil.h $(LIB)
	$(CC) $(CFLAGS) -I$(ROOT)/include -o $(OUT) tcu.c $(LIB) $(LDLIBS)

clean:
	rm -f $(OUT)

.PHONY: all lib tcu clean
