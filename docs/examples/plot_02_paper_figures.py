"""
The paper's design and its figures
==================================

The paper's design is its weights (eqs. 14-16) in its formulation of the mixed-sensitivity
problem, synthesised for the point mass: ``{"weights": {"preset": "paper"}, "synthesis":
{"formulation": "paper"}}``. The paper's velocity pulses (Figs. 6-9): 5 m/s for 15 s on z, x and y, starting 5 s apart,
flown by the generated float32 C on the nonlinear plant, with the float64 design flown on the same inputs
(dotted). Then the weights against the loop's sensitivities, as the paper's design figures
show them.
"""
import control as ct
import matplotlib.pyplot as plt
import numpy as np

import pygen

PAPER = {"weights": {"preset": "paper"}, "synthesis": {"formulation": "paper"}}
d = pygen.design(PAPER)
print(f"gamma {d.gamma:.4g}, peak |S| {d.loop.peak_S:.3f}, peak |T| {d.loop.peak_T:.3f}")
run = pygen.simulate(d, scenario="paper")
fig = run.plot()

# %%
# The figures behind the traces
# -----------------------------
m = run.metrics
for a in m.angles:
    print(f"{a.name}: peak {a.peak_deg:+.2f} deg at {a.peak_time:.2f} s, RMS {a.rms_deg:.2f} deg")
for p in m.pulses:
    settle = "-" if p.settling_time is None else f"{p.settling_time:.2f} s"
    print(f"pulse {p.axis} {p.amplitude:+g} m/s at {p.start:g} s: overshoot {p.overshoot:.3f} m/s, settling {settle}")
print(f"largest C-vs-float64 difference: {m.deviation.max_dv:.2e} m/s, {m.deviation.max_dangle_deg:.2e} deg")

# %%
# Weights and loop
# ----------------
# ``1 / |W_S|`` bounds the sensitivity and ``1 / |W_T|`` the complementary sensitivity of the
# x axis (the weights are diagonal, one entry per axis).
w = np.logspace(-3, 3, 400)
WS = ct.ss(d.weights.S.A, d.weights.S.B, d.weights.S.C, d.weights.S.D)
WT = ct.ss(d.weights.T.A, d.weights.T.B, d.weights.T.C, d.weights.T.D)
L = d.plant_statespace * d.controller_continuous
T = ct.feedback(L, np.eye(3))
t_xx = np.abs(T(1j * w)[0, 0])
s_xx = np.abs(1 - T(1j * w)[0, 0])

fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
ax.loglog(w, s_xx, label="$|S_{xx}|$")
ax.loglog(w, 1 / np.abs(WS(1j * w)[0, 0]), "k--", lw=1, label="$1/|W_S|$")
ax.loglog(w, t_xx, label="$|T_{xx}|$")
ax.loglog(w, 1 / np.abs(WT(1j * w)[0, 0]), "k:", lw=1, label="$1/|W_T|$")
ax.set_ylim(1e-3, 1e2)
ax.set_xlabel("frequency [rad/s]")
ax.legend()
ax.grid(True, which="both", alpha=0.3)
ax.set_title("x axis: loop shapes under the inverse weights")
