/* Fixed C: copied into the generated NAME.c below the marker line, ctl_ and CTL_ replaced by
 * the controller's prefixes (pygen/codegen/fixed_c.py). Above the marker: only what this file
 * needs to compile on its own (tests/test_fixed_c.py). */
#include "q31_words.c"
/* pygen: copied from the next line */
/* round(|f| 2^frac) (half away from zero) with the sign of f, on the bits b of f.
 * The caller guarantees |f| 2^frac < 2^31. */
static inline int32_t ctl_q_from_bits(uint32_t b, uint32_t frac)
{
    uint32_t mag = b & 0x7fffffffu;
    uint32_t ex = mag >> 23;       /* biased exponent */
    uint32_t unit = 150u - frac;   /* the exponent at which q is the 24-bit mantissa m */
    uint32_t m = (mag & 0x7fffffu) | 0x800000u;
    uint32_t q;
    if (ex >= unit) {
        q = m << (ex - unit);
    } else if ((unit - ex) < 25u) {
        uint32_t k = (unit - ex) - 1u; /* round(m / 2^(k + 1)), half up */
        q = ((m >> k) + 1u) >> 1;
    } else {
        q = 0u;
    }
    return (b & 0x80000000u) != 0u ? -(int32_t)q : (int32_t)q;
}

/* q / 2^frac rounded to the nearest float (ties to even), built from its bits. */
static float ctl_f32_from_q(int32_t q, uint32_t frac)
{
    uint32_t sign = 0u;
    uint32_t m;
    uint32_t rest;
    uint32_t e = 31u;
    if (q == 0) {
        return 0.0f;
    }
    if (q < 0) {
        sign = 0x80000000u;
        m = 0u - (uint32_t)q;
    } else {
        m = (uint32_t)q;
    }
    if ((m & 0xffff0000u) == 0u) { m <<= 16; e -= 16u; }
    if ((m & 0xff000000u) == 0u) { m <<= 8; e -= 8u; }
    if ((m & 0xf0000000u) == 0u) { m <<= 4; e -= 4u; }
    if ((m & 0xc0000000u) == 0u) { m <<= 2; e -= 2u; }
    if ((m & 0x80000000u) == 0u) { m <<= 1; e -= 1u; }
    rest = m & 0xffu;
    m >>= 8;
    if (rest > 0x80u || (rest == 0x80u && (m & 1u) != 0u)) {
        m += 1u; /* a carry out of the mantissa moves into the exponent */
    }
    return ctl_float(sign | ((((e + 126u) - frac) << 23) + m));
}
