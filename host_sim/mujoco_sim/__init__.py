"""The paper's flight through MuJoCo: a rigid-body quadrotor with rotors, its attitude controller and the payload.

:mod:`host_sim.mujoco_sim.model` writes the MJCF model from ``[plant]``,
``[vehicle]`` and ``[limits]`` and derives the attitude controller's gains;
:mod:`host_sim.mujoco_sim.flight` closes the loop through the generated C
(``docs/mujoco.md``).
"""
