/* PIL harness (host_sim.pil): steps the controller over arrays in emulator memory.
 *
 * Compiled by host_sim.pil.image.build_image with
 *   -DPIL_HEADER="hinf.h"  -DPIL_STATE_T=hinf_state_t  -DPIL_STEP=hinf_step (or hinf_step_q31)
 *   -DPIL_IO=float (or int32_t)  -DPIL_NX=HINF_NX  -DPIL_NE=HINF_NE  -DPIL_NU=HINF_NU
 */
#include PIL_HEADER

const uint32_t pil_info[4] = { PIL_NX, PIL_NE, PIL_NU, (uint32_t)sizeof(PIL_STATE_T) };
PIL_STATE_T pil_state;

int32_t pil_run(const PIL_IO *e, PIL_IO *u, int32_t *status, int32_t n);

int32_t pil_run(const PIL_IO *e, PIL_IO *u, int32_t *status, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; ++k) {
        status[k] = (int32_t)PIL_STEP(&pil_state, e + PIL_NE * k, u + PIL_NU * k);
    }
    return n;
}
