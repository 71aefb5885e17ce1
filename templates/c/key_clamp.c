/* Fixed C: copied into the generated NAME.c below the marker line, ctl_ and CTL_ replaced by
 * the controller's prefixes (pygen/codegen/fixed_c.py). Above the marker: only what this file
 * needs to compile on its own (tests/test_fixed_c.py); NAME.c defines these before it. */
#include "bits.c"
#define CTL_NU 3
static const float ctl_u_min[CTL_NU] = { -1.0f, -1.0f, -1.0f };
static const float ctl_u_max[CTL_NU] = { 1.0f, 1.0f, 1.0f };
static const int32_t ctl_u_min_key[CTL_NU] = { -1065353216, -1065353216, -1065353216 };
static const int32_t ctl_u_max_key[CTL_NU] = { 1065353216, 1065353216, 1065353216 };
/* pygen: copied from the next line */
/* An integer with the same order as f (-0 and +0 equal; NaN beyond the infinities). */
static int32_t ctl_key(float f)
{
    uint32_t b = ctl_bits(f);
    uint32_t magnitude = b & 0x7fffffffu;
    int32_t key = (int32_t)magnitude;
    return ((b & 0x80000000u) != 0u) ? -key : key;
}

/* out[i] = v[i] clamped to [u_min[i], u_max[i]] (a NaN goes to a limit too); 1 when any was clamped. */
static int ctl_clamp(const float v[CTL_NU], float out[CTL_NU])
{
    int clamped = 0;
    int i;
    for (i = 0; i < CTL_NU; ++i) {
        int32_t key = ctl_key(v[i]);
        if (key > ctl_u_max_key[i]) {
            out[i] = ctl_u_max[i];
            clamped = 1;
        } else if (key < ctl_u_min_key[i]) {
            out[i] = ctl_u_min[i];
            clamped = 1;
        } else {
            out[i] = v[i];
        }
    }
    return clamped;
}
