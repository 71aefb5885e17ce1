"""``pygen design``: run the design pipeline and print its summary or JSON."""
from __future__ import annotations

import argparse
import json
import sys

from pygen.core.config import load_config
from pygen.design.pipeline import design_to_json, format_summary, run_design

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="design TOML file (default: the paper's design)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")


def run(args: argparse.Namespace) -> int:
    design = run_design(load_config(args.config))
    if args.json:
        json.dump(design_to_json(design), sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_summary(design))
    return 0
