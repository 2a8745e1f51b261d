"""The recipes of the documentation pages that a user copies first, run verbatim.

(The co-simulation page's closed loop, its messages and the fmpy.ssp call are run in
``tests/cosim/test_flagship.py``; the README's first simulation in ``tests/test_project.py``.)
"""

from __future__ import annotations

import shutil

import pytest


@pytest.fixture
def in_a_checkout(built_fmus, tmp_path, monkeypatch):
    """A scratch folder with ``dist/`` holding the built FMUs, as after ``torus-fmu build``."""
    (tmp_path / "dist").mkdir()
    for name, result in built_fmus.items():
        shutil.copy(result.fmu, tmp_path / "dist" / f"{name}.fmu")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_fmpy_with_inputs(in_a_checkout, docs_block, capsys):
    """docs/cosim.md: a drive torque from t = 1 s speeds the leaned wheel up."""
    scope: dict = {}
    exec(docs_block("cosim.md", "fmpy-inputs"), scope)
    res = scope["res"]
    assert res["time"][-1] == pytest.approx(5.0)
    speed = res["speed"]
    assert speed[-1] > speed[100] + 0.1            # -1 N.m forward drive from 1 s on
    assert res["F_normal"][-1] > 0.0
    assert len(capsys.readouterr().out.split()) == 3


def test_fmpy_logger_shows_why_the_set_up_was_refused(in_a_checkout, docs_block, capsys):
    """docs/behaviour.md: logging on and a filtering logger print the FMU's reasons,
    as the comments under the block show."""
    scope: dict = {}
    exec(docs_block("behaviour.md", "fmpy-logger"), scope)
    out = capsys.readouterr().out
    assert "RollingTorus: fmi2SetReal: m = -14.7 refused: must be > 0; keeping 14.7" in out
    assert "m: value -14.7 must be > 0" in out
    assert scope["res"]["time"][-1] == 0.0          # nothing was simulated
