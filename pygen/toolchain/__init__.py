"""Toolchain: the one source of compiler flags and targets, the ARM cross compiler, and
the firmware build (compile, link, size, stack usage).

Imports :mod:`pygen.core` (and the generated sources it is handed).
"""
