"""Code generation: the controller's realisation, its safety limits, float32 and q31
arithmetic, the controller spec, and the C rendered from ``templates/``.

Imports :mod:`pygen.core` and :mod:`pygen.design`.
"""
