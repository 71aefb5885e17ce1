"""Processor-in-the-loop: the target controller objects in unicorn.

* bit identity (uint32 view, statuses too) against the host C build and the
  numpy float32 reference, on seeded random inputs and on the paper scenario's
  recorded controller inputs, for every target, and for the object the
  firmware build links;
* the native block counter against an independent per-instruction evaluation
  (ARM state) and against QEMU single-step traces (all targets);
* the timing tables against numbers typed from the ARM manuals;
* the modal realisation's unit couplings;
* the cycle targets of the default realisation against dense/loops, from measurements.
"""
from __future__ import annotations

import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

# unicorn, capstone, arm-none-eabi-gcc and QEMU are installed by scripts/setup:
# a missing one is a failed test, not a skipped one.
import capstone  # noqa: E402,F401
import unicorn  # noqa: E402,F401

from host_sim.pil import PilRunner, build_image, compile_controller, first_difference, paper_inputs  # noqa: E402
from host_sim.reference import Float32Reference  # noqa: E402
from host_sim.timing import TIMING_MODELS, mul_early_termination, time_instructions  # noqa: E402
from pygen.codegen.render import generate  # noqa: E402
from pygen.codegen.spec import spec_from_design  # noqa: E402
from pygen.analysis.bench import dc_gain_error, host_outputs, measure_code  # noqa: E402
from pygen.core.config import config_from_dict  # noqa: E402
from pygen.design.pipeline import run_design  # noqa: E402

TARGETS = ("lpc2148", "cortex-m3", "cortex-m4f")
NAME = "hinf"


def test_toolchain_present():
    assert shutil.which("arm-none-eabi-gcc"), "arm-none-eabi-gcc missing: run scripts/setup"


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


@pytest.fixture(scope="module")
def default(design, tmp_path_factory):
    """The default (modal/straight) code, its files on disk and a PIL image per target."""
    code = generate(spec_from_design(design))
    root = tmp_path_factory.mktemp("pil")
    for fname, text in code.files.items():
        (root / fname).write_text(text)
    images = {}
    for t in TARGETS:
        obj = compile_controller(t, root, NAME, root / t / "obj")
        images[t] = build_image(t, obj, root, NAME, root / t / "pil")
    return code, root, images


