/*
 * libFuzzer target for the generated shaped loop NAME_track (built by
 * tests/test_track.py with -fsanitize=fuzzer,address,undefined). Every 24
 * bytes of the input are one sample: the reference r[3] and the measured
 * velocity v[3]; a leading byte chooses which entries are replaced by special
 * values (NaN, infinities, subnormals, values near FLT_MAX, the envelope and
 * just beyond it). Any non-finite output, an output outside the limits or a
 * sanitizer report aborts.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include PYGEN_HEADER

static const float u_min[3] = { PYGEN_U_MIN };
static const float u_max[3] = { PYGEN_U_MAX };
static unsigned long long vectors;

static void report(void)
{
    printf("pygen-fuzz-track vectors %llu\n", vectors);
}

static float special(uint8_t k, float raw)
{
    switch (k % 14u) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 1.0e-45f;
    case 4: return 3.4028235e38f;
    case 5: return -3.4028235e38f;
    case 6: return 5.0f;          /* the default envelope */
    case 7: return -5.0000005f;   /* just beyond it */
    case 8: return 49.999f;
    case 9: return 0.0f;
    case 10: return -0.0f;
    case 11: return 1.0e6f;
    default: return raw;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    PYGEN_TRACK_STATE s;
    size_t off;
    unsigned pass;
    static int registered;
    if (!registered) {
        registered = 1;
        atexit(report);
    }
    PYGEN_TRACK_INIT(&s);
    for (pass = 0; pass < 4u; ++pass)
    for (off = 1; off + 24 <= size; off += 24) {
        float rv[6], u[3];
        int i;
        memcpy(rv, data + off, sizeof rv);
        for (i = 0; i < 6; ++i) {
            if ((data[0] ^ (pass * 0x25u)) & (1u << (i % 8))) {
                rv[i] = special((uint8_t)(data[off + (size_t)i * 4u] + pass), rv[i]);
            }
        }
        (void)PYGEN_TRACK(&s, rv, rv + 3, u);
        ++vectors;
        for (i = 0; i < 3; ++i) {
            if (!isfinite(u[i]) || u[i] < u_min[i] || u[i] > u_max[i]) {
                fprintf(stderr, "pygen-fuzz-track: output %d = %g outside [%g, %g]\n", i, (double)u[i], (double)u_min[i], (double)u_max[i]);
                abort();
            }
        }
    }
    return 0;
}
