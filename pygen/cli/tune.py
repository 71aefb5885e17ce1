"""``pygen tune``: search weights, reduction order and shaper budgets that meet the config's ``[specs]``.

The search is :func:`pygen.analysis.tune.run_tune` (on a LocalCluster of ``--jobs`` worker
processes, or the cluster of ``--scheduler``, refused before any work when unreachable). Into
``--out`` (default ``tune``; :mod:`pygen.core.output_dir`: staged, moved in only when the search
finished, so Ctrl-C leaves no partial ``tuned.toml``, and only files pygen wrote are replaced) it
writes ``tuned.toml`` (the config file with the chosen values, every other key and comment kept)
and ``tune.json`` (the table per requirement). It prints the table (or, with ``--json``, the
content of ``tune.json``) and the binding requirement.

Exit codes: 0 when the chosen candidate meets every requirement; 1 when none does (an unmet
specification is a result, not bad input: the table says which requirements cannot be met together
and the best value reached for each, and ``tuned.toml`` holds the closest candidate, marked
``CLOSEST`` in its first lines); 2 for bad input (one line).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from pygen.analysis.cluster import connect_scheduler
from pygen.analysis.tune.candidates import start_candidate
from pygen.analysis.tune.report import format_tune, tune_json, tuned_toml
from pygen.analysis.tune.search import MAX_BUDGET, check_ranges, run_tune
from pygen.cli.arguments import add_config, add_json, add_out, seed, whole
from pygen.cli.progress import StageLog
from pygen.core.config import MAX_CONFIG_BYTES, load_config, read_text_limited
from pygen.core.errors import ConfigError
from pygen.core.output_dir import prepare_output_dir, write_output_dir

__all__ = ["add_arguments", "run", "DEFAULT_BUDGET"]

#: Candidates of a search when ``--budget`` is not given.
DEFAULT_BUDGET = 200
_MAX_JOBS = 256


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``pygen tune`` (values are checked in :func:`run`)."""
    add_config(p)
    p.add_argument("--budget", default=str(DEFAULT_BUDGET), metavar="N",
                   help=f"candidates to evaluate (default: {DEFAULT_BUDGET})")
    p.add_argument("--seed", default="0", metavar="S", help="search seed (default: 0)")
    p.add_argument("--jobs", default=None, metavar="J",
                   help="worker processes of the local dask cluster (default: the machine's cores; not with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="evaluate on the existing dask cluster of this scheduler (not with --jobs)")
    add_out(p, "tune")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    """Check the arguments, the scheduler and ``--out``, search, write and print; 0 met, 1 not met."""
    budget = whole("--budget", args.budget, 1, MAX_BUDGET)
    search_seed = seed("--seed", args.seed)
    if args.jobs is not None and args.scheduler is not None:
        raise ConfigError("--jobs and --scheduler exclude each other: --jobs sizes the local cluster, "
                          "the cluster of --scheduler has its own workers; give one of them")
    jobs = whole("--jobs", args.jobs, 1, _MAX_JOBS) if args.jobs is not None else min(os.cpu_count() or 1, _MAX_JOBS)
    cfg = load_config(args.config)
    check_ranges(cfg)
    user_text = "" if args.config is None else read_text_limited(
        args.config, MAX_CONFIG_BYTES, "configuration file", f"{MAX_CONFIG_BYTES // 1024} kB")
    if args.scheduler is not None:
        connect_scheduler(args.scheduler).close()  # refused now, not after minutes of work
    target = prepare_output_dir(args.out, "tune", force=args.force)
    start = time.perf_counter()
    with StageLog("tune") as log:
        log(f"searching {budget} candidates (seed {search_seed})")
        result = run_tune(cfg, budget, search_seed, jobs=jobs, scheduler=args.scheduler, progress=log)
    data = tune_json(result, start_candidate(cfg))
    text = tuned_toml(user_text, result, start_candidate(cfg))

    def fill(tmp: Path) -> None:
        (tmp / "tuned.toml").write_text(text, encoding="utf-8")
        (tmp / "tune.json").write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")

    write_output_dir(target, fill)
    if args.json:
        json.dump(data, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_tune(result))
        out = Path(args.out)
        print(f"pygen tune: wrote {out / 'tuned.toml'} and {out / 'tune.json'} "
              f"({time.perf_counter() - start:.1f} s, {result.workers} workers)")
    return 0 if result.met else 1
