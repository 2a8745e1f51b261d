"""Every default is written once, in torus_fmu.core.defaults, and everything reads it from there."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from torus_fmu import paper_wheel
from torus_fmu.core import defaults
from torus_fmu.core.control_law import SteeringLaw
from torus_fmu.core.dynamics import TorusParameters
from torus_fmu.fmu.rolling_torus import RollingTorus
from torus_fmu.fmu.steering_controller import SteeringController

PACKAGE = Path(defaults.__file__).resolve().parent


def _starts(cls) -> dict[str, float]:
    return {v.name: v.start for v in cls.VARIABLES}


def test_physics_defaults_are_the_paper_wheel():
    p = TorusParameters()
    assert {"m": p.m, "Ix": p.Ix, "Iy": p.Iy, "g": p.g, "castor_angle": p.castor_angle,
            "r": p.profile.r, "rho": p.profile.rho} == dict(defaults.PAPER_WHEEL)
    q = paper_wheel().params
    assert (q.profile.r, q.profile.rho, q.m) == (defaults.PAPER_WHEEL["r"],
                                                 defaults.PAPER_WHEEL["rho"],
                                                 defaults.PAPER_WHEEL["m"])


@pytest.mark.parametrize("cls", [RollingTorus, SteeringController])
def test_both_fmus_start_from_the_same_wheel(cls):
    starts = _starts(cls)
    for name, value in defaults.PAPER_WHEEL.items():
        assert starts[name] == value, name


def test_rolling_torus_defaults():
    s = _starts(RollingTorus)
    assert (s["k2"], s["k4"]) == (defaults.K2, defaults.K4)
    assert (s["tolerance"], s["max_step"], s["phi_max"]) == (
        defaults.TOLERANCE, defaults.MAX_STEP, defaults.PHI_MAX)
    assert s["theta_dot"] == defaults.THETA_DOT_START
    assert (s["phi"], s["phi_dot"], s["psi_dot"]) == (0.0, 0.0, 0.0)


def test_default_start_speed_is_the_physics_speed():
    """SPEED_START (the controller's default references and measurement) is the forward
    speed (7) of the RollingTorus default start."""
    v = paper_wheel().speed(0.0, defaults.THETA_DOT_START, 0.0)
    assert v == pytest.approx(defaults.SPEED_START, rel=1e-14)
    s = _starts(SteeringController)
    assert s["theta_dot"] == defaults.THETA_DOT_START
    assert s["speed"] == s["speed_ref"] == defaults.SPEED_START


def test_controller_defaults_agree_between_fmu_and_law():
    s = _starts(SteeringController)
    law = inspect.signature(SteeringLaw).parameters
    assert s["roll_ref_omega"] == law["roll_omega"].default == defaults.ROLL_OMEGA
    assert s["speed_ref_omega"] == law["speed_omega"].default == defaults.SPEED_OMEGA
    assert (s["tau_steer_max"], s["tau_drive_max"]) == (defaults.TAU_STEER_MAX,
                                                        defaults.TAU_DRIVE_MAX)


def test_no_module_types_the_paper_wheel_again():
    """The wheel's numbers appear as constants only in torus_fmu/core/defaults.py."""
    wheel = {defaults.PAPER_WHEEL[k] for k in ("m", "Ix", "Iy", "g")}
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "defaults.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and type(node.value) is float \
                    and node.value in wheel:
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: {node.value!r}")
    assert not found