def _random_inputs(n: int, seed: int, max_error: float) -> np.ndarray:
    """Blocks of 50 steps, each of one kind: normal, small, tiny, subnormal, zero,
    large (up to the guard limit), beyond the guard, non-finite, mixed per element."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, 3), dtype=np.float32)
    sign = lambda shape: np.where(rng.random(shape) < 0.5, -1.0, 1.0)  # noqa: E731
    for k0 in range(0, n, 50):
        shape = (min(50, n - k0), 3)
        kind = rng.integers(0, 9)
        if kind == 0:
            v = rng.standard_normal(shape)
        elif kind == 1:
            v = 1e-3 * rng.standard_normal(shape)
        elif kind == 2:
            v = sign(shape) * 10.0 ** rng.uniform(-38, -20, shape)
        elif kind == 3:
            bits = rng.integers(1, 0x800000, shape, dtype=np.uint32) | (rng.integers(0, 2, shape, dtype=np.uint32) << 31)
            v = bits.view(np.float32)
        elif kind == 4:
            v = np.where(rng.random(shape) < 0.5, -0.0, 0.0)
        elif kind == 5:
            v = sign(shape) * max_error * rng.uniform(0.5, 1.0, shape)
        elif kind == 6:
            v = sign(shape) * 10.0 ** rng.uniform(np.log10(max_error), 38.5, shape)
        elif kind == 7:
            v = rng.choice(np.array([np.nan, np.inf, -np.inf, 1.0, -2.0], dtype=np.float32), shape)
        else:
            v = sign(shape) * 10.0 ** rng.uniform(-45, np.log10(max_error), shape)
        with np.errstate(over="ignore"):
            out[k0:k0 + shape[0]] = np.asarray(v).astype(np.float32)
    return out


@pytest.fixture(scope="module")
def random_run(default):
    code, _root, _images = default
    e = _random_inputs(10_000, seed=20240531, max_error=float(code.safety.max_error))
    u_host, st_host = host_outputs(code, e)
    ref = Float32Reference(code.realisation, code.program)
    pairs = [ref.step_status(row) for row in e]
    u_ref = np.array([p[0] for p in pairs], dtype=np.float32)
    st_ref = np.array([p[1] for p in pairs], dtype=np.int32)
    return e, u_host, st_host, u_ref, st_ref


def _first_status_difference(e, a, b) -> str | None:
    bad = np.flatnonzero(np.asarray(a) != np.asarray(b))
    return None if not len(bad) else f"status differs first at step {bad[0]}: e = {e[bad[0]]}, {a[bad[0]]} != {b[bad[0]]}"


def test_random_inputs_cover_every_kind(default, random_run):
    e, _u, st_host, _ur, _sr = random_run
    max_error = default[0].safety.max_error
    a = np.abs(e[np.isfinite(e)])
    assert np.any((a != 0) & (a < np.finfo(np.float32).tiny))  # subnormal
    assert np.any(a == 0) and np.any(~np.isfinite(e)) and np.any(a > 1e30)
    assert np.any((a > 0.5 * max_error) & (a <= max_error)) and np.any(a < 1e-30)
    assert len(set(st_host.tolist())) >= 3  # several status paths exercised


@pytest.mark.parametrize("target", TARGETS)
def test_random_steps_bit_identical(default, random_run, target):
    e, u_host, st_host, u_ref, st_ref = random_run
    u_pil, st_pil = PilRunner(default[2][target]).run(e)
    for u_other, label in ((u_host, "host C"), (u_ref, "float32 ref")):
        msg = first_difference(e, u_pil, u_other, (target, label))
        assert msg is None, msg
    for st_other in (st_host, st_ref):
        msg = _first_status_difference(e, st_pil, st_other)
        assert msg is None, msg


@pytest.fixture(scope="module")
def paper(design, default):
    rec = paper_inputs(design, default[0])
    ref = Float32Reference(default[0].realisation, default[0].program)
    u_ref = np.array([ref.step_status(row)[0] for row in rec.e], dtype=np.float32)
    return rec, u_ref


@pytest.mark.slow
@pytest.mark.parametrize("target", TARGETS)
def test_paper_scenario_bit_identical(default, paper, target):
    rec, u_ref = paper
    assert len(rec.e) == 6000
    u_pil, st_pil = PilRunner(default[2][target]).run(rec.e)
    for other, label in ((rec.u, "host C in the closed loop"), (u_ref, "float32 ref")):
        msg = first_difference(rec.e, u_pil, other, (target, label))
        assert msg is None, msg
    if rec.status is not None:
        assert _first_status_difference(rec.e, st_pil, rec.status) is None


@pytest.mark.slow
@pytest.mark.parametrize("target", TARGETS)
def test_firmware_controller_object(default, random_run, tmp_path, target):
    """PIL runs the object build_firmware links; it is the object compile_controller makes."""
    from host_sim.pil import read_elf
    from pygen.toolchain.firmware import build_firmware

    code, root, images = default
    fw = build_firmware(target, root, NAME, tmp_path / "fw", code.manifest.dt)
    image = build_image(target, fw.controller_object, root, NAME, tmp_path / "pil")
    e, u_host, st_host, _ur, _sr = random_run
    u_pil, st_pil = PilRunner(image).run(e[:2000])
    assert first_difference(e, u_pil, u_host[:2000], (target, "host C")) is None
    assert np.array_equal(st_pil, st_host[:2000])

    def code_bytes(obj):
        return {s.name: s.data for s in read_elf(obj).sections if s.flags & 0x2 and not s.name.startswith(".debug")}

    assert code_bytes(fw.controller_object) == code_bytes(images[target].controller_object)


def test_block_counter_matches_per_instruction_evaluation(default, paper):
    """ARM state (no IT blocks): a Python per-instruction hook applying the same table,
    with conditions from CPSR, multiplier cycles from Rs and taken branches from the next PC."""
    from unicorn import UC_HOOK_CODE
    from unicorn import arm_const as a

    from host_sim.pil.counter import _uc_reg_ids

    image = default[2]["lpc2148"]
    rec, _u = paper
    e = np.concatenate([rec.e[1995:2015], rec.e[3000:3010]])
    timed = PilRunner(image, timing=True).run_timed(e)

    table = {}
    for addr, data in image.code:
        for t in time_instructions(image.model, data, addr):
            table[t.address] = t
    regs = _uc_reg_ids()
    runner = PilRunner(image)
    state = {"n": 0, "c": 0, "prev": None}

    def cond_ok(cond, psr):
        n, z, c, v = (psr >> 31) & 1, (psr >> 30) & 1, (psr >> 29) & 1, (psr >> 28) & 1
        base = [z, c, n, v, c and not z, n == v, (not z) and n == v, True][cond >> 1]
        return bool(base) if cond == 14 or not cond & 1 else not base

    def settle(next_pc):
        p = state["prev"]
        if p is not None and p.writes_pc and next_pc != p.address + p.size:
            state["c"] += p.pass_seq - p.fail

    def hook(uc, address, size, _ud):
        settle(address)
        t = table[address]
        state["n"] += 1
        passed = cond_ok(t.cond, uc.reg_read(a.UC_ARM_REG_CPSR))
        if t.writes_pc:
            state["c"] += t.fail
        elif not passed:
            state["c"] += t.fail
        else:
            state["c"] += t.pass_seq
            if t.mul_rs is not None:
                state["c"] += mul_early_termination(uc.reg_read(regs[t.mul_rs]), t.mul_signed)
        state["prev"] = t

    runner.uc.hook_add(UC_HOOK_CODE, hook, begin=min(table), end=max(table))
    runner.uc.ctl_flush_tb()
    for k, row in enumerate(e):
        state.update(n=0, c=0, prev=None)
        runner.step(row)
        settle(-1)
        assert (state["n"], state["c"]) == (timed.instructions[k], timed.cycles[k]), f"step {k}"


@pytest.mark.slow
@pytest.mark.parametrize("target", TARGETS)
def test_instruction_counts_agree_with_qemu(default, paper, tmp_path, target):
    from host_sim.qemu_count import qemu_available, qemu_instruction_counts

    assert qemu_available(target), "QEMU missing: scripts/setup installs qemu-user and qemu-system-arm"
    code, root, images = default
    rec, _u = paper
    rng = np.random.default_rng(7)
    e = np.concatenate([rec.e[[0, 1500, 2000, 2001, 2500, 3000, 3500, 4500]],
                        rng.standard_normal((8, 3)).astype(np.float32),
                        np.array([[0, 0, 0], [np.nan, 0, 0], [1e-40, -1e-39, 0]], dtype=np.float32)])
    timed = PilRunner(images[target], timing=True).run_timed(e)
    q = qemu_instruction_counts(target, images[target].controller_object, root, NAME, e, tmp_path)
    assert np.array_equal(q.instructions, timed.instructions), (q.instructions, timed.instructions)
    assert first_difference(e, q.outputs, timed.outputs, ("qemu", "unicorn")) is None
    assert np.array_equal(q.status, timed.status)


_TINY_H = """#include <stdint.h>
#define TINY_NX 1
#define TINY_NE 1
#define TINY_NU 1
typedef struct { float x[TINY_NX]; } tiny_state_t;
void tiny_init(tiny_state_t *s);
void tiny_reset(tiny_state_t *s);
int tiny_step(tiny_state_t *s, const float e[TINY_NE], float u[TINY_NU]);
"""

# u[0] = (e[0] bits == 0) ? x[0] : 0, with the load inside an IT block, where unicorn
# runs no per-instruction hook. By DDI 0337: ldr 2, cmp 1, ite folded 0, ldreq 2 (1 if
# skipped), movne 1, str 2, movs 1, bx lr 1 + P = 3.
_TINY_S = """    .syntax unified
    .thumb
    .text
    .global tiny_init, tiny_reset, tiny_step
    .type tiny_init, %function
