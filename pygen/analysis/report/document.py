"""The report as ordered blocks, rendered as Markdown and HTML, and written with its JSON.

:class:`Doc` holds headings, paragraphs, lists, tables and figures in order;
:func:`render_markdown` and :func:`render_html` print the same blocks;
:func:`write_report` writes ``report.md``, ``report.html`` and ``report.json``.
The number formatters every prose function uses (:func:`fmt`, :func:`triple`)
live here too, so a value is printed the same way everywhere.
"""
from __future__ import annotations

import dataclasses
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Doc", "Report", "render_markdown", "render_html", "write_report", "fmt", "triple"]


@dataclass
class Doc:
    """Ordered blocks rendered both as Markdown and as HTML."""

    blocks: list[tuple] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        """Append a heading of ``level`` (1 = title)."""
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        """Append a paragraph (``**bold**`` and ```code``` are kept in both renderings)."""
        self.blocks.append(("p", text))

    def ul(self, items: list[str]) -> None:
        """Append a bullet list."""
        self.blocks.append(("ul", list(items)))

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        """Append a table of already formatted cells."""
        self.blocks.append(("table", list(header), [list(r) for r in rows]))

    def img(self, path: str, caption: str) -> None:
        """Append a figure, referenced by its path relative to the document."""
        self.blocks.append(("img", path, caption))


@dataclass
class Report:
    """The document, its machine-readable numbers and the figure files written."""

    doc: Doc
    data: dict[str, Any]
    figures: list[str]
    seconds: float


def fmt(v: float | None, spec: str = ".3f", none: str = "-") -> str:
    """``v`` formatted with ``spec``; ``none`` for None or a non-finite value."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, spec)


def triple(values, spec: str) -> str:
    """Values joined as ``a / b / c``, each formatted by :func:`fmt`."""
    return " / ".join(fmt(v, spec) for v in values)


def render_markdown(doc: Doc) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "ul":
            out.append("\n".join(f"- {item}" for item in b[1]))
        elif kind == "table":
            header, rows = b[1], b[2]
            lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif kind == "img":
            out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
    return "\n\n".join(out) + "\n"


def _inline_html(text: str) -> str:
    t = html.escape(text)
    parts = t.split("**")
    t = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = t.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


_STYLE = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;line-height:1.4}"
          "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
          "td,th{border:1px solid #bbb;padding:3px 6px;text-align:left}th{background:#eee}"
          "img{max-width:100%}figcaption{font-style:italic}")


def render_html(doc: Doc, title: str) -> str:
    """The blocks as one self-contained HTML page (figures referenced by relative path)."""
    body: list[str] = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            body.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif kind == "p":
            body.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            body.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b[1]) + "</ul>")
        elif kind == "table":
            head = "".join(f"<th>{_inline_html(c)}</th>" for c in b[1])
            rows = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in r) + "</tr>" for r in b[2])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            body.append(f'<figure><img src="{html.escape(b[1])}" alt="{html.escape(b[2])}">'
                        f"<figcaption>{_inline_html(b[2])}</figcaption></figure>")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{_STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def _clean(v: Any) -> Any:
    """Non-finite floats as null (JSON has no inf or nan), keys as strings."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def write_report(report: Report, out: Path) -> list[str]:
    """Write ``report.md``, ``report.html`` and ``report.json`` into ``out``.

    Parameters
    ----------
    report : Report
        What :func:`pygen.analysis.report.build_report` returned.
    out : Path
        Existing directory (the one holding the figures).

    Returns
    -------
    list of str
        The file names written.
    """
    out = Path(out)
    (out / "report.md").write_text(render_markdown(report.doc), encoding="utf-8")
    (out / "report.html").write_text(render_html(report.doc, "pygen reproduction report"), encoding="utf-8")
    data = json.loads(json.dumps(report.data, default=_json_default))
    (out / "report.json").write_text(json.dumps(_clean(data), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return ["report.md", "report.html", "report.json"]
