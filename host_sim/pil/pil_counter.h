/* Native block counter of the PIL timing runs (host_sim.pil.counter).
 *
 * Declarations shared by pil_counter.c and cffi's cdef (which drops the
 * preprocessor lines). */
#ifndef PIL_COUNTER_H
#define PIL_COUNTER_H
#include <stdint.h>
typedef struct {
    uint64_t base;
    uint32_t nslots;
    uint32_t *ord;
    uint32_t *pre;
    int32_t *first_adj;
    uint32_t *taken_end;
    uint8_t *start;
    uint16_t *func_of;
    uint64_t *func_insns;
    uint64_t *func_cycles;
    uint64_t insns, cycles, blocks, outside, approx;
    uint64_t prev_end;
    uint32_t prev_taken;
    uint32_t prev_func;
    void *reg_read;
    int32_t flags_reg;
    uint64_t step_entry;
    uint64_t *mark_insns;
    uint64_t *mark_cycles;
    uint32_t mark_cap;
    uint32_t nmarks;
} pil_acc_t;
typedef struct {
    pil_acc_t *acc;
    int32_t kind;
    int32_t cond;
    uint32_t add;
    int32_t rs_reg;
    int32_t mul_signed;
    int32_t nslots;
    int32_t slot_cond[4];
    uint32_t slot_add[4];
    uint32_t approx;
    uint32_t func;
} pil_dyn_t;
void pil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data);
void pil_dyn_hook(void *uc, uint64_t address, uint32_t size, void *user_data);
void pil_clear(pil_acc_t *a);
void pil_finish(pil_acc_t *a, uint64_t pc);
#endif
