"""A second, independent FMI importer: OSP's libcosim (libcosimpy) runs the same trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from .reference import manoeuvre_inputs, run_fmu_lowlevel

libcosimpy = pytest.importorskip("libcosimpy")

from fmpy import read_model_description  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

from torus_fmu.cosim.fmi_driver import STATE_NAMES  # noqa: E402

STEP = 0.01
DURATION = 2.0
Y0 = {"phi": 0.05, "theta_dot": -10.0, "psi_dot": 0.1}


def _run_libcosim(fmu):
    log_output_level(CosimLogLevel.ERROR)
    vr = {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}
    execution = CosimExecution.from_step_size(int(round(STEP * 1e9)))
    slave = CosimLocalSlave(fmu_path=str(fmu), instance_name="torus")
    index = execution.add_local_slave(slave)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    for name, value in Y0.items():
        assert execution.real_initial_value(index, vr[name + "_start"], value)
    states = [vr[n] for n in STATE_NAMES]
    rows = []
    for k in range(int(round(DURATION / STEP))):
        tau_dr, tau_st = manoeuvre_inputs(k * STEP)
        manipulator.slave_real_values(index, [vr["tau_drive"], vr["tau_steer"]],
                                      [tau_dr, tau_st])
        assert execution.step()
        rows.append(observer.last_real_values(index, states))
    status = execution.status()
    assert status.current_time == int(round(DURATION * 1e9))
    execution.stop()
    return np.array(rows)


def test_libcosim_runs_the_same_trajectory_as_fmpy(torus_fmu):
    cosim = _run_libcosim(torus_fmu)
    fmpy_states, _ = run_fmu_lowlevel(torus_fmu, STEP, duration=DURATION, y0=Y0)
    assert cosim.shape == fmpy_states[1:].shape
    assert np.ptp(cosim[:, 0]) > 0.01  # the manoeuvre moves the wheel
    # libcosim counts time in integer nanoseconds: communication points differ by ~1 ulp
    assert np.max(np.abs(cosim - fmpy_states[1:])) <= 1e-12
