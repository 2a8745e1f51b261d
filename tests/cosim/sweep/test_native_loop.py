"""The C loop of ``--native`` sweeps (torus_fmu.cosim.native_loop) against the Python master.

Both run the same native FMUs (``DIST/native/fmi2``); the C loop makes the master's FMI
calls in the master's order, so every recorded value is the same to the last bit, and
the sweep metrics of hundreds of cases agree (to 1e-9 relative, as the issue asks: they
are in fact identical), falls included, at the same step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torus_fmu.cosim import Master, Unit
from torus_fmu.cosim.native_loop import LoopMaster, build_library
from torus_fmu.cosim.sweep import grid, product, sample
from torus_fmu.cosim.sweep.runtime import FMUSet, env_for
from torus_fmu.cosim.sweep.studies import flagship_turn, turn_recovery

MODELS = ("RollingTorus", "SteeringController")
RECORD = ["torus.phi", "torus.phi_dot", "torus.speed", "controller.tau_steer",
          "controller.tau_drive"]


@pytest.fixture(scope="module")
def native(fmu_dir):
    return fmu_dir / "native" / "fmi2"


@pytest.fixture(scope="module")
def library(fmu_dir):
    return build_library(fmu_dir)


def _units(native):
    return [Unit("torus", native / "RollingTorus.fmu"),
            Unit("controller", native / "SteeringController.fmu")]


def _start(kick_deg, rate_deg_s=0.0, **plant):
    op = flagship_turn()
    return {"torus": {"phi_start": op.phi + math.radians(kick_deg),
                      "phi_dot_start": math.radians(rate_deg_s),
                      "theta_dot_start": op.theta_dot, "psi_dot_start": op.psi_dot, **plant},
            "controller": {"phi_ref": op.phi, "speed_ref": op.speed}}


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_trajectories_are_the_masters_bit_for_bit(native, library, ordering):
    units = _units(native)
    with LoopMaster(units, "by_name", 0.005, library, ordering=ordering) as loop, \
            Master(units, "by_name", 0.005, ordering=ordering, reuse_instances=True,
                   strict=True) as master:
        for kick, rate, interval in [(1.0, 0.0, 1), (-12.0, 40.0, 3), (14.0, 70.0, 1),
                                     (30.0, 0.0, 2)]:
            sv = _start(kick, rate)
            a = loop.simulate(2.0, record=RECORD, start_values=sv, record_interval=interval)
            b = master.simulate(2.0, record=RECORD, start_values=sv, record_interval=interval)
            assert (a.status, a.steps, a.names) == (b.status, b.steps, b.names)
            for n in a.names:
                assert np.array_equal(a[n], b[n]), (kick, rate, n)
            if kick == 30.0:  # a fall: a Discard at the same step, said the same way
                assert a.status == "discard" and a.steps < 400
                assert a.message.split(". ")[0] == b.message.split(". ")[0]
                assert "the wheel fell over" in a.message


def test_a_failed_set_up_raises_and_the_next_run_is_unharmed(native, library):
    units = _units(native)
    with LoopMaster(units, "by_name", 0.005, library) as loop:
        first = loop.simulate(0.5, record=RECORD, start_values=_start(2.0))
        with pytest.raises(RuntimeError, match="phi_max"):
            loop.simulate(0.5, record=RECORD, start_values=_start(60.0))
        again = loop.simulate(0.5, record=RECORD, start_values=_start(2.0))
        assert all(np.array_equal(first[n], again[n]) for n in first.names)
        with pytest.raises(ValueError, match="controller.phi_ref"):
            loop.simulate(0.5, start_values={"torus": {}})
        with pytest.raises(TypeError, match="Real start values only"):
            loop.simulate(0.5, start_values={**_start(1.0), "torus": {"slip_ends_run": True}})


def test_hundreds_of_sweep_cases_give_the_masters_metrics(native, library):
    """200 cases of the basin and robustness kinds (kicks in roll, roll rate and speed;
    plant m, Ix, Iy, rho, r, castor), a dozen of them falls."""
    cases = grid(roll_kick_deg=[-16.0, -8.0, 0.0, 6.0, 15.0],
                 roll_rate_kick_deg_s=[-80.0, -30.0, 0.0, 40.0, 80.0],
                 speed_kick_rel=[-0.2, 0.0, 0.2])
    cases += product(sample(125, {"m_scale": (0.7, 1.3), "Ix_scale": (0.7, 1.3),
                                  "Iy_scale": (0.7, 1.3), "rho_scale": (0.7, 1.3),
                                  "r_scale": (0.7, 1.3), "castor_deg": (-5.0, 5.0)},
                            seed=3), [{"roll_kick_deg": 4.0}])
    files = FMUSet.from_dir(native, MODELS)
    python_env, loop_env = env_for(files), env_for(files.with_loop(library))
    assert loop_env is not python_env
    falls = 0
    for case in cases:
        a = turn_recovery(case, loop_env)        # 6 s at 5 ms, as the studies
        b = turn_recovery(case, python_env)
        assert a.keys() == b.keys()
        for k, va in a.items():
            vb = b[k]
            if isinstance(va, float) and math.isfinite(va):
                assert va == pytest.approx(vb, rel=1e-9, abs=1e-12), (case, k)
            elif isinstance(va, float) and math.isnan(va):
                assert math.isnan(vb), (case, k)
            else:
                assert va == vb, (case, k)
        falls += a["fell"]
    assert type(next(iter(loop_env._masters.values()))).__name__ == "LoopMaster"
    assert 8 <= falls <= len(cases) - 100, falls
