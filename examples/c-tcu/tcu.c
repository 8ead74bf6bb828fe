/* A tiny TCU in C on dct-bench's virtual time (docs/sil-client.md).
 *   ./tcu IFACE [BENCH_TIMEOUT_MS]
 * Each step: read the bench's frames (BENCH_ClutchFb gives the clutch forces), send
 * TCU_ClutchCmd every 2 ms of simulated time (its DBC period): clutch 1 held at 1000 N,
 * clutch 2 open, sealed with its alive counter and CRC; then TCU_StepDone.
 * Exit: 0 on the bench's final step, 3 when the bench is gone, 4 on a protocol error,
 * 1 otherwise. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dct_sil.h"

#define TCU_CLUTCH_CMD 0x100u
#define BENCH_CLUTCH_FB 0x101u
#define CLUTCH_CMD_PERIOD_US 2000u
#define FORCE_N_PER_BIT 0.25

static void put_u16(uint8_t *p, unsigned v) {
    p[0] = (uint8_t)(v & 0xFF);
    p[1] = (uint8_t)(v >> 8);
}

static double get_force_n(const uint8_t *p) { return (p[0] | p[1] << 8) * FORCE_N_PER_BIT; }

static int fail(int32_t h, int32_t code) {
    char msg[512];
    dct_sil_last_error(h, msg, sizeof msg);
    fprintf(stderr, "c-tcu: %s (code %d)\n", msg, (int)code);
    if (h > 0) dct_sil_close(h);
    if (code == DCT_SIL_E_BENCH_GONE) return 3;
    if (code == DCT_SIL_E_PROTOCOL) return 4;
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s IFACE [BENCH_TIMEOUT_MS]\n", argv[0]);
        return 2;
    }
    uint32_t timeout_ms = argc > 2 ? (uint32_t)strtoul(argv[2], NULL, 10) : 0;
    int32_t h = dct_sil_open(argv[1], timeout_ms);
    if (h < 0) return fail(0, h);

    uint8_t counter = 0;
    unsigned long steps = 0, frames_in = 0, commands = 0;
    double clutch1_fb_n = 0.0;
    for (;;) {
        dct_sil_step step;
        int32_t rc = dct_sil_wait_step(h, &step);
        if (rc == DCT_SIL_FINAL) break;
        if (rc != DCT_SIL_STEP) return fail(h, rc);
        steps++;
        dct_sil_frame f;
        while ((rc = dct_sil_recv(h, &f)) == 1) {
            frames_in++;
            if (f.id == BENCH_CLUTCH_FB && f.len == 8) clutch1_fb_n = get_force_n(&f.data[2]);
        }
        if (rc < 0) return fail(h, rc);
        if (step.now_us % CLUTCH_CMD_PERIOD_US == 0) {
            dct_sil_frame cmd;
            memset(&cmd, 0, sizeof cmd);
            cmd.id = TCU_CLUTCH_CMD;
            cmd.len = 8;
            put_u16(&cmd.data[2], (unsigned)(1000.0 / FORCE_N_PER_BIT)); /* clutch 1 */
            put_u16(&cmd.data[4], 0);                                    /* clutch 2 */
            if ((rc = dct_sil_seal(&cmd, counter)) != 0) return fail(0, rc);
            counter = (uint8_t)((counter + 1) & 0x0F);
            if ((rc = dct_sil_send(h, &cmd)) != 0) return fail(h, rc);
            commands++;
        }
        if ((rc = dct_sil_step_done(h)) != 0) return fail(h, rc);
    }
    printf("c-tcu: %lu steps, %lu bench frames, %lu clutch commands, last clutch 1 force %.1f N\n",
           steps, frames_in, commands, clutch1_fb_n);
    dct_sil_close(h);
    return 0;
}
