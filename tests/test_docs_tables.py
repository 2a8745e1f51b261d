"""The documentation pages read on GitHub as in the site: the FMU variable tables are
Markdown in ``docs/interfaces.md`` (generated from the ``Var`` declarations, kept current:
``python docs/_ext/torus_docs.py`` rewrites them), and no page uses a Sphinx role or
directive that GitHub shows as raw text (``{doc}``, ``{ref}``, ``{fmu-variables}``)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from torus_fmu.fmu.rolling_torus import RollingTorus
from torus_fmu.fmu.steering_controller import SteeringController

DOCS = Path(__file__).resolve().parent.parent / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import torus_docs  # noqa: E402


def test_the_interface_tables_are_current():
    text = torus_docs.INTERFACES.read_text(encoding="utf-8")
    assert text == torus_docs.with_tables(text), (
        "docs/interfaces.md's variable tables differ from the Var declarations: run "
        "python docs/_ext/torus_docs.py")


@pytest.mark.parametrize("cls", [RollingTorus, SteeringController], ids=lambda c: c.__name__)
def test_each_table_lists_every_variable_in_markdown(cls):
    text = torus_docs.INTERFACES.read_text(encoding="utf-8")
    block = next(m.group(3) for m in torus_docs.BLOCK.finditer(text)
                 if m.group(2) == cls.__name__)
    rows = [ln for ln in block.splitlines() if ln.startswith("| `")]
    assert [re.match(r"\| `([^`]+)`", r).group(1) for r in rows] == \
        [v.name for v in cls.VARIABLES]
    for row, v in zip(rows, cls.VARIABLES):
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        assert len(cells) == 5, row  # a bar in a description is escaped
        assert cells[1] == v.causality
        assert cells[4].replace("\\|", "|").replace("\\*", "*") == v.description


def test_a_stale_table_is_rewritten():
    page = "<!-- fmu-variables SteeringController -->\n| old |\n<!-- end fmu-variables -->\n"
    new = torus_docs.with_tables(page)
    assert "| old |" not in new and "| `phi_ref` |" in new


@pytest.mark.parametrize("page", sorted(DOCS.glob("*.md")), ids=lambda p: p.name)
def test_no_page_shows_raw_sphinx_markup_on_github(page):
    text = page.read_text(encoding="utf-8")
    raw = re.findall(r"\{(?:doc|ref|fmu-variables)\}`?[^`\n]*`?", text)
    assert not raw, f"{page.name}: {raw} (use Markdown links: [title](page.md))"
