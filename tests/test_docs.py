"""The documentation site as a reader gets it: ``torus-fmu docs`` builds it offline.

One build (warnings are errors, the example notebooks executed) into a scratch folder,
then the pages are read back: every FMU variable in the generated interface tables,
the notebooks' figures rendered, math and scripts served from the site itself.
"""

from __future__ import annotations

import html
import re
import subprocess
import sys
from pathlib import Path

import pytest

from torus_fmu.apps.docsite import missing_packages
from torus_fmu.fmu.rolling_torus import RollingTorus
from torus_fmu.fmu.steering_controller import SteeringController

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted(p.stem for p in (ROOT / "examples").glob("*.ipynb"))

pytestmark = pytest.mark.skipif(bool(missing_packages()),
                                reason=f"docs extra missing: {missing_packages()}")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site") / "html"
    res = subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", "docs", "--out",
                          str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, f"docs build failed:\n{res.stdout[-3000:]}\n{res.stderr[-6000:]}"
    assert res.stdout.strip().endswith("index.html")
    return out


def _text(page: Path) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", page.read_text(encoding="utf-8")))


def test_there_are_six_example_notebooks():
    assert len(NOTEBOOKS) == 6, NOTEBOOKS


def test_every_page_of_the_toctree_is_built(site):
    for page in ("index", "getting-started", "physics", "interfaces", "behaviour", "cosim",
                 "controller", "scenarios", "benchmarks", "api", "changelog"):
        assert (site / f"{page}.html").is_file(), page


@pytest.mark.parametrize("cls", [RollingTorus, SteeringController], ids=lambda c: c.__name__)
def test_interface_tables_list_every_variable_with_its_unit(site, cls):
    source = (site / "interfaces.html").read_text(encoding="utf-8")
    section = source[source.index(f'id="{cls.__name__.lower()}"'):]
    table = section[section.index("<table"):section.index("</table>")]
    rows = {}
    for tr in re.findall(r"<tr[^>]*>(.*?)</tr>", table, flags=re.S)[1:]:
        cells = [html.unescape(re.sub(r"<[^>]+>", "", c)).strip()
                 for c in re.findall(r"<td[^>]*>(.*?)</td>", tr, flags=re.S)]
        rows[cells[0]] = cells
    assert list(rows) == [v.name for v in cls.VARIABLES]
    for v in cls.VARIABLES:
        unit = v.unit if v.type == "Real" else ""   # FMI 2.0: no unit on a Boolean
        assert rows[v.name][1:3] == [v.causality, unit], rows[v.name]
        assert rows[v.name][4] == v.description


def test_defaults_in_the_prose_are_substituted_from_the_code(site):
    """``{{ MU_ROAD }}`` in a page is torus_fmu.core.defaults.MU_ROAD in the site (docs/conf.py);
    tests/test_doc_facts.py checks the defaults written out."""
    from torus_fmu.core.defaults import MU_ROAD, PHI_MAX

    for page in site.rglob("*.html"):
        # (outside code: conventions.md shows the syntax)
        prose = re.sub(r"<code[^>]*>.*?</code>", "", page.read_text(encoding="utf-8"),
                       flags=re.S)
        left = re.findall(r"\{\{\s*[A-Z][A-Z0-9_]*\s*\}\}", prose)
        assert not left, f"{page.name}: {left} not substituted"
    behaviour, equations = (" ".join(_text(site / f"{p}.html").split())
                            for p in ("behaviour", "equations"))
    assert re.search(rf"mu_road \(default {re.escape(repr(MU_ROAD))}\)", behaviour)
    assert re.search(rf"phi_max ?, {re.escape(repr(PHI_MAX))} rad by default", equations)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebooks_ran_and_their_figures_are_in_the_site(site, name):
    page = site / "examples" / f"{name}.html"
    source = page.read_text(encoding="utf-8")
    assert "Traceback" not in source, f"{name}: a cell failed"
    images = re.findall(r'<img[^>]+src="([^"]+\.png)"', source)
    assert images, f"{name}: no figure in the rendered notebook"
    for src in images:
        assert (page.parent / src).is_file(), f"{name}: {src} not in the site"
    # the cells' printed output is there (every notebook prints a measured number)
    assert re.search(r'class="[^"]*output[^"]*"', source), name


def test_site_needs_no_network(site):
    for page in site.rglob("*.html"):
        source = page.read_text(encoding="utf-8")
        remote = re.findall(r'<(?:script|link)[^>]+(?:src|href)="(https?:[^"]+)"', source)
        assert not remote, f"{page.name} loads {remote}"
    physics = (site / "physics.html").read_text(encoding="utf-8")
    scripts = re.findall(r'<script[^>]+src="([^"]*mathjax[^"]*)"', physics, flags=re.I)
    assert scripts, "no MathJax script on the physics page"
    assert all((site / s).is_file() for s in scripts), scripts
    assert physics.count('class="math') >= 5


def test_api_reference_documents_the_physics_core(site):
    text = _text(site / "api.html")
    for name in ("TorusModel", "StandardTorus", "DormandPrince45", "steady_yaw_rates",
                 "stability_chart"):
        assert name in text, name


def test_no_execute_builds_without_running_the_notebooks(monkeypatch, tmp_path):
    """``torus-fmu docs --no-execute``: the same Sphinx build with myst-nb's execution off
    (checked on the arguments, so that the suite still builds the site only once)."""
    import sphinx.cmd.build

    from torus_fmu.apps.docsite import build_docs

    calls: list[list[str]] = []
    monkeypatch.setattr(sphinx.cmd.build, "build_main", lambda args: calls.append(args) or 0)
    build_docs(tmp_path / "html", execute=False)
    build_docs(tmp_path / "html")
    quick, full = calls
    assert "-W" in quick and "-W" in full
    assert quick[quick.index("-D") + 1] == "nb_execution_mode=off"
    assert "-D" not in full
