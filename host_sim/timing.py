"""Per-instruction cycle tables for the PIL targets, applied to capstone-decoded code.

No free emulator is cycle-accurate, so cycle figures are *estimates*: each
instruction of the linked PIL image is classified with capstone and given the
cycle counts its core's technical reference manual lists, on these assumptions:

``lpc2148`` -- ARM7TDMI-S, ARM state (ARM DDI 0210 / DDI 0234 "instruction cycle
    timings", S/N/I cycles). Zero wait states: S = N = I = 1 cycle. On the
    LPC2148 that needs the MAM fully enabled; a MAM miss after a branch costs
    more, so real figures can be somewhat higher.
``cortex-m3`` -- Cortex-M3 (ARM DDI 0337 table 3-1 and its load/store pairing
    notes), zero wait states, pipeline refill P = 2 (the TRM gives 1 to 3).
``cortex-m4f`` -- Cortex-M4F (ARM DDI 0439 table 3-1 and the FPU table:
    VADD/VSUB/VMUL 1, VLDR/VSTR 2, VMLA/VFMA 3, VDIV/VSQRT 14), same
    assumptions as the M3.

Data-dependent costs are taken from the run where the emulator can supply
them: condition pass/fail of conditional instructions (ARM state, and IT blocks
from the flags at the IT instruction), taken/not-taken control transfers (from
the block trace) and the ARM7 multiplier early termination (from the value of
Rs). Where a table gives a range that the trace cannot resolve (Cortex-M3 long
multiply 3-5, divide 2-12) the upper end is used.

:func:`time_instructions` returns plain :class:`InsnTiming` records; the PIL
runner (:mod:`host_sim.pil`) turns them into the tables its block counter uses.
"""
from __future__ import annotations

from dataclasses import dataclass

import capstone
from capstone import arm_const as _arm

from pygen.core.errors import BuildError

__all__ = [
    "TIMING_MODELS",
    "TimingError",
    "TimingModel",
    "InsnTiming",
    "COND_ALWAYS",
    "time_instructions",
    "mul_early_termination",
]

COND_ALWAYS = 14  # architectural condition field AL


class TimingError(BuildError):
    """An executed instruction has no entry in the core's timing table."""


@dataclass(frozen=True)
class TimingModel:
    """Which table to use for one target, and the words to report with it."""

    target: str
    core: str
    thumb: bool
    source: str
    assumptions: str
    pipeline_refill: int = 0  # P of the Cortex-M tables


TIMING_MODELS: dict[str, TimingModel] = {
    "lpc2148": TimingModel(
        "lpc2148", "ARM7TDMI-S", False,
        "ARM DDI 0210/0234 instruction cycle timings (S/N/I)",
        "zero wait states (S = N = I = 1 cycle; LPC2148 MAM fully enabled)",
    ),
    "cortex-m3": TimingModel(
        "cortex-m3", "Cortex-M3", True,
        "ARM DDI 0337 table 3-1 + load/store pairing notes",
        "zero wait states, pipeline refill P = 2 (TRM: 1-3), long multiply 5, divide 12",
        pipeline_refill=2,
    ),
    "cortex-m4f": TimingModel(
        "cortex-m4f", "Cortex-M4F", True,
        "ARM DDI 0439 table 3-1 + FPU instruction table",
        "zero wait states, pipeline refill P = 2 (TRM: 1-3), divide 12, VLDR 2, VMLA/VFMA 3, VDIV 14",
        pipeline_refill=2,
    ),
}


@dataclass(frozen=True)
class InsnTiming:
    """Cycle costs of one decoded instruction.

    ``pass_first`` applies when the instruction starts an emulator block (no
    predecessor to pair or fold with), ``pass_seq`` when it follows the
    previous instruction in address order. A condition-failed instruction costs
    ``fail``. For instructions that may write the PC, ``pass_*`` is the taken
    cost and ``fail`` the not-taken one. ``mul_rs`` names the register whose
    value sets the ARM7 multiplier's early-termination count ``m`` (added on
    top of ``pass_*``).
    """

    address: int
    size: int
    text: str
    cond: int
    in_it: bool
    is_it: bool
    writes_pc: bool
    sets_flags: bool
    pass_first: int
    pass_seq: int
    fail: int
    mul_rs: str | None = None
    mul_signed: bool = False


