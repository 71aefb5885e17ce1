"""
Design and inspect the default controller
=========================================

``pygen.design()`` runs the pipeline of the paper on the default configuration: the Kane
model of the multirotor and its payload, the hover linearisation to 7 states, the W_S / W_C /
W_T mixed-sensitivity synthesis per axis (through the ``[vehicle]`` inner loop when
``synthesis.inner_loop`` is set, as it is by default), the reduction and the discretisation at
100 Hz. The result holds every stage; the
controllers come out as python-control ``StateSpace`` objects.
"""
import control as ct
import matplotlib.pyplot as plt
import numpy as np

import pygen

d = pygen.design()
print(pygen.summary(d))

# %%
# The controller that becomes C, and the continuous one before sampling
# ---------------------------------------------------------------------
K = d.controller
print(f"discrete: {K.nstates} states, {K.ninputs} inputs (velocity errors), "
      f"{K.noutputs} outputs (forces), dt = {K.dt} s")
print(f"gamma = {d.gamma:.4f}, peak |S| = {d.loop.peak_S:.3f}, peak |T| = {d.loop.peak_T:.3f}")

# %%
# The loop in frequency: sensitivity and complementary sensitivity
# ----------------------------------------------------------------
# The loop with the reduced continuous controller and the true plant, its largest singular
# value over frequency (python-control evaluates the MIMO systems).
G, Kc = d.plant_statespace, d.controller_continuous
L = G * Kc
S = ct.feedback(ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), np.eye(3)), L)
T = ct.feedback(L, np.eye(3))
w = np.logspace(-3, 3, 400)


def sigma_max(sys):
    resp = sys(1j * w)  # (outputs, inputs, frequencies)
    return np.array([np.linalg.svd(resp[:, :, k], compute_uv=False)[0] for k in range(len(w))])


fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
ax.loglog(w, sigma_max(S), label=r"$\bar\sigma(S)$")
ax.loglog(w, sigma_max(T), label=r"$\bar\sigma(T)$")
ax.axhline(d.loop.peak_S, color="tab:blue", ls=":", lw=1)
ax.set_xlabel("frequency [rad/s]")
ax.set_ylabel("gain")
ax.set_title("default design: sensitivity and complementary sensitivity")
ax.grid(True, which="both", alpha=0.3)
ax.legend()

# %%
# Margins of the sampled loop
# ---------------------------
# ``d.margins`` holds the sampled loop without and with the ``[vehicle]`` inner loop (the
# attitude loop, motor lag and measurement delay of a quadrotor).
for loop in d.margins:
    print(f"{loop.label}: stable {loop.stable}, largest |z| {loop.spectral_radius:.4f}")
    for a in loop.axes:
        print(f"   {a.axis}: disk phase margin {a.disk_phase_margin_deg:5.1f} deg, "
              f"extra delay tolerated {a.critical_delay * 1e3:7.1f} ms")
