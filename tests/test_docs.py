"""The Sphinx documentation builds offline with warnings as errors, and every gallery example
runs and draws its figures.

sphinx-gallery writes the executed examples into the source tree (``auto_examples/``), so the
build runs on a copy of ``docs/``. One build serves every check: it
executes all eight examples (about a minute here; the shaper designs are most of it).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from html import unescape
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "docs" / "examples").glob("plot_*.py"))


@pytest.fixture(scope="module")
def html(tmp_path_factory):
    root = tmp_path_factory.mktemp("docs")
    shutil.copytree(REPO / "docs", root / "docs", ignore=shutil.ignore_patterns("_build", "auto_examples"))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
               MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                        str(root / "docs"), str(root / "html")], capture_output=True, text=True, env=env)
    assert r.returncode == 0, (r.stdout + r.stderr)[-6000:]
    return root / "html"


def test_the_gallery_has_at_least_eight_examples():
    assert len(EXAMPLES) >= 8


def test_every_example_ran_and_drew_a_figure(html):
    for example in EXAMPLES:
        page = (html / "auto_examples" / f"{example.stem}.html").read_text()
        figures = re.findall(r'src="\.\./_images/sphx_glr_' + example.stem + r'_\d+\.png"', page)
        assert figures, f"{example.name} drew no figure"
        for src in figures:
            png = html / "_images" / src.split("/")[-1].rstrip('"')
            assert png.stat().st_size > 5000, png
    index = (html / "auto_examples" / "index.html").read_text()
    assert index.count("sphx-glr-thumbcontainer") >= len(EXAMPLES)


def test_the_api_reference_documents_every_public_function(html):
    page = (html / "api.html").read_text()
    for name in ("load_config", "design", "summary", "generate", "build", "simulate", "monte_carlo"):
        assert f'id="pygen.{name}"' in page, name
    assert page.count('class="rubric">Examples<') >= 7  # numpydoc's section of each function


def test_every_markdown_page_is_built_with_its_headings(html):
    for page in sorted((REPO / "docs").glob("*.md")):
        text = unescape(re.sub(r"<[^>]+>", "", (html / f"{page.stem}.html").read_text()))
        text = text.replace("\u2019", "'").replace("\u201c", '"').replace("\u201d", '"')  # smart quotes
        for heading in re.findall(r"^#+ (.+)$", page.read_text(), flags=re.M):
            assert re.sub(r"[`*]", "", heading).strip() in text, (page.name, heading)


def test_the_readme_links_into_the_docs_and_every_link_resolves():
    links = re.findall(r"\]\(([^)]+)\)", (REPO / "README.md").read_text())
    assert len(links) >= 10 and all(link.startswith("docs/") for link in links)
    assert [link for link in links if not (REPO / link).is_file()] == []
