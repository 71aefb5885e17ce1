"""``pygen design``: run the design pipeline and print its summary or JSON.

A design that lasts past :data:`pygen.cli.progress.QUIET_SECONDS` (some configs take minutes)
prints its stages on stderr from then on; a quicker one prints nothing there.
"""
from __future__ import annotations

import argparse
import json
import sys

from pygen.cli.arguments import add_config, add_json
from pygen.cli.progress import StageLog
from pygen.core.config import load_config
from pygen.design.lock import check_lock_path, lock_from_design, write_lock
from pygen.design.pipeline import run_design
from pygen.design.summary import design_to_json, format_summary

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen design``."""
    add_config(p)
    add_json(p, "the summary")
    p.add_argument("--lock", metavar="FILE", default=None,
                   help="also write the design's numbers, exactly, to this lock file (pygen build --lock "
                        "then emits byte-identical C on every machine)")


def run(args: argparse.Namespace) -> int:
    """Run the design and print its summary (or one JSON object)."""
    cfg = load_config(args.config)
    if args.lock is not None:
        check_lock_path(args.lock)  # refused before the design's work
    with StageLog("design", quiet=True) as log:
        design = run_design(cfg, log=log)
        if args.lock is not None:
            write_lock(lock_from_design(design), args.lock)
        log("summary")
        text = json.dumps(design_to_json(design), indent=1) if args.json else format_summary(design)
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        print(text)
        if args.lock is not None:
            print(f"wrote lock {args.lock} (config {lock_from_design(design).config_hash})")
    return 0
