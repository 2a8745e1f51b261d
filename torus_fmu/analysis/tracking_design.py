"""Design of the manoeuvre-tracking controller: a time-varying LQR along a plan.

A plan (``torus-fmu plan``: the states of (6), (7) at the points of a time grid and the
torques held over its intervals) is resampled on a fine grid
(:data:`~torus_fmu.core.defaults.TRACKING_RESOLUTION`): between two plan points the
state is the cubic Hermite polynomial with the slopes of the model at both ends with the
interval's torque (the planned motion is a solution of the held-torque dynamics). Along
it the tracked states' dynamics are linearized, ``A(t) = df/dx``, ``B(t) = df/du``:
the reduced system (6) by the core's Jacobians (:func:`torus_fmu.analysis.stability.
jacobians`, Richardson central differences of ``TorusModel.rhs4``), the pose rows
(heading and the kinematics (7), whose lateral velocity has the roll rate's term
``c3 phi_dot``) by the same Richardson differences of the core's full right-hand side
``TorusModel.make_rhs`` (the pose does not act on (6): ``B`` has no pose rows, the
columns of the pose in the rows of (6) are zero). The Riccati differential
equation

    -P' = A^T P + P A - P B R^-1 B^T P + Q,    P(T) = P_T

is integrated backwards (scipy's LSODA: stiff where the gains are high) over each interval
of the plan's held torque, ``A``, ``B`` linear between the fine grid's points,
``K(t) = R^-1 B^T P(t)``; ``P_T`` is
the algebraic Riccati solution at the plan's end (the steady turn's LQR: the gain runs on
into the handover without a jump), or ``Q`` where that has none. Weights by Bryson's rule
(:data:`~torus_fmu.core.defaults.TRACKING_WEIGHTS`: the largest acceptable deviation of
each state and torque).

The result, :func:`design_tracking`, is the JSON object of
:data:`torus_fmu.core.tracking_law.PLAN_FORMAT` the ManoeuvreController FMU carries.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.integrate
import scipy.linalg

from torus_fmu.core.defaults import PAPER_WHEEL, TRACKING_RESOLUTION, TRACKING_WEIGHTS
from torus_fmu.core.dynamics import STATE_NAMES, TorusModel, TorusParameters
from torus_fmu.core.profiles import StandardTorus
from torus_fmu.core.tracking_law import PLAN_FORMAT, REDUCED, TrackingPlan

from .stability import jacobians

__all__ = ["design_tracking", "linearize_along", "tracked_states", "wheel_model"]


def wheel_model(wheel: Mapping[str, float] | None = None) -> TorusModel:
    """The core's model of a standard-torus wheel (names as the FMU parameters)."""
    p = {**PAPER_WHEEL, **(wheel or {})}
    return TorusModel(TorusParameters(m=p["m"], Ix=p["Ix"], Iy=p["Iy"], g=p["g"],
                                      castor_angle=p["castor_angle"],
                                      profile=StandardTorus(p["r"], p["rho"])))


def tracked_states(fixed: Sequence[str] = ()) -> tuple[str, ...]:
    """The states a tracking law feeds back: the four of (6), and of the pose those the
    plan fixes (``fixed``: the names of the problem's final conditions), the heading with
    a position."""
    pose = [s for s in ("psi", "x", "y") if s in fixed]
    if ("x" in pose or "y" in pose) and "psi" not in pose:
        pose.insert(0, "psi")
    return (*REDUCED, *pose)


