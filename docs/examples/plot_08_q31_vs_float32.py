"""
Q31 fixed point against float32
===============================

The LPC2148 (ARM7TDMI-S) and the Cortex-M3 have no FPU. ``arithmetic="q31"`` generates the step
in Q31 fixed point with per-state scaling and an overflow proof; here both arithmetics fly the
paper's pulses against the same float64 design.
"""
import matplotlib.pyplot as plt
import numpy as np

import pygen

d = pygen.design()
runs = {a: pygen.simulate(d, scenario="paper", arithmetic=a) for a in ("float32", "q31")}
for a, run in runs.items():
    dev = run.metrics.deviation
    print(f"{a:>7}: largest difference from float64 {dev.max_dv:.2e} m/s, {dev.max_dangle_deg:.2e} deg")

q31 = pygen.generate(d, arithmetic="q31")
print(f"q31 C: {len(q31.files['hinf.c'].splitlines())} lines, {q31.manifest.multiply_adds} multiply-adds per step")

# %%
# Force difference from the float64 design
# ----------------------------------------
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
for a, run in runs.items():
    diff = np.abs(run.result.force - run.reference.force).max(axis=1)
    ax.semilogy(run.result.time, np.maximum(diff, 1e-12), lw=0.8, label=a)
ax.set_xlabel("time [s]")
ax.set_ylabel("max |F - F_float64| [N]")
ax.set_title("generated C against the float64 design, paper pulses")
ax.legend()
