"""``pygen design``: run the design pipeline and print its summary or JSON."""
from __future__ import annotations

import argparse
import json
import sys

from pygen.cli.arguments import add_config, add_json
from pygen.core.config import load_config
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json, format_summary

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen design``."""
    add_config(p)
    add_json(p, "the summary")


def run(args: argparse.Namespace) -> int:
    """Run the design and print its summary (or one JSON object)."""
    design = run_design(load_config(args.config))
    if args.json:
        json.dump(design_to_json(design), sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_summary(design))
    return 0