def mul_early_termination(rs: int, signed: bool) -> int:
    """ARM7TDMI multiplier cycles ``m`` for a multiplier operand (DDI 0210 6.x).

    The same early termination ``pil_counter.c`` applies at run time (``pil_mul_m``).

    Parameters
    ----------
    rs : int
        The multiplier operand (taken as 32 bits).
    signed : bool
        Whether the multiply is signed (then all-ones top bytes also terminate early).

    Returns
    -------
    int
        1 to 4.

    Examples
    --------
    >>> mul_early_termination(0xFF, signed=False), mul_early_termination(-1, signed=True)
    (1, 1)
    """
    rs &= 0xFFFFFFFF
    for m, shift in ((1, 8), (2, 16), (3, 24)):
        top = rs >> shift
        if top == 0 or (signed and top == (0xFFFFFFFF >> shift)):
            return m
    return 4


_NAMES = {getattr(_arm, n): n[len("ARM_INS_"):] for n in dir(_arm) if n.startswith("ARM_INS_")}
_REG_SHIFTS = {
    _arm.ARM_SFT_ASR_REG, _arm.ARM_SFT_LSL_REG, _arm.ARM_SFT_LSR_REG,
    _arm.ARM_SFT_ROR_REG, _arm.ARM_SFT_RRX_REG,
}
_ALU = {
    "ADC", "ADD", "ADDW", "ADR", "AND", "ASR", "BFC", "BFI", "BIC", "CLZ", "CMN", "CMP",
    "EOR", "LSL", "LSR", "MOV", "MOVS", "MOVT", "MOVW", "MVN", "NEG", "ORN", "ORR",
    "RBIT", "REV", "REV16", "REVSH", "ROR", "RRX", "RSB", "RSC", "SBC", "SBFX", "SSAT",
    "SUB", "SUBW", "SXTB", "SXTH", "TEQ", "TST", "UBFX", "USAT", "UXTB", "UXTH", "HINT",
    "NOP", "SXTAB", "SXTAH", "UXTAB", "UXTAH",
}
_LOADS = {"LDR", "LDRB", "LDRH", "LDRSB", "LDRSH", "LDREX", "LDRT", "LDRBT", "LDRHT"}
_STORES = {"STR", "STRB", "STRH", "STREX", "STRT", "STRBT", "STRHT"}
_LDM = {"LDM", "LDMIB", "LDMDA", "LDMDB", "POP"}
_STM = {"STM", "STMIB", "STMDA", "STMDB", "PUSH"}
_MUL_ARM7 = {  # name: (cycles without the m I cycles, signed rule, Rs operand index)
    "MUL": (1, True, 2), "MLA": (2, True, 2), "SMULL": (2, True, 3),
    "UMULL": (2, False, 3), "SMLAL": (3, True, 3), "UMLAL": (3, False, 3),
}
_MUL_M3 = {"MUL": 1, "MLA": 2, "MLS": 2, "SMULL": 5, "UMULL": 5, "SMLAL": 7, "UMLAL": 7,
           "SDIV": 12, "UDIV": 12}
_MUL_M4 = {"MUL": 1, "MLA": 1, "MLS": 1, "SMULL": 1, "UMULL": 1, "SMLAL": 1, "UMLAL": 1,
           "SDIV": 12, "UDIV": 12, "SMULBB": 1, "SMULBT": 1, "SMULTB": 1, "SMULTT": 1,
           "SMLABB": 1, "SMLABT": 1, "SMLATB": 1, "SMLATT": 1, "SMMUL": 1, "SMMLA": 1}
_FPU_1 = {"VADD", "VSUB", "VMUL", "VNMUL", "VABS", "VNEG", "VCMP", "VCMPE", "VCVT", "VCVTA",
          "VCVTR", "VMRS", "VMSR", "VMOV"}
_FPU_3 = {"VMLA", "VMLS", "VNMLA", "VNMLS", "VFMA", "VFMS", "VFNMA", "VFNMS"}
_FPU_14 = {"VDIV", "VSQRT"}
_FPU_MULTI = {"VLDMIA", "VLDMDB", "VSTMIA", "VSTMDB", "VPUSH", "VPOP"}


