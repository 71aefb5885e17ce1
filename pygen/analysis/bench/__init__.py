"""``pygen bench``'s measurements: the realisation table, measured on the emulated targets.

For each sample time the paper design is run, the paper scenario is simulated
in closed loop with the default controller (nonlinear plant, host C build) and
its recorded controller inputs drive every realisation and code style:

* multiply-adds from the manifest;
* per target, the controller object compiled exactly as for the firmware and
  run in the emulator (:mod:`host_sim.pil`): exact instructions per step and
  estimated cycles (min / median / max over the scenario; timing tables of
  :mod:`host_sim.timing`), flash (text + rodata of the object), RAM (state
  struct + .data/.bss), stack of the step (``.su``) -- the outputs are checked
  bit for bit against the host C build on the way;
* float32 error against the float64 design: DC-gain error of the
  float32-rounded coefficients (relative spectral norm of the gain difference)
  and output RMS error on the recorded inputs (host C vs the float64 design
  with the same safety logic, relative to the RMS of the float64 output minus
  the hover trim).

Ratios are against the ``dense``/``loops`` baseline measured in the same run.
Modules: :mod:`~.common` (errors and host outputs every row shares),
:mod:`~.measure` (the float32 rows and the whole table), :mod:`~.q31` (the q31
rows), :mod:`~.table` (the printed table).
"""
from __future__ import annotations

from pygen.analysis.bench.common import BenchError, dc_gain_error, host_outputs, rms_error
from pygen.analysis.bench.measure import (
    BASELINE, CONFIGS, DEFAULT_DTS, MAX_QEMU_STEPS, MAX_STEPS, measure, measure_code, qemu_cross_check,
)
from pygen.analysis.bench.q31 import Q31_ROWS, closed_loop_accuracy, dc_gain_error_q31, measure_q31
from pygen.analysis.bench.table import format_table

__all__ = [
    "BASELINE",
    "CONFIGS",
    "DEFAULT_DTS",
    "MAX_QEMU_STEPS",
    "MAX_STEPS",
    "BenchError",
    "dc_gain_error",
    "rms_error",
    "host_outputs",
    "measure_code",
    "qemu_cross_check",
    "measure",
    "format_table",
    "dc_gain_error_q31",
    "measure_q31",
    "closed_loop_accuracy",
    "Q31_ROWS",
]
