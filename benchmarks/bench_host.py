"""Host benchmarks of the generated controller and the closed-loop simulator.

Run as ``python benchmarks/bench_host.py`` (prints; not a test). Every figure is
paired with a baseline measured in the same process:

1. ns per ``hinf_step`` measured inside C (``benchmarks/step_timer.c``, built with
   the same strict flags as the host module), per realisation; baseline: the
   numpy float32 reference step and the float64 design step called from Python.
2. cffi call overhead: per-call time of ``lib.hinf_step`` from Python minus the
   in-C time, and per-step time of the C batch runner.
3. Simulation throughput (controller periods per second) of the paper scenario
   at Ts = 1 ms: the C loop with the C controller, the same loop calling a
   Python float64 controller back, and two baselines on the same closed loop
   (shorter horizons, extrapolated as periods/s): a numpy RK4 with
   ``pygen.core.model.state_derivative`` and ``scipy.integrate.solve_ivp`` (RK45)
   restarted every period.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from host_sim.cffi_build import build_host_module  # noqa: E402
from host_sim.plant_fast import nonlinear_plant  # noqa: E402
from host_sim.reference import Float32Reference  # noqa: E402
from host_sim.scenarios import get_scenario, scenario_signals  # noqa: E402
from host_sim.controllers import CController, Float64Controller  # noqa: E402
from host_sim.simulate import simulate  # noqa: E402
from pygen.codegen.render import generate  # noqa: E402
from pygen.codegen.spec import spec_from_design  # noqa: E402
from pygen.core.config import config_from_dict  # noqa: E402
from pygen.design.pipeline import run_design  # noqa: E402
from pygen.core.model import state_derivative  # noqa: E402
from pygen.toolchain.compile import compile_host_object  # noqa: E402
from pygen.toolchain.compiler import host_compiler, run_tool  # noqa: E402
from pygen.toolchain.targets import HOST_CFLAGS  # noqa: E402

HARNESS = Path(__file__).with_name("step_timer.c")


def _code_of(design):
    return generate(spec_from_design(design))


def _best(fn, repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls of ``fn`` (s)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def c_ns_per_step(gen, steps: int, repeats: int) -> dict[str, float]:
    """Build ``step_timer.c`` with the controller through the one host compile; run it."""
    with tempfile.TemporaryDirectory(prefix="pygen-bench-") as tmp:
        tmp_path = Path(tmp)
        for name, text in gen.files.items():
            (tmp_path / name).write_text(text)
        defines = ["-DPG_NAME=hinf", '-DPG_HEADER="hinf.h"']
        objects = [tmp_path / "step_timer.o", tmp_path / "hinf.o"]
        compile_host_object(HARNESS, objects[0], include_dirs=[tmp_path], extra_flags=defines)
        compile_host_object(tmp_path / "hinf.c", objects[1])
        exe = tmp_path / "step_timer"
        run_tool([host_compiler(), *map(str, objects), "-o", str(exe)], tmp_path, "host: linking step_timer")
        out = subprocess.run([str(exe), str(steps), str(repeats)], check=True, capture_output=True, text=True)
    return {k: float(v) for k, v in (item.split("=") for item in out.stdout.split())}


def python_step_times(gen, design, n: int, repeats: int) -> dict[str, float]:
    """Seconds per step called from Python: cffi single call, cffi batch, numpy f32, float64."""
    dims = gen.manifest.dims
    host = build_host_module(gen.files, "hinf", dims.nx, dims.ne, dims.nu)
    ffi, lib = host.ffi, host.lib
    rng = np.random.default_rng(0)
    e = rng.uniform(-5, 5, size=(n, 3)).astype(np.float32)
    state = host.new_state()
    e_buf = ffi.new("float[3]")
    u_buf = ffi.new("float[3]")
    e_list = [tuple(float(v) for v in row) for row in e]

    def single():
        lib.hinf_init(state)
        step = lib.hinf_step
        for row in e_list:
            e_buf[0:3] = row  # noqa: B023 - deliberately the same buffer
            step(state, e_buf, u_buf)

    def bare_calls():  # the call alone, inputs already in the buffer
        lib.hinf_init(state)
        step = lib.hinf_step
        for _ in range(n):
            step(state, e_buf, u_buf)

    u = np.empty((n, 3), np.float32)
    status = np.empty(n, np.intc)
    ep, up, sp = ffi.from_buffer("float[]", e), ffi.from_buffer("float[]", u), ffi.from_buffer("int[]", status)

    def batch():
        lib.hinf_init(state)
        lib.hinf_run_batch(state, ep, up, sp, n)

    ref = Float32Reference(gen.realisation, gen.program)
    f64 = Float64Controller.from_code(_code_of(design))
    n_py = max(1, n // 10)

    def numpy_f32():
        ref.reset()
        for row in e[:n_py]:
            ref.step(row)

    e64 = e.astype(np.float64)

    def float64():
        f64.reset()
        for row in e64[:n_py]:
            f64.step(row)

    return {
        "cffi_call": _best(single, repeats) / n,
        "cffi_bare_call": _best(bare_calls, repeats) / n,
        "cffi_batch": _best(batch, repeats) / n,
        "numpy_f32": _best(numpy_f32, repeats) / n_py,
        "python_f64": _best(float64, repeats) / n_py,
    }


def _numpy_rk4_loop(design, signals, n: int) -> None:
    """Baseline: the same sampled loop in numpy (5x5 solve per RK4 stage), 1 sub-step."""
    p = design.config.plant
    ctrl = Float64Controller.from_code(_code_of(design))
    h = signals.dt
    s = np.zeros(10)
    for k in range(n):
        u = ctrl.step(signals.reference[k] - s[5:8])
        fe = signals.f_env[k]
        k1 = state_derivative(s, u, p, fe)
        k2 = state_derivative(s + 0.5 * h * k1, u, p, fe)
        k3 = state_derivative(s + 0.5 * h * k2, u, p, fe)
        k4 = state_derivative(s + h * k3, u, p, fe)
        s = s + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def _solve_ivp_loop(design, signals, n: int) -> None:
    """Baseline: scipy solve_ivp (RK45) over each period with the force held."""
    from scipy.integrate import solve_ivp

    p = design.config.plant
    ctrl = Float64Controller.from_code(_code_of(design))
    s = np.zeros(10)
    for k in range(n):
        u = ctrl.step(signals.reference[k] - s[5:8])
        fe = signals.f_env[k]
        sol = solve_ivp(lambda t, x: state_derivative(x, u, p, fe), (0.0, signals.dt), s,  # noqa: B023
                        method="RK45", rtol=1e-9, atol=1e-12)
        s = sol.y[:, -1]


def simulation_throughput(design, gen, repeats: int, baseline_periods: int) -> dict[str, float]:
    """Controller periods per second for the paper scenario (nonlinear plant)."""
    sc = get_scenario("paper")
    plant = nonlinear_plant(design.config.plant)
    ctrl = CController.from_code(gen)
    simulate(ctrl, plant, sc)  # build + load once
    signals = scenario_signals(sc, design.discrete.dt)
    n = signals.n

    def c_loop():
        ctrl.reset()
        simulate(ctrl, plant, sc, signals=signals)

    f64 = Float64Controller.from_code(_code_of(design))

    def callback_loop():
        f64.reset()
        simulate(f64, plant, sc, signals=signals)

    # baselines on a window that contains the first pulse edge (15 s)
    start = int(round(15.0 / signals.dt)) - baseline_periods // 2
    window = type(signals)(
        dt=signals.dt, time=signals.time[start:], reference=signals.reference[start:],
        f_env=signals.f_env[start:], noise=signals.noise[start:],
    )
    return {
        "periods": n,
        "c_loop": n / _best(c_loop, repeats),
        "callback_f64": n / _best(callback_loop, 1),
        "numpy_rk4": baseline_periods / _best(lambda: _numpy_rk4_loop(design, window, baseline_periods), 1),
        "solve_ivp": max(1, baseline_periods // 10)
        / _best(lambda: _solve_ivp_loop(design, window, max(1, baseline_periods // 10)), 1),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="C harness steps per repeat")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--py-steps", type=int, default=100_000, help="steps for the Python-side timings")
    ap.add_argument("--baseline-periods", type=int, default=2000)
    args = ap.parse_args(argv)

    design = run_design(config_from_dict({"discretisation": {"dt": 0.001}}))
    codes = {kind: generate(spec_from_design(design, realisation=kind)) for kind in ("modal", "delta", "dense")}
    print(f"pygen host benchmarks (python {sys.version.split()[0]}, {os.cpu_count()} CPUs, Ts = 1 ms design)")
    print(f"  flags: {' '.join(HOST_CFLAGS)}")

    print("\n1. controller step inside C (step_timer.c, clock_gettime, min of repeats)")
    c_times = {}
    for kind, gen in codes.items():
        r = c_ns_per_step(gen, args.steps, args.repeats)
        c_times[kind] = r["ns_per_step_min"]
        print(f"  {kind:<6} {gen.manifest.multiply_adds:4d} MACs  {r['ns_per_step_min']:7.2f} ns/step "
              f"(median {r['ns_per_step_median']:.2f}; harness loop alone {r['loop_ns_per_step_min']:.2f})")

    print("\n2. calls from Python (default realisation 'modal')")
    py = python_step_times(codes["modal"], design, args.py_steps, max(3, args.repeats // 2))
    c_ns = c_times["modal"]
    overhead = py["cffi_bare_call"] * 1e9 - c_ns
    print(f"  cffi lib.hinf_step, buffers reused      {py['cffi_bare_call'] * 1e9:8.1f} ns/call  "
          f"-> cffi overhead {overhead:.1f} ns/call ({py['cffi_bare_call'] * 1e9 / c_ns:.1f}x the step)")
    print(f"  cffi call + copying e into the buffer   {py['cffi_call'] * 1e9:8.1f} ns/call")
    print(f"  hinf_run_batch (C loop over an array)   {py['cffi_batch'] * 1e9:8.1f} ns/step")
    print(f"  baseline numpy float32 reference step   {py['numpy_f32'] * 1e9:8.0f} ns/step  "
          f"= {py['numpy_f32'] * 1e9 / c_ns:,.0f}x the C step")
    print(f"  baseline Python float64 design step     {py['python_f64'] * 1e9:8.0f} ns/step  "
          f"= {py['python_f64'] * 1e9 / c_ns:,.0f}x the C step")

    print("\n3. closed-loop simulation, paper scenario, nonlinear plant, Ts = 1 ms, RK4 1 sub-step")
    th = simulation_throughput(design, codes["modal"], args.repeats, args.baseline_periods)
    sixty = th["periods"] / th["c_loop"]
    print(f"  C loop + C controller        {th['c_loop']:12,.0f} periods/s  (60 s run in {sixty:.3f} s)")
    print(f"  C loop + Python float64 ctrl {th['callback_f64']:12,.0f} periods/s  "
          f"({th['c_loop'] / th['callback_f64']:.0f}x slower than all-C)")
    print(f"  baseline numpy RK4 loop      {th['numpy_rk4']:12,.0f} periods/s  "
          f"-> C loop is {th['c_loop'] / th['numpy_rk4']:,.0f}x faster")
    print(f"  baseline solve_ivp per period{th['solve_ivp']:12,.0f} periods/s  "
          f"-> C loop is {th['c_loop'] / th['solve_ivp']:,.0f}x faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
