"""Reference runs of the physics core and FMU runs with the same piecewise-constant inputs."""

from __future__ import annotations

import math

import numpy as np

from torus_fmu import paper_wheel
from torus_fmu.analysis.reference import simulate
from torus_fmu.cosim.fmi_driver import STATE_NAMES, Slave

#: inputs change every SEGMENT seconds (a multiple of every communication step tested)
SEGMENT = 0.1
DURATION = 5.0
#: initial state (full state order of STATE_NAMES) of the driven manoeuvre
Y0 = {"phi": 0.05, "theta_dot": -10.0, "psi_dot": 0.1}


def manoeuvre_inputs(t: float) -> tuple[float, float]:
    """Piecewise constant on [k SEGMENT, (k+1) SEGMENT): drive and steer torques (N m)."""
    k = math.floor(t / SEGMENT + 1e-9)
    tk = k * SEGMENT
    return (2.0 * math.sin(2.0 * math.pi * 0.4 * tk),
            0.6 * math.cos(2.0 * math.pi * 0.3 * tk) - 0.2)


def reference_states(times, rtol: float = 1e-12, atol: float = 1e-14, y0=None,
                     inputs=manoeuvre_inputs) -> np.ndarray:
    """States at ``times`` (sorted, from 0): :func:`torus_fmu.analysis.reference.simulate` (scipy
    DOP853, restarted at each input change) with the manoeuvre's piecewise-constant inputs."""
    times = np.asarray(times, dtype=float)
    y = [(y0 or Y0).get(n, 0.0) for n in STATE_NAMES]
    n_seg = int(round(times[-1] / SEGMENT))
    schedule = [(k * SEGMENT, inputs((k + 0.5) * SEGMENT)) for k in range(n_seg)]
    res = simulate(paper_wheel(), y, (0.0, float(times[-1])), u=schedule, rtol=rtol,
                   atol=atol, t_eval=times)
    assert np.allclose(res.t, times, rtol=0.0, atol=1e-12)
    return res.y.T.copy()


def run_fmu_lowlevel(fmu, step: float, duration: float = DURATION, y0=None,
                     inputs=manoeuvre_inputs, experiment_tolerance=None,
                     **params) -> tuple[np.ndarray, list]:
    """Run the FMU through FMU2Slave with the inputs held over each step; states per point."""
    inst = Slave(fmu)
    try:
        start = {f"{k}_start": v for k, v in (y0 or Y0).items()}
        start.update(params)
        inst.initialize(experiment_tolerance=experiment_tolerance, **start)
        n = int(round(duration / step))
        rows = [inst.state()]
        for k in range(n):
            t = k * step
            tau_dr, tau_st = inputs(t)
            inst.set(tau_drive=tau_dr, tau_steer=tau_st)
            inst.slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            rows.append(inst.state())
        return np.array(rows), inst.messages
    finally:
        inst.close()


def run_steps(inst, k0, n, inputs=manoeuvre_inputs, h=0.01):
    """n steps of h from communication point k0 * h; states and some outputs after each."""
    rows = []
    for k in range(k0, k0 + n):
        t = k * h
        tau_dr, tau_st = inputs(t)
        inst.set(tau_drive=tau_dr, tau_steer=tau_st)
        inst.slave.doStep(t, h)
        rows.append(inst.state() + inst.get("F_normal", "energy", "power"))
    return rows
