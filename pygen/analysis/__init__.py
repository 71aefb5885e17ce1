"""Analysis: frequency-domain checks, the LQR baseline, robustness campaigns,
anti-windup study, benchmarks and the report. Sits on top of design, codegen,
toolchain and :mod:`host_sim`.
"""
