"""Build the documentation site (``torus-fmu docs``): Sphinx over ``docs/``.

The site is built offline with every warning an error (``-W``), so a broken reference,
a docstring that does not parse or a notebook cell that fails stops the build; the test
suite runs exactly this build. The example notebooks of ``examples/`` are executed
during the build (see ``docs/conf.py``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from .cli.arguments import EXTRAS, install_line

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
DEFAULT_OUT = DOCS / "_build" / "html"

#: the packages of the ``docs`` extra that the build needs, by import name
REQUIRED = EXTRAS["docs"]


class DocsUnavailable(RuntimeError):
    """The build cannot run here (a checkout without docs/, or the docs extra missing)."""


def missing_packages() -> list[str]:
    """Import names of the build's packages that are not installed."""
    return [name for name in REQUIRED if importlib.util.find_spec(name) is None]


def build_docs(out_dir: str | Path = DEFAULT_OUT, *, warnings_as_errors: bool = True,
               quiet: bool = True, execute: bool = True) -> Path:
    """Build the HTML site into ``out_dir``; return the path of its ``index.html``.

    ``execute=False`` renders the example notebooks as stored, without running them
    (they are stored without outputs: no figures), a quick preview while writing pages.

    Raises :class:`DocsUnavailable` when the sources or the ``docs`` extra are missing and
    :class:`RuntimeError` when Sphinx reports an error (or, with ``warnings_as_errors``, a
    warning).
    """
    if not (DOCS / "conf.py").is_file():
        raise DocsUnavailable(f"{DOCS / 'conf.py'} not found: run from a clone of the "
                              f"repository (the docs sources are not installed)")
    missing = missing_packages()
    if missing:
        raise DocsUnavailable(f"the documentation build needs {', '.join(missing)} (the "
                              f"'docs' extra): {install_line('docs')}")
    from sphinx.cmd.build import build_main

    out_dir = Path(out_dir)
    args = ["-b", "html", "--keep-going", str(DOCS), str(out_dir),
            "-d", str(out_dir.parent / "doctrees")]
    if warnings_as_errors:
        args.insert(0, "-W")
    if not execute:
        args[:0] = ["-D", "nb_execution_mode=off"]
    if quiet:
        args.insert(0, "-q")
    status = build_main(args)
    if status != 0:
        raise RuntimeError(f"sphinx-build failed with status {status} (messages above)")
    return out_dir / "index.html"