tiny_init:
tiny_reset:
    bx lr
    .size tiny_init, . - tiny_init
    .type tiny_step, %function
tiny_step:
    ldr r3, [r1]
    cmp r3, #0
    ite eq
    ldreq r3, [r0]
    movne r3, #0
    str r3, [r2]
    movs r0, #0
    bx lr
    .size tiny_step, . - tiny_step
"""


def test_it_block_costs_follow_the_flags(tmp_path):
    from pygen.toolchain.firmware import compile_object

    (tmp_path / "tiny.h").write_text(_TINY_H)
    (tmp_path / "tiny.S").write_text(_TINY_S)
    obj = compile_object("cortex-m3", tmp_path / "tiny.S", tmp_path / "obj")
    image = build_image("cortex-m3", obj, tmp_path, "tiny", tmp_path / "pil")
    times = PilRunner(image, timing=True).run_timed(np.array([[0.0], [1.0], [-0.0], [0.0]], dtype=np.float32))
    assert times.instructions.tolist() == [8, 8, 8, 8]
    assert times.cycles.tolist() == [12, 11, 11, 12]
    assert times.approx == 0


# ---------------------------------------------------------------- timing tables


def _assemble(target: str, source: str, tmp_path: Path) -> bytes:
    flags = {"lpc2148": ["-mcpu=arm7tdmi-s"], "cortex-m3": ["-mcpu=cortex-m3", "-mthumb"],
             "cortex-m4f": ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16"]}[target]
    s = tmp_path / "t.s"
    s.write_text((".syntax unified\n.thumb\n" if target != "lpc2148" else ".syntax unified\n.arm\n") + source + "\n")
    obj, raw = tmp_path / "t.o", tmp_path / "t.bin"
    subprocess.run(["arm-none-eabi-as", *flags, str(s), "-o", str(obj)], check=True)
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", "-j", ".text", str(obj), str(raw)], check=True)
    return raw.read_bytes()


def _costs(target, source, tmp_path):
    return [(t.pass_first, t.pass_seq, t.fail) for t in
            time_instructions(TIMING_MODELS[target], _assemble(target, source, tmp_path), 0)]


def test_arm7tdmi_table(tmp_path):
    # DDI 0210: LDR S+N+I, STR 2N, LDM nS+N+I (+S+N with PC), STM (n-1)S+2N, B 2S+N,
    # data processing S (+I register shift, +S+N to PC), MUL S+mI, UMULL S+(m+1)I
    src = """ldr r0, [r1]
