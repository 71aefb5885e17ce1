"""Realisation table on the emulated targets: ``pygen bench`` from a repo checkout.

Run as ``python benchmarks/bench_realisations.py [pygen bench options]`` (prints;
not a test), e.g. ``--dt 0.01 --qemu 24``. Every ratio is against the
dense/loops realisation measured in the same run on the same recorded inputs;
see :mod:`pygen.analysis.bench` for what each column means.
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pygen.cli.main import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
