"""The C model is a port of the Python core: right-hand side and every derived output
agree to 1e-12 (relative) over 10^4 random states and torques, every profile kind
(standard torus, thin disk, polynomial profile) and non-zero castor angles. The sample
is seeded (the ``seed`` fixture: printed, ``TORUS_FMU_TEST_SEED`` overrides it); a
failure names the output, the worst case and its state.

The C functions are reached the way a user reaches them: through the FMI 2.0 Model
Exchange interface of the native RollingTorus (fmi2SetContinuousStates, fmi2SetReal of
the torques, fmi2GetDerivatives, fmi2GetReal of the derived outputs)."""

from __future__ import annotations

from collections.abc import Callable
from ctypes import POINTER, c_double

import numpy as np
import pytest
from by_name import assert_close_by_name

from torus_fmu.core.dynamics import TorusModel, TorusParameters
from torus_fmu.core.profiles import profile_from_parameters
from torus_fmu.fmu.rolling_torus import DERIVED_OUTPUTS, START_PARAMETERS, STATE_OUTPUTS

from .helpers import OK, Native

N_PER_WHEEL = 2500
WHEELS = {
    "torus": dict(r=0.2, rho=0.1, castor_angle=0.25),
    "disk": dict(r=0.3, rho=0.0, m=5.0, Ix=0.1, Iy=0.2, castor_angle=-0.4),
    "polynomial": dict(r=0.2, rho=0.1, k2=0.6, k4=-0.2, castor_angle=0.1),
    "polynomial_heavy": dict(r=0.25, rho=0.05, k2=-0.3, k4=0.15, m=30.0, Ix=0.9, Iy=1.6,
                             g=3.7, castor_angle=0.6),
}


def _python_model(p: dict) -> TorusModel:
    full = dict(r=0.2, rho=0.1, m=14.7, Ix=0.38, Iy=0.64, g=9.81, castor_angle=0.0, k2=0.0,
                k4=0.0)
    full.update(p)
    prof = profile_from_parameters(full["r"], full["rho"], full["k2"], full["k4"])
    return TorusModel(TorusParameters(m=full["m"], Ix=full["Ix"], Iy=full["Iy"], g=full["g"],
                                      castor_angle=full["castor_angle"], profile=prof))


#: the box the random states are drawn from (symmetric about zero, STATE_OUTPUTS order)
STATE_BOX = np.array([1.19, 20, 20, 50, 50, 8, 30, 8])


def random_states(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states in :data:`STATE_BOX` and torques in [-25, 25] N.m."""
    ys = STATE_BOX * (2.0 * rng.random((n, 8)) - 1.0)
    return ys, rng.uniform(-25, 25, (n, 2))


def describe_case(ys, taus) -> Callable[[int], str]:
    """A failure's case: the state (by name) and the torques of sample ``k``."""
    def case(k: int) -> str:
        state = ", ".join(f"{n} = {v!r}" for n, v in zip(STATE_OUTPUTS, ys[k].tolist()))
        return f"{state}; tau_drive = {taus[k][0]!r}, tau_steer = {taus[k][1]!r}"
    return case


@pytest.mark.parametrize("wheel", list(WHEELS))
def test_rhs_and_outputs_match_python(native_fmu, wheel, rng, seed):
    params = WHEELS[wheel]
    model = _python_model(params)
    rhs = model.make_rhs()
    ys, taus = random_states(rng, N_PER_WHEEL)
    with Native(native_fmu("RollingTorus", 2), "ModelExchange", logging=False) as fmu:
        assert fmu.initialize(**params) == OK
        c_rhs = np.empty((N_PER_WHEEL, 8))
        c_out = np.empty((N_PER_WHEEL, len(DERIVED_OUTPUTS)))
        out_vrs = [fmu.vr[n] for n in DERIVED_OUTPUTS]
        tau_vrs = [fmu.vr["tau_drive"], fmu.vr["tau_steer"]]
        f = fmu.f
        x, dx = np.zeros(8), np.zeros(8)
        px, pdx = (a.ctypes.data_as(POINTER(c_double)) for a in (x, dx))
        for i in range(N_PER_WHEEL):
            f.setReal(tau_vrs, list(taus[i]))
            x[:] = ys[i]
            f.setContinuousStates(px, 8)
            f.getDerivatives(pdx, 8)
            c_rhs[i] = dx
            c_out[i] = f.getReal(out_vrs)
    py_rhs = np.array([rhs(list(y), *t) for y, t in zip(ys, taus)])
    py_out = np.array([[model.outputs(list(y), *t)[n] for n in DERIVED_OUTPUTS]
                       for y, t in zip(ys, taus)])
    case = describe_case(ys, taus)
    assert_close_by_name(c_rhs, py_rhs, [f"der({n})" for n in STATE_OUTPUTS], rtol=1e-12,
                         case=case, seed=seed, what="derivatives")
    assert_close_by_name(c_out, py_out, DERIVED_OUTPUTS, rtol=1e-12, case=case, seed=seed,
                         what="derived outputs")
    # the sample covers both signs of the normal load (mu_required = inf when <= 0)
    assert (py_out[:, DERIVED_OUTPUTS.index("F_normal")] > 0).any()


def test_state_outputs_are_the_states(native_fmu):
    """In Model Exchange the 8 continuous states are the outputs of STATE_OUTPUTS."""
    with Native(native_fmu("RollingTorus", 2), "ModelExchange", logging=False) as fmu:
        assert fmu.initialize(phi_start=0.1, theta_dot_start=-7.0) == OK
        x, back = np.linspace(0.1, 0.8, 8), np.zeros(8)
        fmu.f.getContinuousStates(back.ctypes.data_as(POINTER(c_double)), 8)
        assert back.tolist() == fmu.get(*START_PARAMETERS)  # the initial state
        assert back[0] == 0.1 and back[6] == -7.0
        fmu.f.setContinuousStates(x.ctypes.data_as(POINTER(c_double)), 8)
        assert fmu.get(*STATE_OUTPUTS) == x.tolist()
        fmu.f.getContinuousStates(back.ctypes.data_as(POINTER(c_double)), 8)
        assert back.tolist() == x.tolist()
