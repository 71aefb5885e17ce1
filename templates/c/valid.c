/* Fixed C: copied into the generated NAME.c below the marker line, ctl_ and CTL_ replaced by
 * the controller's prefixes (pygen/codegen/fixed_c.py). Above the marker: only what this file
 * needs to compile on its own (tests/test_fixed_c.py). */
#include "bits.c"
/* pygen: copied from the next line */
/* 1 when every |v[i]| is at most the float whose bit pattern is bound_bits (NaN never is). */
static int ctl_valid(const float *v, int n, uint32_t bound_bits)
{
    int i;
    for (i = 0; i < n; ++i) {
        if ((ctl_bits(v[i]) & 0x7fffffffu) > bound_bits) {
            return 0;
        }
    }
    return 1;
}
