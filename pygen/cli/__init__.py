"""Command line: one module per sub-command; each parses its arguments, calls one
function of a lower layer and prints. :func:`pygen.cli.main.main` is the entry point.
"""
