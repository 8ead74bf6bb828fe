# A C TCU on dct-sil's C API: plain cc, the static library and the header.
#   make                        builds libdct_sil_c.a with cargo, then ./tcu
#   make LIB=/path/libdct_sil_c.a   uses a library built elsewhere (no cargo)
ROOT ?= ../..
LIB ?= $(ROOT)/target/debug/libdct_sil_c.a
CFLAGS ?= -O2 -std=c11 -Wall -Wextra -Werror
# What a Rust static library needs from the C library (cargo rustc -- --print native-static-libs).
LDLIBS ?= -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc

tcu: tcu.c $(ROOT)/include/dct_sil.h $(LIB)
	$(CC) $(CFLAGS) -I$(ROOT)/include -o $@ tcu.c $(LIB) $(LDLIBS)

$(ROOT)/target/debug/libdct_sil_c.a:
	cd $(ROOT) && cargo build -p dct-sil-c

clean:
	rm -f tcu

.PHONY: clean
