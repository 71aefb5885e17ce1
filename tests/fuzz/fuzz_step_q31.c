/*
 * libFuzzer target for the integer entry NAME_step_q31 of a q31 build (built by
 * tests/test_q31.py with -fsanitize=fuzzer,address,undefined). Every 12 bytes of the
 * input are one e_q[3]; a leading byte chooses per axis whether the raw int32 is used
 * (mostly rejected by the guard) or folded into the accepted range [-MAX_ERROR_Q,
 * MAX_ERROR_Q], or replaced by an extreme (the limits, one past them, INT32_MIN/MAX).
 * An output outside [PYGEN_U_MIN_Q, PYGEN_U_MAX_Q] aborts, so does a state reset
 * (accepted inputs alone never reach the state bound), so does any sanitizer report.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include PYGEN_HEADER

static const int32_t u_min_q[3] = { PYGEN_U_MIN_Q };
static const int32_t u_max_q[3] = { PYGEN_U_MAX_Q };
static unsigned long long vectors;
static unsigned long long accepted;

static void report(void)
{
    printf("pygen-fuzz-q31 vectors %llu accepted %llu\n", vectors, accepted);
}

static int32_t shape(uint8_t mode, int32_t raw)
{
    const int64_t m = PYGEN_MAX_ERROR_Q;
    switch (mode % 8u) {
    case 0: return raw;
    case 1: return (int32_t)m;
    case 2: return (int32_t)-m;
    case 3: return (int32_t)(m + 1);
    case 4: return raw < 0 ? INT32_MIN : INT32_MAX;
    default: return (int32_t)(((int64_t)raw % (2 * m + 1) + (2 * m + 1)) % (2 * m + 1) - m);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    PYGEN_STATE s;
    size_t off;
    unsigned pass;
    static int registered;
    if (!registered) {
        registered = 1;
        atexit(report);
    }
    if (size < 1) {
        return 0;
    }
    PYGEN_INIT(&s);
    for (pass = 0; pass < 4u; ++pass)
    for (off = 1; off + 12 <= size; off += 12) {
        int32_t e[3], u[3];
        int i, st;
        memcpy(e, data + off, sizeof e);
        for (i = 0; i < 3; ++i) {
            e[i] = shape((uint8_t)((data[0] >> i) + pass * 3u + data[off + (size_t)i * 4u]), e[i]);
        }
        st = PYGEN_STEP_Q31(&s, e, u);
        ++vectors;
        if (st != PYGEN_INVALID_INPUT && st != PYGEN_FAULT) {
            ++accepted;
        }
        if (st == PYGEN_STATE_RESET) {
            fprintf(stderr, "pygen-fuzz-q31: state reset on accepted inputs\n");
            abort();
        }
        for (i = 0; i < 3; ++i) {
            if (u[i] < u_min_q[i] || u[i] > u_max_q[i]) {
                fprintf(stderr, "pygen-fuzz-q31: u_q[%d] = %ld outside [%ld, %ld]\n", i, (long)u[i], (long)u_min_q[i], (long)u_max_q[i]);
                abort();
            }
        }
    }
    return 0;
}