str r0, [r1]
ldmia r0, {r1-r4}
stmdb sp!, {r4-r7, lr}
add r0, r1, r2, lsl r3
add r0, r1, r2, lsl #3
mov pc, lr
addeq r0, r0, #1
mul r0, r1, r2
umull r0, r1, r2, r3
ldmia sp!, {r4, pc}"""
    got = _costs("lpc2148", src, tmp_path)
    assert [c[1] for c in got] == [3, 2, 6, 6, 2, 1, 3, 1, 1, 2, 6]
    assert all(c[2] == 1 for c in got)  # any failed condition: 1S
    ts = time_instructions(TIMING_MODELS["lpc2148"], _assemble("lpc2148", src, tmp_path), 0)
    assert (ts[8].mul_rs, ts[8].mul_signed, ts[9].mul_rs, ts[9].mul_signed) == ("r2", True, "r3", False)
    assert [t.writes_pc for t in ts] == [False] * 6 + [True] + [False] * 3 + [True]
    assert [mul_early_termination(v, False) for v in (0xFF, 0x100, 0xFFFFFF, 0x08000000)] == [1, 2, 3, 4]
    assert [mul_early_termination(v, True) for v in (0xFFFFFF80, 0xFFFF8000, 0x7FFFFFFF)] == [1, 2, 4]


def test_cortex_m_tables(tmp_path):
    # DDI 0337/0439: LDR 2, a following LDR/STR pipelines to 1 unless its address uses the
    # loaded register; an address from the preceding ALU result stalls 1; PUSH 1+N;
    # POP with PC 1+N+P; UMULL 3-5 (M3, upper end) / 1 (M4); IT folds after a 16-bit instruction
    src = """ldr r0, [r1]
ldr r2, [r3]
ldr r2, [r2]
adds r1, #4
ldr r0, [r1]
push {r4-r7, lr}
umull r0, r1, r2, r3
movs r0, #1
it eq
moveq r0, #2
pop {r4, pc}"""
    m3 = _costs("cortex-m3", src, tmp_path)
    assert [c[1] for c in m3] == [2, 1, 2, 1, 3, 6, 5, 1, 0, 1, 5]
    assert m3[8][0] == 1  # an IT that starts a block is not folded
    m4 = _costs("cortex-m4f", src, tmp_path)
    assert m4[6][1] == 1
    fpu = _costs("cortex-m4f", """vadd.f32 s0, s1, s2
