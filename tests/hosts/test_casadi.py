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


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_casadi_evaluates_the_controller_as_set_continuous_states_does(fmus, tmp_path,
                                                                       version):
    """The native SteeringController's law through CasADi (its filter and integrator
    states set by value reference) equals, bit for bit, its derivatives through fmpy's
    SetContinuousStates at the same states and inputs."""
    if CA.why_no_casadi():
        pytest.skip(CA.why_no_casadi())
    import ctypes

    import casadi as ca
    import numpy as np
    from fmpy import instantiate_fmu

    from torus_fmu.cosim.fmi_driver import extracted

    path = fmus(version, "SteeringController")
    unzip, md = extracted(path)
    dae = ca.DaeBuilder("controller", str(unzip))
    f = dae.create("f", ["x", "u"], ["ode"])
    inputs = {"phi": 0.12, "phi_dot": 0.01, "theta_dot": -9.0, "psi_dot": 0.5, "speed": 3.0,
              "phi_ref": 0.15, "speed_ref": 3.0}
    assert [str(u) for u in dae.u()] == list(inputs)
    x = [0.1, 0.02, -0.01, 2.9, 0.1, 0.0, 0.01, -0.02]
    got = np.array(f(x, list(inputs.values()))).ravel()
    fmu = instantiate_fmu(unzip, md, fmi_type="ModelExchange")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        if version == "fmi2":
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        if version == "fmi2":
            fmu.enterEventMode()
            fmu.newDiscreteStates()
        else:
            fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        (fmu.setReal if version == "fmi2" else fmu.setFloat64)(
            [vr[n] for n in inputs], list(inputs.values()))
        fmu.setContinuousStates((ctypes.c_double * 8)(*x), 8)
        dx = (ctypes.c_double * 8)()
        (fmu.getDerivatives if version == "fmi2" else fmu.getContinuousStateDerivatives)(dx, 8)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    assert got.tolist() == list(dx)
