/* Native block clock of the LPC2148 FIL run in unicorn (host_sim.fil.lpc2148).
 *
 * Declarations shared by fil_clock.c and cffi's cdef (which drops the
 * preprocessor lines). */
#ifndef FIL_CLOCK_H
#define FIL_CLOCK_H
#include <stdint.h>
typedef struct {
    uint64_t insns;
    uint64_t deadline;
    uint64_t idle_lo, idle_hi;
    uint64_t idle_skipped;
    uint32_t irq_wait;
    int32_t cpsr_reg;
    void *reg_read;
    void *emu_stop;
} fil_clock_t;
void fil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data);
#endif
