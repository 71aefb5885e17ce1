"""Core: the state-space type, the configuration, the plant model and its linearisation,
errors, name rules, interrupt handling and the output-directory contract.

Imports nothing else from pygen or host_sim; every other layer builds on it.
"""
