"""Fixtures of the viewer tests: result CSVs the project itself writes, made once.

* ``straight_csv``: ``torus-fmu simulate`` (bare columns), a nearly upright wheel rolling
  3 m/s for 2 s -- it travels far, so its drawn position must move along the track;
* ``turn_csv``: the flagship's closed loop (RollingTorus + SteeringController through the
  co-simulation master, qualified columns ``torus.phi`` ...) for 3 s at 18 deg of lean.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    return Path(built_fmus["RollingTorus"].fmu).parent


@pytest.fixture(scope="session")
def straight_csv(fmu_dir, tmp_path_factory) -> Path:
    from torus_fmu.apps.cli import main as cli

    out = tmp_path_factory.mktemp("straight")
    status = cli.main(["simulate", "--fmu", str(fmu_dir / "RollingTorus.fmu"), "--stop-time",
                       "2", "--step", "0.01", "--start", "theta_dot_start=-10", "--start",
                       "phi_start=2deg", "--start", "psi_start=30deg", "--out", str(out)])
    assert status == 0
    return out / "RollingTorus_simulate.csv"


@pytest.fixture(scope="session")
def turn_csv(fmu_dir, tmp_path_factory) -> Path:
    from scenarios import _common as C
    from scenarios import stabilized_turn as S

    out = tmp_path_factory.mktemp("turn")
    op = S.operating_point()
    torus = C.torus_unit(fmu_dir, phi_start=S.PHI + math.radians(1.0), theta_dot_start=S.THETA_DOT,
                         psi_dot_start=op["psi_dot"])
    ctrl = C.controller_unit(fmu_dir, phi_ref=S.PHI, speed_ref=op["speed"])
    res = C.run([torus, ctrl], C.closed_loop(torus, ctrl), 3.0, 0.01)
    assert res.ok
    return C.write_result(res, out, "turn", [torus, ctrl], 3.0, model="StabilizedTurn")
