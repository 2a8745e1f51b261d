"""torus_fmu.plan.symbolic: the physics core traced with CasADi equals the core in floats."""

from __future__ import annotations

import math

import numpy as np
import pytest
from by_name import assert_close_by_name

from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.plan import FORCES, symbolic_model
from torus_fmu.plan.model import core_model


def _random_state(rng) -> list[float]:
    x = rng.uniform(-1.0, 1.0, len(STATE_NAMES))
    x[0] = rng.uniform(-1.2, 1.2)            # roll, within phi_max
    x[STATE_NAMES.index("theta_dot")] = rng.uniform(-20.0, 20.0)
    return x.tolist()


@pytest.mark.parametrize("castor", [0.0, 0.3])
def test_the_traced_model_is_the_core(rng, seed, castor):
    """ode(x, u) and the contact force of the trace equal the core's floats over random
    states, torques and wheels (the standard torus)."""
    params = {"castor_angle": castor, "r": rng.uniform(0.3, 0.8), "rho": rng.uniform(0.02, 0.2)}
    model = symbolic_model(params)
    core = core_model(params)
    rhs = core.make_rhs()
    names = [f"der({n})" for n in STATE_NAMES] + list(FORCES)
    got, want, cases = [], [], []
    for _ in range(200):
        x, u = _random_state(rng), rng.uniform(-5.0, 5.0, 2).tolist()
        out = core.outputs(x, *u)
        got.append(np.concatenate([np.asarray(model.ode(x, u)).ravel(),
                                   np.asarray(model.forces(x, u)).ravel()]))
        want.append(list(rhs(x, *u)) + [out[n] for n in FORCES])
        cases.append((x, u))
    assert_close_by_name(got, want, names, rtol=1e-12, atol=1e-12, seed=seed,
                         case=lambda i: f"x = {cases[i][0]}, u = {cases[i][1]}")


def test_a_tabulated_profile_is_refused_with_the_way_out():
    with pytest.raises(ValueError, match="standard torus only.*plan through the FMU"):
        symbolic_model({"k2": 0.1})


def test_the_wheel_parameters_are_the_defaults_unless_given():
    from torus_fmu.core.defaults import MU_ROAD, PAPER_WHEEL

    m = symbolic_model({"mu_road": 0.4, "unknown": 3.0})
    assert m.parameters["mu_road"] == 0.4 and MU_ROAD != 0.4
    assert all(m.parameters[k] == v for k, v in PAPER_WHEEL.items())
    assert "unknown" not in m.parameters
    assert m.units["phi"] == "rad" and m.units["tau_drive"] == "N.m"
    assert math.isfinite(m.parameters["phi_max"])
