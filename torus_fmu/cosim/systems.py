"""The project's FMU systems: the RollingTorus alone, and RollingTorus + SteeringController
in closed loop, as co-simulation units; the green-branch steady turn they start from.

Shared by the scenarios and the benchmark (one place builds the closed loop).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

from . import CoSimResult, Master, Unit, connect_by_name, find_fmu

__all__ = [
    "CONTROLLER",
    "FLAGSHIP_TURN",
    "TORUS",
    "FLAGSHIP_KICK_DEG",
    "closed_loop",
    "controller_unit",
    "flagship_units",
    "green_turn",
    "run",
    "torus_unit",
]

#: unit names of the two FMUs in a system
TORUS = "torus"
CONTROLLER = "controller"

#: (phi, theta_dot) of the flagship's unstable steady turn: 18 deg, 135 deg/s forward
FLAGSHIP_TURN = (math.radians(18.0), -math.radians(135.0))
#: the flagship's roll disturbance (deg): the wheel starts this far from the turn's roll
FLAGSHIP_KICK_DEG = 1.0


def torus_unit(fmu_dir: str | os.PathLike, **start: float) -> Unit:
    """The RollingTorus instance ``torus`` with start values (initial state, parameters)."""
    return Unit(TORUS, find_fmu(fmu_dir, "RollingTorus"), dict(start))


def controller_unit(fmu_dir: str | os.PathLike, **start: float) -> Unit:
    """The SteeringController instance ``controller`` with start values (e.g. references)."""
    return Unit(CONTROLLER, find_fmu(fmu_dir, "SteeringController"), dict(start))


def flagship_units(fmu_dir: str | os.PathLike, kick_deg: float = FLAGSHIP_KICK_DEG
                   ) -> tuple[Unit, Unit]:
    """The flagship system's units: the torus in the turn of :data:`FLAGSHIP_TURN` with
    the roll kicked by ``kick_deg`` (initial state as ``*_start`` parameters), and the
    controller with the turn as its constant references (the scenario, the SSP file and
    the benchmarks run this one system)."""
    phi, theta_dot = FLAGSHIP_TURN
    op = green_turn(phi, theta_dot)
    torus = torus_unit(fmu_dir, phi_start=phi + math.radians(kick_deg),
                       theta_dot_start=theta_dot, psi_dot_start=op["psi_dot"])
    return torus, controller_unit(fmu_dir, phi_ref=phi, speed_ref=op["speed"])


def closed_loop(torus: Unit, controller: Unit) -> list[tuple[str, str]]:
    """Connections by name in both directions: torus outputs -> controller inputs of the
    same name, the controller's tau_* -> the torus."""
    return connect_by_name(torus, controller)


def run(units: Sequence[Unit], connections: Sequence[tuple[str, str]], stop_time: float,
        step_size: float, ordering: str = "gauss-seidel",
        inputs: Mapping[str, Any] | None = None, record: Sequence[str] | None = None,
        record_interval: int = 1) -> CoSimResult:
    """One master run (FMUs extracted, simulated, cleaned up)."""
    with Master(units, connections, step_size, ordering=ordering) as m:
        return m.simulate(stop_time, inputs=inputs, record=record,
                          record_interval=record_interval)


def green_turn(phi: float, theta_dot: float) -> dict[str, float]:
    """The paper's wheel in the green-branch steady turn (10) at ``(phi, theta_dot)``: yaw
    rate, forward speed and the largest real part of the linearization's eigenvalues."""
    import numpy as np

    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis
    from torus_fmu.core import steady

    model = paper_wheel()
    psid, _ = steady.steady_yaw_rates(model, phi, theta_dot)
    ev = analysis.equilibrium_eigenvalues(model, phi, theta_dot, psid)
    return {"psi_dot": psid, "speed": model.speed(phi, theta_dot, psid),
            "lambda": float(np.max(ev.real))}
