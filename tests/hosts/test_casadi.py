"""CasADi drives the native Model Exchange FMUs (issue 33): ``casadi.DaeBuilder`` loads
the FMI 2.0 and 3.0 RollingTorus (the eight states and two torques recognised), its
``f(x, u)`` is the physics core's right-hand side and its Jacobian, from the FMU's
directional derivatives, the core's Jacobian of (6) and the central differences of
``f`` (tests/hosts/casadi_host.py; the compatibility matrix's CasADi column)."""

from __future__ import annotations

import pytest

from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS

from . import casadi_host as CA


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_casadi_evaluates_the_model_exchange_fmu(fmus, tmp_path, version):
    if CA.why_no_casadi():
        pytest.skip(CA.why_no_casadi())
    c = CA.check_me(fmus(version), tmp_path)
    assert c.states == list(STATE_OUTPUTS)
    assert c.inputs == ["tau_drive", "tau_steer"]
    assert c.f_error <= 1e-12, c       # the C port and the core: the same operations
    assert c.jac_core <= 1e-9, c       # the core's Richardson differences: O(h^4)
    assert c.jac_fd <= 1e-8, c         # central differences at h = 1e-6: O(h^2) + eps/h
