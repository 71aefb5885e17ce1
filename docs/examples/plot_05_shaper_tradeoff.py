"""
The reference shaper and the swing-vs-rise trade
================================================

``[reference] enabled = true`` adds a reference shaper (a FIR prefilter and feed-forward per
axis, from a linear program) generated as ``hinf_track``. The ``fast`` preset holds the nominal
rise time and lets the swing over the payload ranges be what it is; ``robust`` bounds that swing
and takes the rise it needs. No shaper has both (``pygen report`` section 7 bounds why); this
example flies the paper's pulses with each, on the point-mass ``mission`` design the presets'
budgets were set for (on the default loop, synthesised through the inner loop, the ``fast``
budgets are infeasible: the design says so in one line naming ``reference.max_swing_deg``).
"""
import matplotlib.pyplot as plt

import pygen

flights = {}
for preset in ("fast", "robust"):
    d = pygen.design({"weights": {"preset": "mission"}, "reference": {"enabled": True, "preset": preset}})
    flights[preset] = pygen.simulate(d, scenario="paper", shaped=True)
plain = pygen.simulate(pygen.design({"weights": {"preset": "mission"}}), scenario="paper")

for preset, run in flights.items():
    for p in run.shaped:
        print(f"{preset:>6} {p.axis}: peak swing {p.peak_swing_deg:5.2f} deg, rise {p.rise_s:.2f} s, "
              f"overshoot {p.overshoot:.3f} m/s")
print(f"unshaped: peak swing {max(abs(a.peak_deg) for a in plain.metrics.angles):.2f} deg")

# %%
# Swing and rise of each pulse
# ----------------------------
fig, (ax_t, ax_s) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
for preset, run in flights.items():
    a = run.arrays()
    ax_t.plot(a["t"], a["theta_L"], label=f"{preset} shaper")
    ax_s.scatter([p.rise_s for p in run.shaped], [p.peak_swing_deg for p in run.shaped], s=40, label=preset)
a = plain.arrays()
ax_t.plot(a["t"], a["theta_L"], color="grey", lw=1, label="no shaper")
ax_t.set_xlim(18, 40)  # the x pulse: 5 m/s from 20 s to 35 s
ax_t.set_xlabel("time [s]")
ax_t.set_ylabel(r"$\theta_L$ [deg]")
ax_t.legend()
ax_s.set_xlabel("10-90 % rise [s]")
ax_s.set_ylabel("peak swing [deg]")
ax_s.set_title("each x/y pulse of the paper scenario")
ax_s.legend()
ax_s.grid(True, alpha=0.3)