def linearize_along(model: TorusModel, y: Sequence[float], u: Sequence[float],
                    tracked: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the tracked states at the full state ``y`` (STATE_NAMES order) with
    the torques ``u = (tau_drive, tau_steer)``."""
    idx = {s: STATE_NAMES.index(s) for s in STATE_NAMES}
    x4 = tuple(float(y[idx[s]]) for s in REDUCED)
    a4, b4 = jacobians(model, x4, (float(u[0]), float(u[1])))
    n = len(tracked)
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    A[:4, :4] = a4
    B[:4, :] = b4
    pose = tracked[4:]
    if pose:
        # the pose rows (7): Richardson central differences of the core's full right-hand
        # side, as core.steady.jacobians does for (6)
        rhs = model.make_rhs()
        rows = [idx[s] for s in pose]
        y0 = [float(v) for v in y]
        for j, s in enumerate(tracked):
            h = 1e-3 * max(1.0, abs(y0[idx[s]]))

            def at(d: float, s: str = s) -> np.ndarray:
                z = list(y0)
                z[idx[s]] += d
                f = rhs(z, float(u[0]), float(u[1]))
                return np.array([f[r] for r in rows])

            A[4:, j] = (4.0 * (at(0.5 * h) - at(-0.5 * h)) / h
                        - (at(h) - at(-h)) / (2 * h)) / 3.0
    return A, B


def _hermite(y0: np.ndarray, y1: np.ndarray, f0: np.ndarray, f1: np.ndarray, h: float,
             s: float) -> np.ndarray:
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * f0
            + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * f1)


def _resample(model: TorusModel, times: np.ndarray, states: np.ndarray, torques: np.ndarray,
              resolution: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plan on a grid of about ``resolution`` (every plan interval cut into equal
    pieces), the states by cubic Hermite interpolation, the torques held."""
    rhs = model.make_rhs()
    t_out, x_out, u_out = [times[0]], [states[0]], []
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        m = max(1, math.ceil(h / resolution - 1e-9))
        u = torques[k]
        f0 = np.array(rhs(list(states[k]), u[0], u[1]))
        f1 = np.array(rhs(list(states[k + 1]), u[0], u[1]))
        for i in range(1, m + 1):
            t_out.append(times[k] + h * i / m if i < m else times[k + 1])
            x_out.append(states[k + 1] if i == m else
                         _hermite(states[k], states[k + 1], f0, f1, h, i / m))
            u_out.append(u)
    return np.array(t_out), np.array(x_out), np.array(u_out)


def _riccati(model: TorusModel, times: np.ndarray, states: np.ndarray, torques: np.ndarray,
             tracked: Sequence[str], Q: np.ndarray, R: np.ndarray
             ) -> tuple[np.ndarray, str]:
    """``K`` (n, 2, nt) at the fine grid, the Riccati equation integrated backwards by
    scipy's LSODA (stiff where the gains are high: a fixed 5 ms RK4 step diverged for
    deviations of 0.25 deg in roll and 1 deg/s in pitch rate), interval of constant torque
    by interval, ``A``, ``B`` linear between the fine grid's points; the terminal
    condition's kind."""
    Rinv = np.linalg.inv(R)
    n, m = len(times), len(tracked)
    A_T, B_T = linearize_along(model, states[-1], torques[-1], tracked)
    try:
        P = scipy.linalg.solve_continuous_are(A_T, B_T, Q, R)
        terminal = "the algebraic Riccati solution at the plan's end"
        if not np.all(np.isfinite(P)):
            raise np.linalg.LinAlgError("not finite")
    except (np.linalg.LinAlgError, ValueError):
        P = Q.copy()
        terminal = "Q (the plan's end has no algebraic Riccati solution)"
    K = np.zeros((n, 2, m))
    K[-1] = Rinv @ B_T.T @ P
    # the segments of constant torque (the plan's intervals): [start, end] fine indices
    ends = [k for k in range(1, n - 1) if not np.array_equal(torques[k], torques[k - 1])]
    bounds = [0, *ends, n - 1]
    scale = max(1.0, float(np.max(np.abs(P))))
    for a, b in reversed(list(zip(bounds[:-1], bounds[1:]))):
        u = torques[a]
        ts = times[a:b + 1]
        AB = [linearize_along(model, states[k], u, tracked) for k in range(a, b + 1)]
        As = np.array([x[0] for x in AB])
        Bs = np.array([x[1] for x in AB])

        def rhs(t: float, p: np.ndarray, ts=ts, As=As, Bs=Bs) -> np.ndarray:
            j = min(max(int(np.searchsorted(ts, t, side="right")) - 1, 0), len(ts) - 2)
            w = (t - ts[j]) / (ts[j + 1] - ts[j])
            A = (1.0 - w) * As[j] + w * As[j + 1]
            B = (1.0 - w) * Bs[j] + w * Bs[j + 1]
            P = p.reshape(m, m)
            PB = P @ B
            return -(A.T @ P + P @ A - PB @ Rinv @ PB.T + Q).ravel()

        sol = scipy.integrate.solve_ivp(rhs, (ts[-1], ts[0]), P.ravel(), method="LSODA",
                                        t_eval=ts[::-1], rtol=1e-9, atol=1e-9 * scale)
        if not sol.success or not np.all(np.isfinite(sol.y)):
            raise ValueError(f"the Riccati equation could not be integrated over "
                             f"[{ts[0]:g}, {ts[-1]:g}] s: {sol.message}")
        for i, k in enumerate(range(b, a - 1, -1)):
            Pk = sol.y[:, i].reshape(m, m)
            Pk = 0.5 * (Pk + Pk.T)
            if k < b:  # (the end point is the next segment's start, or P(T))
                K[k] = Rinv @ Bs[k - a].T @ Pk
        P = 0.5 * (sol.y[:, -1].reshape(m, m) + sol.y[:, -1].reshape(m, m).T)
    return K, terminal


def design_tracking(times: Sequence[float], states: Any, torques: Any,
                    wheel: Mapping[str, float] | None = None, *,
                    fixed: Sequence[str] = (), tracked: Sequence[str] | None = None,
                    weights: Mapping[str, float] | None = None,
                    resolution: float = TRACKING_RESOLUTION,
                    tau_max: tuple[float, float] = (20.0, 20.0), name: str = "",
                    record: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The tracking plan (JSON object of :data:`~torus_fmu.core.tracking_law.PLAN_FORMAT`) of
    a plan: ``times`` (N + 1), ``states`` (N + 1, 8; STATE_NAMES order), ``torques`` (N,
    2; ``(tau_drive, tau_steer)`` held over each interval) of the wheel ``wheel`` (the
    FMU's parameter names; default the paper's). ``fixed``: the states the plan fixes at
    its end (the pose among them is tracked, :func:`tracked_states`), or ``tracked``
    directly; ``weights`` override :data:`TRACKING_WEIGHTS`; ``tau_max``: the torque
    limits of the plan (and of the controller's saturation); ``record``: anything to keep
    with it (the plan's problem, solver statistics)."""
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=float)
    torques = np.asarray(torques, dtype=float)
    n = len(times)
    if states.shape != (n, len(STATE_NAMES)) or torques.shape != (n - 1, 2) or n < 2:
        raise ValueError(f"a plan needs times (N + 1), states (N + 1, {len(STATE_NAMES)}) and "
                         f"torques (N, 2); got {times.shape}, {states.shape}, {torques.shape}")
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(torques))
            and np.all(np.diff(times) > 0) and times[0] == 0.0):
        raise ValueError("the plan's numbers must be finite and its times increase from 0")
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ValueError(f"resolution {resolution!r} must be > 0")
    tracked = tuple(tracked) if tracked is not None else tracked_states(fixed)
    w = {**TRACKING_WEIGHTS, **(weights or {})}
    bad = [k for k in (*tracked, "tau_drive", "tau_steer")
           if not (math.isfinite(w[k]) and w[k] > 0.0)]
    if bad:
        raise ValueError(f"weights of {bad} must be finite and > 0")
    model = wheel_model(wheel)
    t_f, x_f, u_f = _resample(model, times, states, torques, resolution)
    Q = np.diag([1.0 / w[s] ** 2 for s in tracked])
    R = np.diag([1.0 / w["tau_drive"] ** 2, 1.0 / w["tau_steer"] ** 2])
    K, terminal = _riccati(model, t_f, x_f, u_f, tracked, Q, R)
    yT = x_f[-1]
    phi_T, thd_T, psid_T = yT[0], yT[6], yT[7]
    p = {**PAPER_WHEEL, **(wheel or {})}
    data = {
        "format": PLAN_FORMAT, "name": name,
        "description": "a planned manoeuvre with the gains of a time-varying LQR along it "
                       "(torus_fmu.analysis.tracking_design)",
        "times": t_f.tolist(), "states": x_f.tolist(), "torques": u_f.tolist(),
        "tracked": list(tracked), "gains": K.tolist(),
        "final": {"phi": float(phi_T), "speed": float(model.speed(phi_T, thd_T, psid_T))},
        "wheel": {k: float(p[k]) for k in PAPER_WHEEL},
        "tau_max": [float(tau_max[0]), float(tau_max[1])],
        "weights": {k: float(w[k]) for k in (*tracked, "tau_drive", "tau_steer")},
        "terminal": terminal, "plan_grid": {"intervals": n - 1, "horizon": float(times[-1])},
        "record": dict(record or {}),
    }
    TrackingPlan(data)  # the FMU's own check, here at build time
    return data
