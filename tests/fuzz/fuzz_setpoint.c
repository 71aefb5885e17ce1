/*
 * libFuzzer target for NAME_force_to_setpoint (built by tests/test_setpoint.py with
 * -fsanitize=fuzzer,address,undefined). Every 16 bytes of the input are one force f[3]
 * and one yaw (raw: an int16 / 8 rad); a leading byte chooses which of them are replaced by special values
 * (NaN, infinities, subnormals, FLT_MAX, the thrust and yaw limits), four passes each.
 * Any non-finite output, a thrust outside [PYGEN_THRUST_MIN, PYGEN_THRUST_MAX], a tilt
 * (cos roll cos pitch below PYGEN_COS_TILT) beyond the limit, an invalid input that does
 * not give the level hover set-point, or a sanitizer report aborts.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include PYGEN_HEADER

static unsigned long long calls;
static unsigned long long invalid;

static void report(void)
{
    printf("pygen-fuzz-setpoint calls %llu invalid %llu\n", calls, invalid);
}

static float special(uint8_t k, float raw)
{
    switch (k % 16u) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 1.0e-45f;
    case 4: return -1.17e-38f;
    case 5: return 3.4028235e38f;
    case 6: return -3.4028235e38f;
    case 7: return PYGEN_THRUST_MAX;
    case 8: return -PYGEN_THRUST_MAX;
    case 9: return 0.0f;
    case 10: return -0.0f;
    case 11: return -PYGEN_THRUST_MIN;
    case 12: return 4096.0f;          /* the largest accepted yaw */
    case 13: return -4096.0005f;      /* just beyond it */
    case 14: return 1.0e20f;
    default: return raw;
    }
}

static void check(int ok, const char *what, const float f[3], float yaw)
{
    if (!ok) {
        fprintf(stderr, "pygen-fuzz-setpoint: %s for f = (%g, %g, %g), yaw %g\n", what,
                (double)f[0], (double)f[1], (double)f[2], (double)yaw);
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static int registered;
    size_t off;
    unsigned pass;
    if (!registered) {
        registered = 1;
        atexit(report);
    }
    for (pass = 0; pass < 4u; ++pass)
    for (off = 1; off + 16 <= size; off += 16) {
        float in[4];
        float thrust, roll, pitch;
        int i, status;
        int16_t raw_yaw;
        memcpy(in, data + off, sizeof in);
        /* a raw yaw in [-4096, 4096) rad: most bit patterns as floats are beyond the limit */
        memcpy(&raw_yaw, data + off + 12, sizeof raw_yaw);
        in[3] = (float)raw_yaw / 8.0f;
        for (i = 0; i < 4; ++i) {
            if ((data[0] ^ (pass * 0x35u)) & (1u << i)) {
                in[i] = special((uint8_t)(data[off + (size_t)i * 4u] + pass), in[i]);
            }
        }
        status = (int)PYGEN_FORCE_TO_SETPOINT(in, in[3], &thrust, &roll, &pitch);
        ++calls;
        check(isfinite(thrust) && isfinite(roll) && isfinite(pitch), "non-finite output", in, in[3]);
        check(thrust >= PYGEN_THRUST_MIN && thrust <= PYGEN_THRUST_MAX, "thrust out of range", in, in[3]);
        check(cos((double)roll) * cos((double)pitch) >= PYGEN_COS_TILT, "tilt beyond the limit", in, in[3]);
        if (status == (int)PYGEN_INVALID_INPUT) {
            ++invalid;
            check(thrust == PYGEN_THRUST_HOVER && roll == 0.0f && pitch == 0.0f, "invalid input not level hover", in, in[3]);
        } else {
            check(isfinite(in[0]) && isfinite(in[1]) && isfinite(in[2]) && fabsf(in[3]) <= 4096.0f,
                  "invalid input accepted", in, in[3]);
        }
    }
    return 0;
}