vmul.f32 s0, s1, s2
vldr s0, [r0]
vmla.f32 s0, s1, s2
vfma.f32 s0, s1, s2
vdiv.f32 s0, s1, s2
vpush {d8, d9}""", tmp_path)
    assert [c[1] for c in fpu] == [1, 1, 2, 3, 3, 14, 5]


# ---------------------------------------------------------------- realisation


def test_modal_unit_couplings_keep_the_transfer_function(design):
    code = generate(spec_from_design(design))
    r = code.realisation
    F, B = r.F, r.B
    n = len(F)
    j = modes = 0
    while j < n:
        if j + 1 < n and F[j, j + 1] != 0.0:  # complex pair: one column exactly [1, 0]
            assert any(B[j, k] == 1.0 and B[j + 1, k] == 0.0 for k in range(B.shape[1]))
            j += 2
        else:
            assert np.count_nonzero(np.abs(B[j]) == 1.0) == 1
            j += 1
        modes += 1
    K = code.manifest.controller
    A0, B0, C0, D0 = K.arrays()
    for z in (np.exp(1j * w * code.manifest.dt) for w in (1e-4, 0.1, 1.0, 10.0, 100.0)):
        g0 = D0 + C0 @ np.linalg.solve(z * np.eye(n) - A0, B0)
        g1 = r.D + r.C @ np.linalg.solve(z * np.eye(n) - r.A, r.B)
        assert np.linalg.norm(g1 - g0) <= 1e-9 * np.linalg.norm(g0)
    prog = code.program
    units = sum(1 for a in prog.states for t in a.terms if abs(getattr(r, t.table)[t.row, t.col]) == 1.0)
    assert units == modes


# ---------------------------------------------------------------- cycles: modal/straight against dense/loops


@pytest.fixture(scope="module")
def measured(design, default, paper, tmp_path_factory):
    rec, _u = paper
    work = tmp_path_factory.mktemp("bench")
    rows = {}
    for real, style in (("dense", "loops"), ("modal", "straight")):
        code = generate(spec_from_design(design, realisation=real, style=style))
        rows[real, style] = measure_code(code, rec.e, ("lpc2148", "cortex-m4f"), work / f"{real}-{style}")
    return rows


def _ratio(measured, target, stat):
    return (measured["modal", "straight"]["targets"][target]["cycles"][stat]
            / measured["dense", "loops"]["targets"][target]["cycles"][stat])


@pytest.mark.slow
def test_cortex_m4f_default_at_most_0_6_of_dense(measured):
    assert _ratio(measured, "cortex-m4f", "median") <= 0.6
    assert _ratio(measured, "cortex-m4f", "max") <= 0.6


@pytest.mark.slow
def test_lpc2148_default_worst_step_at_most_0_55_of_dense(measured):
    assert _ratio(measured, "lpc2148", "max") <= 0.55


@pytest.mark.slow
def test_lpc2148_default_typical_step_at_most_0_55_of_dense(measured):
    assert _ratio(measured, "lpc2148", "median") <= 0.55


@pytest.mark.slow
def test_lpc2148_default_within_6000_cycles(measured):
    """Every step of the paper scenario, not just the typical one."""
    assert measured["modal", "straight"]["targets"]["lpc2148"]["cycles"]["max"] <= 6000


def _bench_line(measured, real: str, style: str, target: str) -> str:
    """The line ``pygen bench`` prints for one realisation on one target (pygen.analysis.bench.table)."""
    row, base = measured[real, style], measured["dense", "loops"]["targets"][target]["cycles"]
    t = row["targets"][target]
    i, c = t["instructions"], t["cycles"]
    head = (f"{real + '/' + style:<15} {row['multiply_adds']:>4} {row['dc_gain_error']:>9.2e} "
            f"{row['rms_error']:>9.2e}") if target == "lpc2148" else " " * 40
    return (f"{head}  {target:<10} {i['min']:>5}/{i['median']:>6.0f}/{i['max']:>6} "
            f"{c['min']:>6}/{c['median']:>6.0f}/{c['max']:>6} {c['median'] / base['median']:>10.3f} "
            f"{c['max'] / base['max']:>10.3f} {t['flash']:>6} {t['ram']:>4} {t['stack']:>5}")


@pytest.mark.slow
def test_the_bench_table_docs_measured_quotes_is_what_pygen_bench_measures(measured):
    """docs/measured.md quotes ``pygen bench``'s 10 ms table: its dense/loops and modal/straight
    lines on lpc2148 and cortex-m4f, and the prose figures taken from them, are these measurements."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "measured.md").read_text()
    lines = doc.splitlines()
    for real, style in measured:
        for target in ("lpc2148", "cortex-m4f"):
            line = _bench_line(measured, real, style, target)
            assert line in lines, f"docs/measured.md does not quote pygen bench's line\n{line}"
    default = measured["modal", "straight"]["targets"]
    lpc, m4 = default["lpc2148"]["cycles"], default["cortex-m4f"]["cycles"]
    prose = " ".join(doc.split())
    assert f"LPC2148 {lpc['median']:.0f} ({lpc['max']})" in prose
    assert f"Cortex-M4F {m4['median']:.0f} ({m4['max']}), {_ratio(measured, 'cortex-m4f', 'median'):.3f}x" in prose
    assert f"{_ratio(measured, 'lpc2148', 'median'):.3f}x the dense table-loop baseline" in prose


def test_default_dc_gain_error_at_1ms():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = run_design(config_from_dict({"discretisation": {"dt": 0.001}}))
    default = generate(spec_from_design(d))
    dense = generate(spec_from_design(d, realisation="dense", style="loops"))
    assert dc_gain_error(default) < 1e-4
    assert dc_gain_error(dense) > 100 * dc_gain_error(default)  # the metric does see the shift form's loss
