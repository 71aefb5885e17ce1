"""
Flying through the quadrotor inner loop
=======================================

The paper's plant takes the force at once. A quadrotor has an attitude loop of its own, motors
with a lag and a delayed velocity sensor: ``vehicle="quadrotor"`` flies through them (the
config's ``[vehicle]``). The default design is synthesised through that inner loop
(``synthesis.inner_loop``); the paper's design is synthesised for the point mass. Both fly the
paper's pulses through the same vehicle here.
"""
import matplotlib.pyplot as plt

import pygen

designs = {
    "default (through the inner loop)": pygen.design(),
    "paper (point mass)": pygen.design({"weights": {"preset": "paper"}, "synthesis": {"formulation": "paper"}}),
}
for name, d in designs.items():
    through = d.margins[1]
    print(f"{name}: {through.label}: stable {through.stable}, largest |z| {through.spectral_radius:.4f}, "
          f"worst disk phase margin {through.worst_disk_phase_margin_deg:.1f} deg")

runs = {name: pygen.simulate(d, scenario="paper", vehicle="quadrotor") for name, d in designs.items()}
fig = runs["default (through the inner loop)"].plot()

# %%
# Both designs on the x pulse
# ---------------------------
# ``pygen build`` refuses to build a ``quadrotor`` whose sampled loop through its inner loop is
# unstable; a stable loop can still be lightly damped.
fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, layout="constrained")
for name, run in runs.items():
    a = run.arrays()
    ax_v.plot(a["t"], a["vx"], label=f"$V_x$ {name}")
    ax_a.plot(a["t"], a["theta_L"], label=rf"$\theta_L$ {name}")
ax_v.plot(a["t"], a["rx"], "k--", lw=1, label="$V_{xr}$")
ax_v.set_xlim(15, 45)  # the x pulse: 5 m/s from 20 s to 35 s
ax_v.set_ylabel("velocity [m/s]")
ax_a.set_ylabel("load angle [deg]")
ax_a.set_xlabel("time [s]")
ax_v.legend(fontsize=8)
ax_a.legend(fontsize=8)
