"""Sphinx configuration of the sphale documentation: ``make docs`` builds it into build/docs/.

``sphinx-build -W --keep-going -b html docs build/docs``: every warning is an error. The
configuration reference (reference/configuration.md) is written from the schema at the start of
each build (``_ext/config_reference.py``); the API reference is autodoc of the modules listed in
``reference/api.md`` (autosummary writes one page per module into reference/generated/).
"""
from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent / "src"))
sys.path.insert(0, str(DOCS / "_ext"))

import sphale  # noqa: E402

project = "sphale"
author = "the sphale developers"
copyright = "the sphale developers, BSD-3-Clause"
version = release = getattr(sphale, "__version__", "0.1.0")

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "config_reference",
    "autodoc_tweaks",
]

templates_path = ["_templates"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "README.md"]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 4
# the cross-page links of the Markdown pages ([text](page.md#anchor)) resolve to headings
suppress_warnings = ["myst.xref_ambiguous"]

html_theme = "furo"
html_title = "sphale"
html_static_path: list[str] = []

autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_mock_imports = ["mpi4py"]
# two classes are named Config (the schema's base and the built-in cases' one, which users get
# from sphale.api.load_case): a bare "Config" in a signature or a docstring is the latter
autodoc_type_aliases = {"Config": "sphale.cases.loading.Config"}
napoleon_preprocess_types = True
napoleon_type_aliases = {"Config": "sphale.cases.loading.Config"}
napoleon_numpy_docstring = True
napoleon_google_docstring = False