def _reg(insn, op) -> str:
    return insn.reg_name(op.reg)


def _reg_ops(insn) -> list[str]:
    return [_reg(insn, op) for op in insn.operands if op.type == _arm.ARM_OP_REG]


def _writes_pc(name: str, insn) -> bool:
    if name in ("B", "BL", "BX", "BLX", "CBZ", "CBNZ", "TBB", "TBH"):
        return True
    regs = _reg_ops(insn)
    if name in _LDM:
        return "pc" in regs
    if name in _LOADS or name in _ALU:
        if name in ("CMP", "CMN", "TST", "TEQ", "HINT", "NOP"):
            return False
        return bool(insn.operands) and insn.operands[0].type == _arm.ARM_OP_REG and _reg(insn, insn.operands[0]) == "pc"
    return False


def _reg_shift(name: str, insn) -> bool:
    """Data-processing with a register-specified shift amount (ARM7: +1 I cycle)."""
    if any(op.shift.type in _REG_SHIFTS for op in insn.operands):
        return True
    # capstone's shift aliases, e.g. ``lsr r1, r1, r2`` = ``mov r1, r1, lsr r2``
    ops = insn.operands
    return name in ("ASR", "LSL", "LSR", "ROR") and len(ops) == 3 and ops[2].type == _arm.ARM_OP_REG


def _mem_regs(insn) -> set[str]:
    regs = set()
    for op in insn.operands:
        if op.type == _arm.ARM_OP_MEM:
            if op.mem.base:
                regs.add(insn.reg_name(op.mem.base))
            if op.mem.index:
                regs.add(insn.reg_name(op.mem.index))
    return regs


def _dest(insn) -> str | None:
    ops = insn.operands
    return _reg(insn, ops[0]) if ops and ops[0].type == _arm.ARM_OP_REG else None


def _fp_words(insn) -> int:
    """Single-precision words moved by a VLDM/VSTM/VPUSH/VPOP register list."""
    words = 0
    for name in _reg_ops(insn):
        words += 2 if name.startswith("d") else 1
    return words


def _arm7(name: str, insn, cond: int) -> tuple[int, str | None, bool]:
    """(pass cycles, multiplier register or None, signed) for one ARM-state instruction."""
    regs = _reg_ops(insn)
    if name in ("B", "BL", "BX"):
        return 3, None, False  # 2S + 1N
    if name in _MUL_ARM7:
        base, signed, rs_index = _MUL_ARM7[name]
        return base, regs[rs_index], signed  # S + (base - 1) I here, m more I cycles at run time
    if name in _LOADS:
        return (5 if _dest(insn) == "pc" else 3), None, False  # S+N+I, 2S+2N+I to PC
    if name in _STORES:
        return 2, None, False  # 2N
    if name in _LDM:
        n = len(regs) - (0 if name == "POP" else 1)
        return (n + 4 if "pc" in regs[(0 if name == "POP" else 1):] else n + 2), None, False
    if name in _STM:
        n = len(regs) - (0 if name == "PUSH" else 1)
        return n + 1, None, False  # (n-1)S + 2N
    if name in ("MRS", "MSR"):
        return 1, None, False
    if name in _ALU:
        cycles = 1 + (1 if _reg_shift(name, insn) else 0)
        if _writes_pc(name, insn):
            cycles += 2  # + S + N
        return cycles, None, False
    raise TimingError(f"ARM7TDMI timing table has no entry for {insn.mnemonic} {insn.op_str} at {insn.address:#x}")


