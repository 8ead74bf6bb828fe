/* dct_sil.h: the C API of dct-sil, the TCU side of dct-bench's virtual-time step protocol.
 * Link with libdct_sil_c.a (cargo build -p dct-sil-c) and -lpthread -ldl -lm -lrt -lgcc_s.
 * docs/sil-client.md explains the protocol, the calls and the error codes.
 *
 * Per step:  dct_sil_wait_step -> dct_sil_recv until 0 -> dct_sil_send ... -> dct_sil_step_done.
 * Handles are plain numbers: a closed or unknown one gives DCT_SIL_E_HANDLE. Calls on one
 * handle must come from one thread at a time. Hand-written; the Rust side checks the layouts
 * of the two structs (crates/sil-c/src/tests.rs), the asserts below check them in C. */
#ifndef DCT_SIL_H
#define DCT_SIL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Return codes. */
#define DCT_SIL_STEP 0          /* dct_sil_wait_step: a step to compute */
#define DCT_SIL_FINAL 1         /* dct_sil_wait_step: the run has ended, answer nothing, exit 0 */
#define DCT_SIL_E_NULL (-1)     /* a pointer argument is NULL */
#define DCT_SIL_E_HANDLE (-2)   /* not an open handle */
#define DCT_SIL_E_BENCH_GONE (-3) /* no BENCH_TimeSync within the timeout, or the interface went away */
#define DCT_SIL_E_PROTOCOL (-4) /* corrupt (CRC, length) or out-of-sequence BENCH_TimeSync */
#define DCT_SIL_E_BUS (-5)      /* another bus error (send refused, socket error) */
#define DCT_SIL_E_USAGE (-6)    /* call out of order: send outside a step, wait before step_done, ... */
#define DCT_SIL_E_OPEN (-7)     /* the interface cannot be opened */
#define DCT_SIL_E_FRAME (-8)    /* a frame that cannot be sent or sealed */
#define DCT_SIL_E_PANIC (-9)    /* internal error (a bug in dct_sil: please report it) */

/* One CAN or CAN FD frame. */
typedef struct dct_sil_frame {
    uint32_t id;       /* 11-bit, or 29-bit when extended */
    uint8_t extended;  /* 0 or 1 */
    uint8_t fd;        /* 0: classic CAN, 1: CAN FD */
    uint8_t len;       /* payload bytes: 0..8, or a CAN FD length up to 64 */
    uint8_t data[64];
} dct_sil_frame;

/* One step of simulated time. */
typedef struct dct_sil_step {
    uint32_t step;     /* SilStep k (wraps at 65536) */
    uint64_t now_us;   /* simulated time of the step (its end), us */
    uint32_t n_frames; /* bench frames of this step, to read with dct_sil_recv */
} dct_sil_step;

_Static_assert(sizeof(dct_sil_frame) == 72, "dct_sil_frame layout");
_Static_assert(sizeof(dct_sil_step) == 24, "dct_sil_step layout");

/* Opens the TCU's end of iface: a SocketCAN interface ("vcan0", "can0") or "unix:NAME" (a
 * host-only datagram pair). bench_timeout_wall_ms: no BENCH_TimeSync for this long (wall
 * time) means the bench is gone; 0: the defaults (10 s, 60 s before the first step).
 * Returns a handle > 0, or DCT_SIL_E_NULL / DCT_SIL_E_OPEN (message: dct_sil_last_error(0,..)). */
int32_t dct_sil_open(const char *iface, uint32_t bench_timeout_wall_ms);

/* Waits for the next step (sends Ready until the first one). DCT_SIL_STEP or DCT_SIL_FINAL
 * with *step filled, or an error code. */
int32_t dct_sil_wait_step(int32_t h, dct_sil_step *step);

/* The next bench frame of the current step, in arrival order: 1 with *frame filled, 0 when
 * all have been read, or an error code. */
int32_t dct_sil_recv(int32_t h, dct_sil_frame *frame);

/* Sends one TCU frame for the current step (counted for TCU_StepDone). 0 or an error code. */
int32_t dct_sil_send(int32_t h, const dct_sil_frame *frame);

/* Ends the current step: TCU_StepDone(k, frames sent). 0 or an error code. */
int32_t dct_sil_step_done(int32_t h);

/* Writes the alive counter (0..15) and the E2E CRC of a message of dbc/dct_bench.dbc into
 * frame (id, extended and len must be the message's). 0 or DCT_SIL_E_NULL / DCT_SIL_E_FRAME. */
int32_t dct_sil_seal(dct_sil_frame *frame, uint8_t counter);

/* Copies the last error message of h (of the last call without a valid handle when h is
 * not open, e.g. 0) into buf, NUL-terminated and cut to len bytes; returns its full length. */
size_t dct_sil_last_error(int32_t h, char *buf, size_t len);

/* Closes h. 0 or DCT_SIL_E_HANDLE. */
int32_t dct_sil_close(int32_t h);

#ifdef __cplusplus
}
#endif

#endif /* DCT_SIL_H */
