"""
Flying through the quadrotor inner loop
=======================================

The paper's plant takes the force at once. A quadrotor has an attitude loop of its own, motors
with a lag and a delayed velocity sensor: ``vehicle="quadrotor"`` flies through them (the
config's ``[vehicle]``). ``docs/quadrotor.toml`` is a design synthesised through that inner loop.
"""
from pathlib import Path

import matplotlib.pyplot as plt

import pygen

config = Path("..") / "quadrotor.toml"  # docs/quadrotor.toml (the gallery runs in docs/examples)
d = pygen.design(config)
for loop in d.margins:
    print(f"{loop.label}: stable {loop.stable}, worst disk phase margin "
          f"{loop.worst_disk_phase_margin_deg:.1f} deg, worst extra delay {loop.worst_delay_margin * 1e3:.0f} ms")

run = pygen.simulate(d, scenario="paper", vehicle="quadrotor")
fig = run.plot()

# %%
# The default design through the same vehicle
# -------------------------------------------
# The default is designed for the point mass; through this vehicle its sampled loop is checked
# (``pygen build`` refuses to build a ``quadrotor`` whose loop is unstable).
default = pygen.design()
through = default.margins[1]
print(f"default through the vehicle: stable {through.stable}, largest |z| {through.spectral_radius:.4f}")

fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
a = run.arrays()
ax.plot(a["t"], a["vx"], label="$V_x$ quadrotor design, through the inner loop")
ax.plot(a["t"], a["rx"], "k--", lw=1, label="$V_{xr}$")
if through.stable:
    b = pygen.simulate(default, scenario="paper", vehicle="quadrotor").arrays()
    ax.plot(b["t"], b["vx"], label="$V_x$ default design, through the inner loop")
ax.set_xlim(15, 45)  # the x pulse: 5 m/s from 20 s to 35 s
ax.set_xlabel("time [s]")
ax.set_ylabel("velocity [m/s]")
ax.legend()
