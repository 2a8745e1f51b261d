"""The FMUs in the Reference-FMUs' simulator fmusim (v0.0.39), with an empty environment.

fmusim reads every variable it records through the getters, FMI 3.0's independent
variable ``time`` included. Every FMU kind simulates the turn in Co-Simulation and agrees
with the pythonfmu FMU driven by fmpy (<= 1e-9 rad: the same integrator and step); Model
Exchange (CVODE at 1e-10) agrees at the solver's tolerance; with FMI 3.0 early return the
fall ends the run at the event time.
"""

from __future__ import annotations

import numpy as np
import pytest

from .hosts import (
    ANGLES,
    FALL,
    FALL_STOP,
    TURN,
    TURN_STOP,
    core_error,
    core_fall_time,
    fmpy_run,
    fmusim,
    tool,
    why_no_tool,
)

pytestmark = pytest.mark.skipif(tool("fmusim") is None, reason=why_no_tool("fmusim"))


@pytest.fixture(scope="module")
def pythonfmu_turn(fmus):
    return fmpy_run(fmus("pythonfmu"), "cs", TURN, TURN_STOP)


def _largest_difference(a, b) -> float:
    n = min(len(a.data["time"]), len(b.data["time"]))
    assert n == len(b.data["time"]) and np.allclose(a.data["time"][:n], b.data["time"][:n])
    return max(float(np.max(np.abs(a.data[k][:n] - b.data[k][:n]))) for k in ANGLES)


@pytest.mark.parametrize("kind", ["pythonfmu", "fmi2", "fmi3"])
def test_cs_agrees_with_the_pythonfmu_fmu(fmus, pythonfmu_turn, kind, tmp_path):
    run = fmusim(fmus(kind), "cs", TURN, TURN_STOP, tmp_path)
    assert run.returncode == 0, run.log[-2000:]
    assert run.data["time"][-1] == pytest.approx(TURN_STOP)
    assert _largest_difference(run, pythonfmu_turn) <= 1e-9
    assert core_error(run, TURN, TURN_STOP) <= 1e-6


@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_me_cvode_agrees_at_the_solver_tolerance(fmus, pythonfmu_turn, kind, tmp_path):
    run = fmusim(fmus(kind), "me", TURN, TURN_STOP, tmp_path)
    assert run.returncode == 0, run.log[-2000:]
    assert _largest_difference(run, pythonfmu_turn) <= 1e-6


def test_fmi3_early_return_at_the_fall(fmus, tmp_path):
    """The step that meets |phi| = phi_max returns early at the event time (fmusim ends
    the run there, exit 0); CVODE's Model Exchange run ends at the same time."""
    fmu = fmus("fmi3")
    cs = fmusim(fmu, "cs", FALL, FALL_STOP, tmp_path, extra=("--early-return-allowed",))
    assert cs.returncode == 0, cs.log[-2000:]
    t_fall = cs.data["time"][-1]
    assert abs(cs.data["phi"][-1]) == pytest.approx(1.2, abs=1e-9)
    assert t_fall == pytest.approx(core_fall_time(), abs=1e-6)
    me = fmusim(fmu, "me", FALL, FALL_STOP, tmp_path)
    assert me.returncode == 0, me.log[-2000:]
    assert me.data["time"][-1] == pytest.approx(t_fall, abs=1e-6)


def test_fmi3_time_is_recorded(fmus, tmp_path):
    """``--output-variable time`` reads the independent variable through fmi3GetFloat64."""
    fmu = fmus("fmi3")
    run = fmusim(fmu, "cs", TURN, 0.5, tmp_path, extra=(
        "--output-variable", "time", "--output-variable", "phi", "--log-fmi-calls"))
    assert run.returncode == 0, run.log[-2000:]
    assert "[Error]" not in run.log and "-> Error" not in run.log
    assert "fmi3GetFloat64(valueReferences={53" in run.log
    assert run.data["time"][-1] == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
def test_fmi3_defaults_of_both_models_simulate(fmus, name, tmp_path):
    for kind in ("cs", "me"):
        run = fmusim(fmus("fmi3", name), kind, {}, 1.0, tmp_path)
        assert run.returncode == 0, run.log[-2000:]
        assert run.data["time"][-1] == pytest.approx(1.0)
