"""Design: weights, H-infinity synthesis, block structure, reduction to 7 states,
discretisation, the reference shaper, and the pipeline that runs them from a config.

Imports only :mod:`pygen.core`.
"""
