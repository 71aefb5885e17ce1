/* Native block counter of the PIL timing runs (host_sim.pil.counter): unicorn calls
 * pil_block_hook for every translated block and pil_dyn_hook at the instructions
 * whose cost depends on flags or operands, so no Python runs per block. */
#include <stdint.h>
#include "pil_counter.h"
typedef int (*pil_reg_read_t)(void *uc, int regid, void *value);

/* ARM condition field (0..14) against NZCV in bits 31..28 of the PSR. */
static int pil_cond(int32_t cond, uint32_t psr)
{
    int n = (int)((psr >> 31) & 1u), z = (int)((psr >> 30) & 1u);
    int c = (int)((psr >> 29) & 1u), v = (int)((psr >> 28) & 1u);
    int r;
    switch (cond >> 1) {
    case 0: r = z; break;
    case 1: r = c; break;
    case 2: r = n; break;
    case 3: r = v; break;
    case 4: r = c && !z; break;
    case 5: r = n == v; break;
    case 6: r = !z && n == v; break;
    default: return 1;
    }
    return (cond & 1) ? !r : r;
}

/* ARM7TDMI multiplier early termination: m = 1..4 from the multiplier operand. */
static uint32_t pil_mul_m(uint32_t rs, int32_t is_signed)
{
    uint32_t m, shift;
    for (m = 1, shift = 8; m <= 3; ++m, shift += 8) {
        uint32_t top = rs >> shift;
        if (top == 0u || (is_signed && top == (0xFFFFFFFFu >> shift))) {
            return m;
        }
    }
    return 4u;
}

static void pil_add(pil_acc_t *a, uint32_t func, uint64_t insns, uint64_t cycles)
{
    a->insns += insns;
    a->cycles += cycles;
    if (a->func_cycles) {
        a->func_insns[func] += insns;
        a->func_cycles[func] += cycles;
    }
}

void pil_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    pil_acc_t *a = (pil_acc_t *)user_data;
    uint64_t s, e;
    (void)uc;
    if (a->prev_end != 0u && address != a->prev_end) {
        pil_add(a, a->prev_func, 0u, a->prev_taken);   /* the previous block's exit was taken */
    }
    if (address == a->step_entry && a->nmarks < a->mark_cap) {
        a->mark_insns[a->nmarks] = a->insns;   /* totals before step number nmarks */
        a->mark_cycles[a->nmarks] = a->cycles;
        a->nmarks++;
    }
    if (address < a->base || (size & 1u) != 0u) {
        a->outside++;
        a->prev_end = 0u;
        return;
    }
    s = (address - a->base) >> 1;
    e = s + (size >> 1);
    if (e > a->nslots || !a->start[s]) {
        a->outside++;
        a->prev_end = 0u;
        return;
    }
    pil_add(a, a->func_of[s], a->ord[e] - a->ord[s],
            (uint64_t)((int64_t)(a->pre[e] - a->pre[s]) + a->first_adj[s]));
    a->blocks++;
    a->prev_end = address + size;
    a->prev_taken = a->taken_end[e];
    a->prev_func = a->func_of[s];
}

void pil_dyn_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    pil_dyn_t *d = (pil_dyn_t *)user_data;
    pil_acc_t *a = d->acc;
    pil_reg_read_t rd = (pil_reg_read_t)a->reg_read;
    uint32_t psr = 0u, rs = 0u;
    uint64_t extra = 0u;
    int32_t i;
    (void)address; (void)size;
    rd(uc, a->flags_reg, &psr);
    if (d->kind == 0) {                       /* conditional and/or multiply */
        if (pil_cond(d->cond, psr)) {
            extra = d->add;
            if (d->rs_reg >= 0) {
                rd(uc, d->rs_reg, &rs);
                extra += pil_mul_m(rs, d->mul_signed);
            }
        }
    } else {                                  /* IT instruction: its slots' conditions */
        for (i = 0; i < d->nslots; ++i) {
            if (pil_cond(d->slot_cond[i], psr)) {
                extra += d->slot_add[i];
            }
        }
        a->approx += d->approx;
    }
    pil_add(a, d->func, 0u, extra);
}

void pil_clear(pil_acc_t *a)
{
    a->insns = a->cycles = a->blocks = a->outside = a->approx = 0u;
    a->prev_end = 0u;
    a->prev_taken = 0u;
    a->nmarks = 0u;
}

void pil_finish(pil_acc_t *a, uint64_t pc)
{
    if (a->prev_end != 0u && pc != a->prev_end) {
        pil_add(a, a->prev_func, 0u, a->prev_taken);
    }
    a->prev_end = 0u;
}
