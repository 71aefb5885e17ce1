"""Sphinx configuration of pygen's documentation (built offline: ``sphinx-build -W docs HTML``).

The gallery (``examples/plot_*.py``) is executed by sphinx-gallery on every build, into
``auto_examples/`` beside this file; tests/test_docs.py builds a copy of the tree.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the pygen of this tree, also without an install
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pygen  # noqa: E402

project = "pygen"
author = "the pygen developers"
copyright = "the pygen developers"  # noqa: A001
release = version = pygen.__version__

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "notebooks", "auto_examples/*.ipynb", "auto_examples/*.py", "**/*.zip",
                    "examples/README.rst"]
templates_path: list[str] = []
html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "H-infinity control of a UAV with a suspended payload, as C for ARM MCUs",
                      "page_width": "1100px", "sidebar_width": "230px"}

# the existing pages keep their headings; myst makes anchors of them for cross-page links
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"plot_",  # every example is executed
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,  # a failing example fails the build
    "download_all_examples": False,
    "write_computation_times": False,
    "show_memory": False,
    "remove_config_comments": True,
    "reset_modules": ("matplotlib",),
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "thumbnail_size": (320, 224),
}
