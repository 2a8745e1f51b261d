"""The repository as a newcomer meets it: README commands, CI script, documentation."""

from __future__ import annotations

import re
from pathlib import Path

from fmpy import read_model_description

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", quick)


def test_quick_start_has_exactly_two_commands():
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert "torus-fmu demo" in cmds[0]
    assert "pytest" in cmds[1] and ".[test]" in cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text()
    assert _readme_commands()[1] in ci.splitlines()


def test_readme_interface_table_lists_every_fmu_variable(built_fmus):
    text = (ROOT / "README.md").read_text()
    for name, result in built_fmus.items():
        md = read_model_description(str(result.fmu))
        section = text.split(f"#### {name}", 1)[1].split("\n#### ", 1)[0]
        for v in md.modelVariables:
            row = next((line for line in section.splitlines()
                        if line.startswith(f"| `{v.name}` |")), None)
            assert row is not None, f"{name}.{v.name} missing from the README table"
            cells = [c.strip() for c in row.strip("|").split(" | ")]
            unit = v.unit or (v.declaredType.unit if v.declaredType else "") or ""
            assert cells[1] == v.causality and cells[2] == unit, row
            start = "" if v.start is None else str(v.start)
            assert cells[3] == start, (row, start)
            assert cells[4] == (v.description or "").replace("|", "\\|"), row


def test_stability_picture_is_committed():
    assert (ROOT / "docs" / "stability_chart.png").stat().st_size > 20_000


def test_ruff_is_clean():
    """The lint configuration in pyproject.toml holds for the whole repository."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
