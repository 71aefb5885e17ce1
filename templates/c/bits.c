/* Fixed C: copied into the generated NAME.c below the marker line, ctl_ and CTL_ replaced by
 * the controller's prefixes (pygen/codegen/fixed_c.py). Above the marker: only what this file
 * needs to compile on its own (tests/test_fixed_c.py). */
#include <stdint.h>
/* pygen: copied from the next line */
static uint32_t ctl_bits(float f)
{
    union {
        float f;
        uint32_t u;
    } c;
    c.f = f;
    return c.u;
}
