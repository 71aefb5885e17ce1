"""
A custom controller from a python-control StateSpace
====================================================

Any discrete controller can be emitted: here a PI velocity controller per axis designed with
python-control, discretised at 100 Hz, compared in closed loop with the H-infinity design on
the same linear plant, and turned into C.
"""
import control as ct
import matplotlib.pyplot as plt
import numpy as np

import pygen

d = pygen.design()
G = d.plant_statespace  # force deviation [N] -> velocity [m/s], 7 states

# a PI per axis: F = kp e + ki int(e), the same gains on x, y and z
kp, ki = 4.0, 1.5
pi = ct.tf([kp, ki], [1, 0])
K_pi = ct.c2d(ct.append(ct.tf2ss(pi), ct.tf2ss(pi), ct.tf2ss(pi)), d.controller.dt, method="tustin")
print(K_pi)

# %%
# Both loops on a 1 m/s step of the x reference
# ---------------------------------------------
Gd = ct.c2d(G, d.controller.dt, method="zoh")
t = np.arange(0, 15, d.controller.dt)
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
for K, label in ((d.controller, "H-infinity (pygen.design)"), (K_pi, f"PI kp={kp:g} ki={ki:g}")):
    loop = ct.feedback(Gd * K, np.eye(3))
    resp = ct.forced_response(loop[0, 0], t, np.ones_like(t))
    ax.plot(resp.time, resp.outputs, label=label)
ax.set_xlabel("time [s]")
ax.set_ylabel("$V_x$ [m/s]")
ax.set_title("linear loop, unit step of the x velocity reference")
ax.grid(True, alpha=0.3)
ax.legend()

# %%
# The C of the PI controller
# --------------------------
# With output limits around the hover trim (the weight of vehicle and payload on z). The
# integrators put poles on the unit circle: pygen refuses a marginal A unless it is asked for
# (``allow_unstable``), and then the C's state bound and reset keep the states finite.
trim = d.plant.trim_force
code = pygen.generate(K_pi, name="pi3", trim=trim, u_min=trim - 20.0, u_max=trim + 20.0, allow_unstable=True)
print(f"{code.manifest.dims.nx} states, {code.manifest.multiply_adds} multiply-adds per step")
print(code.files["pi3.c"][:1200])
