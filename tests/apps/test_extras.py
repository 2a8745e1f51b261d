"""A capability behind an extra that is not installed says so in one line, with the line that
installs it, and exit status 2 -- before any work (``animate``, ``scenario --animate/--html``,
``bench``, ``sweep``, ``docs``).

The extras are installed here (the ``test`` extra pulls them all); each case runs the command
in a subprocess in which the extra's modules cannot be imported (``sys.modules[name] = None``
in a ``sitecustomize`` on ``PYTHONPATH``: what ``import`` and ``importlib.util.find_spec`` then
see is what they see without the package).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from torus_fmu.apps.cli.arguments import EXTRAS

BLOCKER = """import os, sys
for name in os.environ.get("TORUS_TEST_BLOCK", "").split(","):
    if name:
        sys.modules[name] = None
"""


def run_without(modules: tuple[str, ...], *args: str, cwd, prog=("-m", "torus_fmu.apps.cli.main")):
    site = cwd / "_blocker"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ, PYTHONPATH=str(site), TORUS_TEST_BLOCK=",".join(modules))
    return subprocess.run([sys.executable, *prog, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_blocker_hides_a_module(tmp_path):
    res = run_without(("plotly",), "-c", "import importlib.util as u, sys; "
                      "sys.exit(u.find_spec('plotly') is None and 7)", cwd=tmp_path, prog=())
    assert res.returncode == 7, res.stderr


@pytest.mark.parametrize("extra, args, what", [
    ("viewer", ("animate", "run.csv"), "the MP4 needs imageio_ffmpeg"),
    ("viewer", ("animate", "run.csv", "--gif"), "the GIF needs imageio_ffmpeg"),
    ("viewer", ("animate", "run.csv", "--html"), "the HTML viewer needs plotly"),
    ("viewer", ("scenario", "free_rolling", "--animate"), "the MP4 needs imageio_ffmpeg"),
    ("viewer", ("scenario", "free_rolling", "--html"), "the HTML viewer needs plotly"),
    ("viewer", ("bench", "--only", "viewer"), "the bench section(s) viewer need the viewer"),
    ("sweep", ("bench",), "the bench section(s) sweep need the sweep extra"),
    ("sweep", ("sweep", "basin", "--size", "tiny"), "sweeps need pandas, pyarrow, distributed"),
    ("docs", ("docs",), "the documentation build needs sphinx"),
    ("plan", ("plan", "roll-in"), "planning needs casadi"),
])
def test_a_missing_extra_is_one_line_naming_its_install(tmp_path, extra, args, what):
    res = run_without(EXTRAS[extra], *args, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert what in lines[0]
    assert lines[0].endswith(f"[{extra}]'") or f"[{extra}]' (or run" in lines[0], lines[0]
    assert "pip install -e '" in lines[0]  # a clone: the editable install of it


def test_install_line_names_the_clone_or_the_distribution(tmp_path, monkeypatch):
    from torus_fmu.apps.cli import arguments

    root = arguments.Path(arguments.__file__).resolve().parents[3]
    monkeypatch.chdir(root)
    assert arguments.install_line("viewer") == "pip install -e '.[viewer]'"
    monkeypatch.chdir(tmp_path)
    assert arguments.install_line("viewer") == f"pip install -e '{root}[viewer]'"
