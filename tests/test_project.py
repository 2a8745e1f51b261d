"""The repository as a newcomer meets it: README commands, CI script, documentation."""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

from fmpy import read_model_description

ROOT = Path(__file__).resolve().parent.parent


def _sh_blocks(text: str) -> list[str]:
    return re.findall(r"```sh\n(.+?)\n```", text)


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return _sh_blocks(quick)


def test_quick_start_has_exactly_two_commands():
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert "torus-fmu demo" in cmds[0]
    assert "pytest" in cmds[1] and ".[test]" in cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text()
    assert _readme_commands()[1] in ci.splitlines()


def test_getting_started_gives_the_readme_commands():
    """The site's first page starts with the same two commands as the README."""
    page = (ROOT / "docs" / "getting-started.md").read_text()
    assert _sh_blocks(page)[:2] == _readme_commands()


def test_the_first_simulation_of_readme_and_getting_started_runs(built_fmus, tmp_path,
                                                                 monkeypatch):
    """The README's Python snippet (the same on the getting-started page), verbatim."""
    blocks = re.findall(r"```python\n(.+?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) == 1
    assert blocks[0] in (ROOT / "docs" / "getting-started.md").read_text()
    (tmp_path / "dist").mkdir()
    shutil.copy(built_fmus["RollingTorus"].fmu, tmp_path / "dist" / "RollingTorus.fmu")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(blocks[0], scope)
    res = scope["res"]
    assert res["time"][-1] == 5.0 and 0.1 < abs(res["speed"][-1]) < 10.0


def test_the_first_simulation_with_a_bad_value_says_what_was_wrong(built_fmus, tmp_path):
    """The README's snippet as a user changes it, ``start_values={"r": -0.2}``, run as a
    script: the FMU's reason is printed (issue 32: it printed nothing)."""
    import subprocess

    block = re.findall(r"```python\n(.+?)```", (ROOT / "README.md").read_text(), re.S)[0]
    start = re.search(r"start_values=\{[^}]*\}", block)
    assert start, block
    script = block.replace(start.group(0), 'start_values={"r": -0.2}')
    script = script.replace('print(res["phi"][-1], res["speed"][-1])',
                            'print("rows", len(res), "last t", res["time"][-1])')
    (tmp_path / "dist").mkdir()
    shutil.copy(built_fmus["RollingTorus"].fmu, tmp_path / "dist" / "RollingTorus.fmu")
    (tmp_path / "first.py").write_text(script)
    proc = subprocess.run([sys.executable, "first.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert ("[ERROR] fmi2ExitInitializationMode: invalid configuration, the FMU will not "
            "step: r: value -0.2 must be >= 0") in proc.stdout, proc.stdout
    assert "last t 0.0" in proc.stdout  # nothing was simulated


def test_readme_stays_a_landing_page():
    """Short (the long text lives on the site), and it points into every guide page."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 120
    linked = set(re.findall(r"\]\((docs/[\w-]+\.md)\)", text))
    pages = {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")}
    # not linked: the site's own front page and the API reference (autodoc: site only)
    assert pages - linked == {"docs/index.md", "docs/api.md"}, pages - linked
    assert "torus-fmu docs" in text


def _relative_links(markdown: str) -> list[str]:
    """Targets of Markdown links and images and of HTML src/href that are not URLs."""
    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", markdown)
    targets += re.findall(r'(?:src|href)="([^"]+)"', markdown)
    return [t for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:|#", t)]


def test_relative_links_of_the_readme_point_to_files():
    """Every relative link and picture of the README resolves in the repository (as on
    GitHub, relative to the README)."""
    links = _relative_links((ROOT / "README.md").read_text())
    assert len(links) >= 10, links
    missing = [t for t in links if not (ROOT / t.split("#", 1)[0]).exists()]
    assert not missing, missing


def test_relative_link_check_sees_a_broken_link():
    assert _relative_links("[a](docs/nope.md) ![b](x.png) [c](https://x.org) [d](#top) "
                           '<img src="y.gif">') == ["docs/nope.md", "x.png", "y.gif"]


def _table_shape_errors(markdown: str) -> list[str]:
    """Rows of Markdown tables (outside code fences) whose cell count differs from their
    header's: an unescaped bar inside a cell, such as |phi|, splits it."""
    errors, lines, fence = [], markdown.split("\n"), False
    bars = re.compile(r"(?<!\\)\|")
    for i, line in enumerate(lines):
        if line.lstrip().startswith("```"):
            fence = not fence
        if fence or not line.startswith("|") or i + 1 >= len(lines):
            continue
        if not re.fullmatch(r"\|[-:| ]+\|", lines[i + 1]) or (i and lines[i - 1].startswith("|")):
            continue
        n, j = len(bars.findall(line)), i + 2
        while j < len(lines) and lines[j].startswith("|"):
            if len(bars.findall(lines[j])) != n:
                errors.append(lines[j][:80])
            j += 1
    return errors


def test_every_markdown_table_row_has_the_cells_of_its_header():
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        assert not _table_shape_errors(page.read_text()), page
    assert _table_shape_errors("| a | b |\n|---|---|\n| \\|x\\| | y |\n| |x| | y |\n") == [
        "| |x| | y |"]


def _cell_start(value: str | None) -> str:
    return "" if value is None else value


def test_docs_interface_tables_match_the_built_fmus(built_fmus):
    """The site's interface tables (generated from the Var declarations by
    docs/_ext/torus_docs.py) say what the built modelDescription.xml says, variable by
    variable: causality, unit, start value and description."""
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    try:
        from torus_docs import variable_rows
    finally:
        sys.path.remove(str(ROOT / "docs" / "_ext"))
    for name, result in built_fmus.items():
        md = read_model_description(str(result.fmu))
        rows = {row[0]: row for row in variable_rows(name)}
        assert list(rows) == [v.name for v in md.modelVariables], name
        for v in md.modelVariables:
            _, causality, unit, start, description = rows[v.name]
            expected_unit = v.unit or (v.declaredType.unit if v.declaredType else "") or ""
            assert (causality, unit) == (v.causality, expected_unit), (name, rows[v.name])
            if v.type == "Real" and v.start is not None and start:
                assert float(start) == float(v.start), (name, rows[v.name], v.start)
            else:
                assert start == _cell_start(v.start), (name, rows[v.name], v.start)
            assert description == (v.description or ""), (name, rows[v.name])


def test_stability_picture_is_committed():
    assert (ROOT / "docs" / "stability_chart.png").stat().st_size > 20_000


def test_ruff_is_clean():
    """The lint configuration in pyproject.toml holds for the whole repository."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
