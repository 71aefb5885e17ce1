"""The names of the build targets: the one list every layer derives its own from.

The firmware targets are folders under ``firmware/`` (their parts, clocks and CPU
flags are in :mod:`pygen.toolchain.targets`); ``host`` is the host compiler. The
names live here, at the bottom layer, because the config validates
``target.mcu`` before any toolchain code is imported.
"""
from __future__ import annotations

__all__ = ["FIRMWARE_TARGETS", "HOST_TARGET", "BUILD_TARGETS", "FPU_LESS_TARGETS", "Q31_TARGETS"]

#: The firmware targets (folders under ``firmware/``), in the order builds and reports list them.
FIRMWARE_TARGETS: tuple[str, ...] = ("lpc2148", "cortex-m3", "cortex-m4f")
#: The host build of the generated C (no firmware image).
HOST_TARGET = "host"
#: Every value ``target.mcu`` and ``pygen build --target`` accept (besides ``all``).
BUILD_TARGETS: tuple[str, ...] = (*FIRMWARE_TARGETS, HOST_TARGET)
#: Firmware targets without a floating-point unit (soft-float ABI).
FPU_LESS_TARGETS: tuple[str, ...] = ("lpc2148", "cortex-m3")
#: Targets the q31 (fixed-point) step is built for: the FPU-less parts and the host.
Q31_TARGETS: tuple[str, ...] = (*FPU_LESS_TARGETS, HOST_TARGET)
