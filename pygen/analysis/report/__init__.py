"""Reproduction report: the paper's figures and tables next to what pygen measures.

:func:`build_report` runs every analysis into plain data (:class:`Report`,
JSON-able ``data``), draws the figures (matplotlib, Agg) into a directory and
renders one document as Markdown (``report.md``) and HTML (``report.html``)
from the same blocks. Sections:

1. frequency domain (paper Figs. 3-5): S, T, KS and W_S S of the full
   continuous and the reduced discrete loop, with the measured slopes;
2. time domain (Figs. 6-9): the paper's pulses on the linear and the nonlinear
   plant with the generated C controller, force limits on and off;
3. "paper vs pygen" table for both weight presets, both limit settings and
   both plants, the paper's numbers quoted as data, and measured reasons for
   the differences;
4. LQR baseline (:mod:`pygen.analysis.lqr`);
5. Monte Carlo robustness (:mod:`pygen.analysis.robustness`);
6. disturbance rejection, paper formulation vs ``disturbance``.

The package keeps the numbers apart from the words and the pictures:

- :mod:`~.study` the designs and their C runs; :mod:`~.data` and
  :mod:`~.differences` every section's measurements as plain data;
- :mod:`~.prose` and :mod:`~.prose_differences` the text, formatted from that data;
- :mod:`~.figures` the matplotlib figures;
- :mod:`~.document` the blocks, their Markdown and HTML, and the files written;
- :mod:`~.builder` the order of it all.

Every number in the document is computed here or in the modules it calls,
except the values in :data:`PAPER`, which are typed in from the paper and
always labelled as quoted.
"""
from __future__ import annotations

from pygen.analysis.report.builder import build_report
from pygen.analysis.report.document import Doc, Report, render_html, render_markdown, write_report
from pygen.analysis.report.paper import FIGURES, PAPER, RECOVERY_BAND
from pygen.analysis.report.study import recovery_time, zero_thrust_plant

__all__ = [
    "PAPER",
    "FIGURES",
    "RECOVERY_BAND",
    "Doc",
    "Report",
    "build_report",
    "recovery_time",
    "zero_thrust_plant",
    "render_markdown",
    "render_html",
    "write_report",
]
