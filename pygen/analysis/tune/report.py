"""What ``pygen tune`` writes and prints: ``tuned.toml``, the table per requirement, ``tune.json``.

``tuned.toml`` is the user's file (its text, through ``tomlkit``) with the chosen values set: only
the keys the chosen candidate changed are written, every other key, comment and blank line stays as
it was. Its first lines are a comment saying whether the candidate meets every ``[specs]``
requirement, and which binds; a candidate that does not is marked ``CLOSEST``.
"""
from __future__ import annotations

import math
from typing import Any

import tomlkit

from pygen.analysis.tune.candidates import Candidate
from pygen.analysis.tune.requirements import REQUIREMENTS, margins, smallest_margin
from pygen.analysis.tune.search import TuneResult
from pygen.core.config import DesignConfig

__all__ = ["tuned_toml", "tune_table", "tune_json", "format_tune"]


def _changed(cfg: DesignConfig, tuned: DesignConfig) -> dict[str, dict[str, Any]]:
    """Section -> key -> new value, for the keys a candidate may change that differ."""
    keys = {"weights": ("w_bs", "w_bc", "w_bt", "M_s", "M_c", "M_t"), "synthesis": ("disturbance_gain",),
            "reduction": ("order",), "reference": ("max_swing_deg", "max_swing_off_nominal_deg")}
    out: dict[str, dict[str, Any]] = {}
    for section, names in keys.items():
        for name in names:
            old, new = getattr(getattr(cfg, section), name), getattr(getattr(tuned, section), name)
            if old != new:
                out.setdefault(section, {})[name] = list(new) if isinstance(new, tuple) else new
    return out


def _header(result: TuneResult) -> str:
    cfg, best = result.config, result.best
    m, key = smallest_margin(best.figures, cfg.specs)
    lines = [f"# pygen tune (budget {result.budget}, seed {result.seed}): candidate {best.candidate.index}"]
    if result.met:
        lines.append(f"# meets every [specs] requirement; binding: {key} (margin {m:+.1%})")
    else:
        failed = [k for k, v in margins(best.figures, cfg.specs).items() if v < 0]
        lines.append("# CLOSEST candidate: it does NOT meet every [specs] requirement"
                     + (f"; unmet: {', '.join(failed)}" if failed else f" ({best.reason or best.stage})"))
    return "\n".join(lines) + "\n"


def tuned_toml(user_text: str, result: TuneResult, start: Candidate) -> str:
    """The user's TOML text with the chosen candidate's values (see the module docstring).

    Parameters
    ----------
    user_text : str
        The user's config file ("" for the default design).
    result : TuneResult
    start : Candidate
        The user's design as a candidate (:func:`pygen.analysis.tune.candidates.start_candidate`).

    Returns
    -------
    str
    """
    doc = tomlkit.parse(user_text)
    tuned = result.best.candidate.apply(result.config, start)
    for section, values in _changed(result.config, tuned).items():
        if section not in doc:
            doc.add(section, tomlkit.table())
        for name, value in values.items():
            doc[section][name] = value  # type: ignore[index]
    return _header(result) + tomlkit.dumps(doc)


def tune_table(result: TuneResult) -> list[dict[str, Any]]:
    """One row per requirement: target, the chosen candidate's value and margin, and the best value
    any candidate reached (with that candidate's index)."""
    cfg, best = result.config, result.best
    rows = []
    chosen = margins(best.figures, cfg.specs)
    for r in REQUIREMENTS:
        if r.shaped and not cfg.reference.enabled:
            continue
        measured = [(e.figures[r.key], e.candidate.index) for e in result.evaluations if r.key in e.figures
                    and e.stage != "rejected"]
        sign = 1.0 if r.bound == "min" else -1.0
        top = max(measured, key=lambda vi: (sign * vi[0], -vi[1])) if measured else (math.nan, -1)
        rows.append({"key": r.key, "label": r.label, "bound": r.bound, "target": r.target(cfg.specs),
                     "unit": r.unit, "value": best.figures.get(r.key, math.nan),
                     "margin": chosen.get(r.key, math.nan), "best_value": top[0], "best_candidate": top[1],
                     "met": chosen.get(r.key, -math.inf) >= 0})
    return rows


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def tune_json(result: TuneResult, start: Candidate) -> dict[str, Any]:
    """``tune.json``: the chosen candidate, whether it meets the specs, the binding requirement and
    the table (no timings: the same for any number of workers)."""
    best = result.best
    counts = {s: sum(e.stage == s for e in result.evaluations) for s in ("rejected", "cheap", "full")}
    return {
        "budget": result.budget, "seed": result.seed, "met": result.met, "binding": result.binding,
        "chosen": {"index": best.candidate.index, "stage": best.stage, "reason": best.reason,
                   "stable_corners": best.stable_corners, "corners": best.corners,
                   "largest_radius": _finite(best.largest_radius),
                   "values": best.candidate.as_dict(), "start": start.as_dict()},
        "candidates": counts,
        "table": [{k: _finite(v) for k, v in row.items()} for row in tune_table(result)],
    }


def _reached(row: dict[str, Any]) -> bool:
    """Whether the best value any candidate reached meets the row's target."""
    v = row["best_value"]
    return math.isfinite(v) and (v >= row["target"] if row["bound"] == "min" else v <= row["target"])


def format_tune(result: TuneResult) -> str:
    """The table as ``pygen tune`` prints it, and the verdict."""
    rows = tune_table(result)
    lines = [f"  {'requirement':60} {'target':>10} {'chosen':>10} {'margin':>8}  best reached (candidate)"]
    for row in rows:
        op = ">=" if row["bound"] == "min" else "<="
        label = f"{row['label']} [{row['unit']}]" if row["unit"] else row["label"]
        measured = not math.isnan(row["value"])
        best = f"{row['best_value']:.4g} ({row['best_candidate']})" if row["best_candidate"] >= 0 else "-"
        verdict = "" if row["met"] else ("  NOT MET" if measured else "  not measured")
        lines.append(f"  {label:60} {op}{row['target']:8.4g} {row['value']:10.4g} {row['margin']:+8.1%}  "
                     f"{best}{verdict}")
    best = result.best
    if result.met:
        lines.append(f"candidate {best.candidate.index} meets every requirement; binding: {result.binding}")
        return "\n".join(lines)
    if best.stage == "rejected":
        lines.append(f"no candidate is stable on every corner of the ranges; closest: candidate "
                     f"{best.candidate.index} ({best.reason})")
        return "\n".join(lines)
    lines.append(f"no candidate meets every requirement; closest: candidate {best.candidate.index}"
                 + (f" ({best.reason})" if best.reason else ""))
    unmet = [row for row in rows if not row["met"] and not math.isnan(row["value"])]
    if unmet:
        lines.append("  not met: " + ", ".join(f"{r['key']} (best reached {r['best_value']:.4g}, target "
                                               f"{r['target']:.4g})" for r in unmet))
    alone = [row["key"] for row in unmet if _reached(row)]
    if alone:
        lines.append("  met by some candidate but not together with the others: " + ", ".join(alone))
    return "\n".join(lines)