def _cortex_m(model: TimingModel, name: str, insn, prev) -> tuple[int, int]:
    """(cycles as first of a block, cycles after ``prev``) for one Thumb-2 instruction."""
    P = model.pipeline_refill
    m4 = model.target == "cortex-m4f"
    regs = _reg_ops(insn)
    if name == "IT":
        # DDI 0337: an IT can be folded onto a preceding 16-bit instruction (0 cycles)
        return 1, (0 if prev is not None and prev.size == 2 else 1)
    if name in ("B", "BL", "BX", "BLX", "CBZ", "CBNZ"):
        return 1 + P, 1 + P
    if name in ("TBB", "TBH"):
        return 2 + P, 2 + P
    if name in _ALU:
        c = 1 + (P if _writes_pc(name, insn) else 0)
        return c, c
    muls = _MUL_M4 if m4 else _MUL_M3
    if name in muls:
        return muls[name], muls[name]
    if name in _LOADS or name in _STORES:
        if name in _LOADS and _dest(insn) == "pc":
            return 2 + P, 2 + P
        seq = 2
        if prev is not None:
            pname = _NAMES.get(prev.id, "")
            addr = _mem_regs(insn)
            if pname in _LOADS and _dest(prev) not in addr:
                seq = 1  # pipelined behind a single load (DDI 0337 pairing notes)
            elif pname in _ALU and _dest(prev) in addr:
                seq = 3  # address from the preceding data-processing result: 1 stall cycle
        return 2, seq
    if name in ("LDRD", "STRD"):
        return 3, 3
    if name in _LDM:
        n = len(regs) - (0 if name == "POP" else 1)
        c = 1 + n + (P if "pc" in regs else 0)
        return c, c
    if name in _STM:
        n = len(regs) - (0 if name == "PUSH" else 1)
        return 1 + n, 1 + n
    if name in ("MRS", "MSR", "CPSIE", "CPSID", "DMB", "DSB", "VMRS", "VMSR", "FMSTAT"):
        return 1, 1
    if m4:
        if name in ("VLDR", "VSTR"):
            c = 3 if regs and regs[0].startswith("d") else 2
            return c, c
        if name in _FPU_MULTI:
            c = 1 + _fp_words(insn)
            return c, c
        if name in _FPU_3:
            return 3, 3
        if name in _FPU_14:
            return 14, 14
        if name in _FPU_1:
            c = 2 if name == "VMOV" and len(regs) >= 3 else 1
            return c, c
    raise TimingError(f"{model.core} timing table has no entry for {insn.mnemonic} {insn.op_str} at {insn.address:#x}")


def _cond(insn) -> int:
    cc = insn.cc
    return COND_ALWAYS if cc in (_arm.ARM_CC_AL, _arm.ARM_CC_INVALID) else cc - 1


def time_instructions(model: TimingModel, code: bytes, address: int) -> list[InsnTiming]:
    """Decode ``code`` (one contiguous code region at ``address``) and time each instruction.

    Parameters
    ----------
    model : TimingModel
        The target's table (:data:`TIMING_MODELS`).
    code : bytes
        Instructions only (the caller cuts literal pools out using the ELF's
        ``$a``/``$t``/``$d`` mapping symbols).
    address : int
        Address of ``code[0]``.

    Returns
    -------
    list of InsnTiming
        In address order.

    Raises
    ------
    TimingError
        For an instruction the table does not cover; nothing is guessed.
    """
    mode = capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS if model.thumb else capstone.CS_MODE_ARM
    md = capstone.Cs(capstone.CS_ARCH_ARM, mode)
    md.detail = True
    out: list[InsnTiming] = []
    prev = None
    it_left = 0
    for insn in md.disasm(code, address):
        name = _NAMES.get(insn.id, str(insn.id))
        is_it = name == "IT"
        cond = COND_ALWAYS if is_it else _cond(insn)  # capstone reports the IT's firstcond
        in_it = it_left > 0
        it_left = max(0, it_left - 1)
        if is_it:
            it_left = len(insn.mnemonic) - 1  # "it", "itt", "ittt", "itttt" (+ e)
        writes_pc = _writes_pc(name, insn)
        sets_flags = bool(insn.update_flags) or name in ("CMP", "CMN", "TST", "TEQ")
        mul_rs, signed = None, False
        if model.thumb:
            first, seq = _cortex_m(model, name, insn, prev)
        else:
            first, mul_rs, signed = _arm7(name, insn, cond)
            seq = first
        out.append(InsnTiming(
            address=insn.address, size=insn.size, text=f"{insn.mnemonic} {insn.op_str}".strip(),
            cond=cond, in_it=in_it, is_it=is_it, writes_pc=writes_pc, sets_flags=sets_flags,
            pass_first=first, pass_seq=seq, fail=1, mul_rs=mul_rs, mul_signed=signed,
        ))
        prev = insn
    decoded = sum(t.size for t in out)
    if decoded != len(code):
        raise TimingError(f"{model.core}: could not decode code at {address + decoded:#x}")
    return out
