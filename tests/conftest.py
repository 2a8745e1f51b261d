"""Shared fixtures: the project's FMUs, built once per test session.

``built_fmus`` builds every registered FMU whose slave module exists (see
:data:`torus_fmu.fmu.build.REGISTRY`) into a session temp dir, with the
cross-check sets; it maps model name -> :class:`torus_fmu.fmu.build.BuildResult`.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

from torus_fmu.fmu.build import build_all

DOCS = Path(__file__).resolve().parent.parent / "docs"


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("dist")
    results = build_all(dest)
    return {r.spec.model_name: r for r in results}


@pytest.fixture(scope="session")
def docs_block():
    """``docs_block(page, marker)``: the python block after ``<!-- marker -->`` on
    ``docs/page``, as a user copies it (dedented: it may sit in a list item); exactly one
    such block must be there. Tests execute these blocks verbatim."""
    def block(page: str, marker: str) -> str:
        text = (DOCS / page).read_text()
        found = re.findall(rf"<!-- {marker} -->\s*```python\n(.*?)\n[ \t]*```", text, re.S)
        assert len(found) == 1, f"docs/{page}: {len(found)} python blocks after <!-- {marker} -->"
        return textwrap.dedent(found[0])
    return block


@pytest.fixture(scope="session", autouse=True)
def _remove_extracted_fmus():
    """torus_fmu.fmi_driver extracts each FMU once per process: remove the folders at the
    end of the session."""
    yield
    from torus_fmu.fmi_driver import cleanup_extracted

    cleanup_extracted()


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` run only when asked for with ``-m slow`` (pyproject markers)."""
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow reliability run: use -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
