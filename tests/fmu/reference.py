"""Reference runs of the physics core and FMU runs with the same piecewise-constant inputs."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from torus_fmu import paper_wheel

from .helpers import STATE_NAMES, open_fmu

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
    """States at ``times`` (sorted, from 0) by scipy's DOP853, restarted at each input change."""
    rhs = paper_wheel().make_rhs()
    y = np.array([(y0 or Y0).get(n, 0.0) for n in STATE_NAMES], dtype=float)
    times = np.asarray(times, dtype=float)
    out = {}
    if times[0] == 0.0:
        out[0] = y.copy()
    n_seg = int(round(times[-1] / SEGMENT))
    for k in range(n_seg):
        t0, t1 = k * SEGMENT, (k + 1) * SEGMENT
        u = inputs(t0 + 0.5 * SEGMENT)
        idx = [i for i, tt in enumerate(times) if t0 < tt <= t1 + 1e-12]
        t_eval = sorted({min(times[i], t1) for i in idx} | {t1})
        sol = solve_ivp(lambda _t, yy, u=u: rhs(list(yy), *u), (t0, t1), y, method="DOP853",
                        rtol=rtol, atol=atol, t_eval=t_eval)
        assert sol.success, sol.message
        for i in idx:
            out[i] = sol.y[:, t_eval.index(min(times[i], t1))].copy()
        y = sol.y[:, -1].copy()
    return np.array([out[i] for i in range(len(times))])


def run_fmu_lowlevel(fmu, step: float, duration: float = DURATION, y0=None,
                     inputs=manoeuvre_inputs, experiment_tolerance=None,
                     **params) -> tuple[np.ndarray, list]:
    """Run the FMU through FMU2Slave with the inputs held over each step; states per point."""
    inst = open_fmu(fmu)
    try:
        start = dict(y0 or Y0)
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
