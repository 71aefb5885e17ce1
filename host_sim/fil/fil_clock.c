/* Native block clock of the LPC2148 FIL run in unicorn (host_sim.fil.lpc2148):
 * time is the executed instruction count; the idle poll jumps to the next event. */
#include <stdint.h>
#include "fil_clock.h"
typedef int (*fil_reg_read_t)(void *uc, int regid, void *value);
typedef int (*fil_stop_t)(void *uc);

/* ARM state only (the LPC2148 image has no Thumb code): 4 bytes per instruction.
 * A stop requested here takes effect before the block runs, so a block is
 * counted only when it is about to run. */
void fil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    fil_clock_t *c = (fil_clock_t *)user_data;
    if (!c->irq_wait && address >= c->idle_lo && address < c->idle_hi && c->insns < c->deadline) {
        c->idle_skipped += c->deadline - c->insns;   /* idle poll: jump to the next event */
        c->insns = c->deadline;
    }
    if (c->insns >= c->deadline) {
        ((fil_stop_t)c->emu_stop)(uc);
        return;
    }
    if (c->irq_wait) {
        uint32_t cpsr = 0u;
        ((fil_reg_read_t)c->reg_read)(uc, c->cpsr_reg, &cpsr);
        if ((cpsr & 0x80u) == 0u) {
            ((fil_stop_t)c->emu_stop)(uc);
            return;
        }
    }
    c->insns += size / 4u;
}
