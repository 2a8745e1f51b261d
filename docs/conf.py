"""Sphinx configuration of the torus_fmu documentation site.

Built offline by ``torus-fmu docs`` (or ``python -m sphinx -W -b html docs docs/_build/html``):
MathJax comes from the ``sphinx-mathjax-offline`` package, the example notebooks of
``examples/`` are copied into ``docs/examples/`` and executed by myst-nb during the
build, and the FMU interface tables are generated from the FMUs' ``Var`` declarations
by the local extension ``_ext/torus_docs.py``, so none of them can drift.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(ROOT))

import torus_fmu  # noqa: E402
import torus_fmu.defaults  # noqa: E402

project = "torus_fmu"
author = "torus_fmu developers"
copyright = "2026, torus_fmu developers"  # noqa: A001 - Sphinx's name
release = torus_fmu.__version__ if hasattr(torus_fmu, "__version__") else "0.1.0"

extensions = [
    "myst_nb",  # Markdown pages (MyST) and executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",  # numpy-style docstrings
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served from the built site, no network
    "torus_docs",  # the FMU variable tables, generated from the Var declarations
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "substitution"]
# facts in the prose come from the code: {{ MU_ROAD }} is torus_fmu.defaults.MU_ROAD, for
# every number of defaults.py (tests/test_doc_facts.py checks what is written out instead)
myst_substitutions = {name: repr(value) for name, value in vars(torus_fmu.defaults).items()
                      if name.isupper() and isinstance(value, (int, float))}
myst_heading_anchors = 3

# notebooks: executed at every build, a failing cell fails the build
nb_execution_mode = "force"
nb_execution_timeout = 180
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_typehints = "description"
napoleon_numpy_docstring = True
napoleon_google_docstring = False

html_theme = "furo"
html_title = "torus_fmu"
html_static_path: list[str] = []

exclude_patterns = ["_build", "**.ipynb_checkpoints", "jupyter_execute"]
suppress_warnings = ["myst.header"]
smartquotes = False  # names and code in descriptions stay as written


def _copy_examples(app) -> None:  # noqa: ANN001 - Sphinx's signature
    """Copy the notebooks of ``examples/`` into the source tree (``docs/examples/``)."""
    dst = DOCS / "examples"
    dst.mkdir(exist_ok=True)
    for nb in sorted((ROOT / "examples").glob("*.ipynb")):
        shutil.copy2(nb, dst / nb.name)


def setup(app):  # noqa: ANN001, ANN201 - Sphinx's signature
    app.connect("builder-inited", _copy_examples)
