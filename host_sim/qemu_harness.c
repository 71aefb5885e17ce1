/* QEMU instruction-count harness (host_sim.qemu_count).
 *
 * Steps the controller over the inputs of the generated qemu_inputs.h (PIL_N rows of
 * PIL_NE float bit patterns, pil_e), calling pil_mark before every step, then prints
 * "S <status>" and "U <hex word>" lines.  Compiled by host_sim.qemu_count with
 *   -DPIL_HEADER="hinf.h" -DPIL_STATE_T=hinf_state_t -DPIL_INIT=hinf_init
 *   -DPIL_STEP=hinf_step -DPIL_NE=HINF_NE -DPIL_NU=HINF_NU
 * and -DPIL_HOSTED for the newlib/rdimon user-mode program (lpc2148 under qemu-arm);
 * without it, a bare-metal image with its own vector table and semihosting output
 * (cortex-m3/m4f on the mps2 machines of qemu-system-arm).
 */
#include <stdint.h>
#include PIL_HEADER
#include "qemu_inputs.h"

static uint32_t pil_u[PIL_N * PIL_NU];
static int32_t pil_status[PIL_N];
static PIL_STATE_T pil_state;

void __attribute__((noinline)) pil_mark(int32_t k);
void __attribute__((noinline)) pil_mark(int32_t k)
{
    __asm__ volatile("" : : "r"(k) : "memory");
}

static void pil_run_all(void)
{
    int32_t k, i;
    union { uint32_t w; float f; } c;
    float e[PIL_NE], u[PIL_NU];
    PIL_INIT(&pil_state);
    for (k = 0; k < PIL_N; ++k) {
        for (i = 0; i < PIL_NE; ++i) {
            c.w = pil_e[k * PIL_NE + i];
            e[i] = c.f;
        }
        pil_mark(k);
        pil_status[k] = (int32_t)PIL_STEP(&pil_state, e, u);
        for (i = 0; i < PIL_NU; ++i) {
            c.f = u[i];
            pil_u[k * PIL_NU + i] = c.w;
        }
    }
    pil_mark(-1);
}

static void pil_hex(char *out, uint32_t w)
{
    int i;
    for (i = 0; i < 8; ++i) {
        out[i] = "0123456789abcdef"[(w >> (28 - 4 * i)) & 0xFu];
    }
}

#if defined(PIL_HOSTED)

#include <stdio.h>
int main(void)
{
    int32_t k, i;
    char line[9];
    pil_run_all();
    line[8] = 0;
    for (k = 0; k < PIL_N; ++k) {
        printf("S %ld\n", (long)pil_status[k]);
        for (i = 0; i < PIL_NU; ++i) {
            pil_hex(line, pil_u[k * PIL_NU + i]);
            printf("U %s\n", line);
        }
    }
    return 0;
}

#else

static uint32_t pil_semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static void pil_puts(const char *s)
{
    pil_semihost(0x04u, s); /* SYS_WRITE0 */
}

int main(void);
int main(void)
{
    int32_t k, i;
    char line[12];
    static const uint32_t exit_block[2] = { 0x20026u, 0u }; /* ADP_Stopped_ApplicationExit */
    pil_run_all();
    for (k = 0; k < PIL_N; ++k) {
        line[0] = 'S'; line[1] = ' ';
        pil_hex(line + 2, (uint32_t)pil_status[k]);
        line[10] = '\n'; line[11] = 0;
        pil_puts(line);
        for (i = 0; i < PIL_NU; ++i) {
            line[0] = 'U';
            pil_hex(line + 2, pil_u[k * PIL_NU + i]);
            pil_puts(line);
        }
    }
    pil_semihost(0x18u, (const void *)exit_block[0]); /* SYS_EXIT */
    for (;;) {
    }
}

extern uint32_t _sbss, _ebss, _estack;
void pil_reset(void);
void pil_reset(void)
{
    uint32_t *p;
    for (p = &_sbss; p < &_ebss; ++p) {
        *p = 0u;
    }
#if defined(__ARM_FP)
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10, CP11 full access */
    __asm__ volatile("dsb\n\tisb" : : : "memory");
#endif
    (void)main();
}

/* Initial stack pointer and reset handler: a union, as ISO C has no function to
 * object pointer conversion. */
typedef union {
    void (*handler)(void);
    const void *address;
} pil_vector_t;

__attribute__((section(".vectors"), used)) static const pil_vector_t pil_vectors[2] = {
    { .address = &_estack }, { .handler = pil_reset },
};

#endif
