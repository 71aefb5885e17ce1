/* Fixed C: copied into the generated NAME.c below the marker line, ctl_ and CTL_ replaced by
 * the controller's prefixes (pygen/codegen/fixed_c.py). Above the marker: only what this file
 * needs to compile on its own (tests/test_fixed_c.py). */
#include <stdint.h>
/* pygen: copied from the next line */
static float ctl_float(uint32_t b)
{
    union {
        float f;
        uint32_t u;
    } c;
    c.u = b;
    return c.f;
}

/* The int32_t / int64_t whose two's-complement bit pattern is b: an explicit conversion,
 * modulo 2^N as GCC and Clang define it (no instruction). The written-out form without the
 * implementation-defined conversion (b or -(int)~b - 1) cost GCC 7 cycles per step and
 * 380 bytes of NAME_set_output. */
static inline int32_t ctl_s32(uint32_t b)
{
    return (int32_t)b;
}

static inline int64_t ctl_s64(uint64_t b)
{
    return (int64_t)b;
}

/* The 32-bit view floor(x / 2^32) of a state: its high word (no instruction on ARM). */
static inline int32_t ctl_view(int64_t x)
{
    return ctl_s32((uint32_t)((uint64_t)x >> 32));
}

/* floor(a / 2^k) for 0 < k < 64, the arithmetic right shift: a + 2^63 as unsigned bits is
 * a nonnegative number, whose logical shift is floor(a / 2^k) + 2^(63 - k). */
static inline int64_t ctl_asr64(int64_t a, uint32_t k)
{
    uint64_t biased = (uint64_t)a + 0x8000000000000000u;
    return ctl_s64((biased >> k) - (0x8000000000000000u >> k));
}
