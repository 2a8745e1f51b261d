"""Reference integrations of the rolling torus with scipy (tests and analysis only).

:func:`simulate` integrates the full 8-state system (:data:`STATE_NAMES`: the
reduced dynamics (6) plus the kinematics (7)) with ``scipy.integrate.solve_ivp``
at a tight tolerance. It is the yardstick the FMU and stepper tests compare
against, so it is kept deliberately plain:

* the right-hand side is :meth:`TorusModel.make_rhs` (the same physics as the
  FMUs, nothing re-derived here);
* the inputs ``u = (tau_drive, tau_steer)`` (N m) are either a constant pair,
  a piecewise-constant schedule ``[(t_0, (tau_dr, tau_st)), (t_1, ...), ...]``
  (each pair holds from its start time until the next one; the integration is
  restarted at every switching time so the discontinuities cost no accuracy),
  or a callable ``u(t, y) -> (tau_dr, tau_st)`` (must be smooth in t and y);
* default ``method="DOP853"``, ``rtol=1e-12``, ``atol=1e-12``.

:func:`rotation_matrix` and :func:`centre_position` rebuild the wheel's pose
``R = Rz(psi) Rx(phi) Ry(theta)`` and centre ``(x, y, z = -c3(phi))`` from a
state, for checks that need the 3-D rigid body (e.g. no slip).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from torus_fmu.core.dynamics import STATE_NAMES, TorusModel

__all__ = [
    "SimResult",
    "centre_position",
    "input_at",
    "outputs_along",
    "rotation_matrix",
    "simulate",
]

Inputs = (
    tuple[float, float]
    | Sequence[tuple[float, tuple[float, float]]]
    | Callable[[float, np.ndarray], tuple[float, float]]
)


@dataclass
class SimResult:
    """Result of :func:`simulate`.

    ``t`` (n,) times (s); ``y`` (8, n) states in :data:`STATE_NAMES` order (rad,
    m, rad/s, m/s); ``u`` (2, n) the inputs applied at those times (for a
    schedule, the value holding from that time on); ``nfev`` total right-hand-side
    calls; ``sol(t)`` dense output (8,) or (8, k) when ``dense_output=True``
    (piecewise over the schedule's segments), else ``None``; ``t_events`` and
    ``y_events`` are concatenated over segments (one list per event function).
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    nfev: int
    sol: Callable[[Any], np.ndarray] | None = None
    t_events: list[np.ndarray] = field(default_factory=list)
    y_events: list[np.ndarray] = field(default_factory=list)

    def state(self, name: str) -> np.ndarray:
        """One state's time series by its name in :data:`STATE_NAMES`."""
        return self.y[STATE_NAMES.index(name)]


def input_at(u: Inputs, t: float, y: np.ndarray | None = None) -> tuple[float, float]:
    """The input pair ``(tau_dr, tau_st)`` that ``u`` prescribes at time ``t``."""
    if callable(u):
        a, b = u(t, y)
        return float(a), float(b)
    if _is_pair(u):
        return float(u[0]), float(u[1])
    val = (0.0, 0.0)
    for t_k, pair in u:
        if t >= t_k:
            val = (float(pair[0]), float(pair[1]))
        else:
            break
    return val


def _is_pair(u: Any) -> bool:
    return (len(u) == 2 and not hasattr(u[0], "__len__") and not hasattr(u[1], "__len__"))


def simulate(
    model: TorusModel,
    y0: Sequence[float],
    t_span: tuple[float, float],
    u: Inputs = (0.0, 0.0),
    rtol: float = 1e-12,
    atol: float = 1e-12,
    method: str = "DOP853",
    t_eval: Sequence[float] | None = None,
    dense_output: bool = False,
    events: Sequence[Callable] | Callable | None = None,
    max_step: float = math.inf,
) -> SimResult:
    """Integrate the 8-state system (6)+(7) from ``y0`` over ``t_span`` with scipy.

    ``y0`` follows :data:`STATE_NAMES` ``(phi, theta, psi, x, y, phi_dot,
    theta_dot, psi_dot)``. ``u`` is a constant pair, a piecewise-constant
    schedule ``[(t_k, (tau_dr, tau_st)), ...]`` (sorted; the integration restarts
    at every ``t_k`` inside ``t_span``; before the first ``t_k`` the input is 0),
    or a smooth callable ``u(t, y)``. ``t_eval=None`` returns the solver's own
    steps. ``events`` are passed to ``solve_ivp`` as functions ``g(t, y)``
    (attributes ``terminal``/``direction`` honoured; a terminal event ends the
    whole simulation). Raises ``RuntimeError`` if the solver fails.
    """
    rhs = model.make_rhs()
    t0, t1 = float(t_span[0]), float(t_span[1])
    if callable(u):
        segments = [(t0, t1, None)]
    elif _is_pair(u):
        segments = [(t0, t1, (float(u[0]), float(u[1])))]
    else:
        cuts = sorted({t0, t1, *(float(tk) for tk, _ in u if t0 < float(tk) < t1)})
        segments = [(a, b, input_at(u, a)) for a, b in zip(cuts[:-1], cuts[1:])]
    ev_list = [] if events is None else ([events] if callable(events) else list(events))
    t_eval_arr = None if t_eval is None else np.asarray(t_eval, dtype=float)

    ts, ys, us, sols, seg_bounds = [], [], [], [], []
    t_events: list[list[np.ndarray]] = [[] for _ in ev_list]
    y_events: list[list[np.ndarray]] = [[] for _ in ev_list]
    nfev = 0
    y_start = np.asarray(y0, dtype=float)
    for k, (a, b, pair) in enumerate(segments):
        if pair is None:
            def fun(t, y, _u=u):
                tau_dr, tau_st = _u(t, y)
                return rhs(y.tolist(), float(tau_dr), float(tau_st))
        else:
            def fun(t, y, _a=pair[0], _b=pair[1]):
                return rhs(y.tolist(), _a, _b)
        # Always integrate to the segment end with dense output; t_eval samples are taken
        # from the dense output (this is what solve_ivp does with t_eval anyway).
        sol = solve_ivp(fun, (a, b), y_start, method=method, rtol=rtol, atol=atol,
                        dense_output=True, events=ev_list or None, max_step=max_step)
        if sol.status == -1:
            raise RuntimeError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
        nfev += sol.nfev
        t_end = sol.t[-1]
        if t_eval_arr is None:
            t_k, y_k = sol.t, sol.y
        else:
            last = k == len(segments) - 1 or sol.status == 1
            mask = (t_eval_arr >= a) & ((t_eval_arr <= t_end) if last else (t_eval_arr < b))
            t_k = t_eval_arr[mask]
            y_k = sol.sol(t_k) if t_k.size else np.empty((8, 0))
            if t_k.size and t_k[0] == a:
                y_k[:, 0] = y_start  # exact initial state, not interpolated
        if k > 0 and t_eval_arr is None:  # drop the duplicated switching time
            t_k, y_k = t_k[1:], y_k[:, 1:]
        ts.append(t_k)
        ys.append(y_k)
        if pair is None:
            us.append(np.array([input_at(u, ti, yi) for ti, yi in zip(t_k, y_k.T)],
                               dtype=float).T.reshape(2, -1))
        else:
            us.append(np.repeat(np.array(pair, dtype=float)[:, None], t_k.size, axis=1))
        sols.append(sol.sol)
        seg_bounds.append((a, t_end))
        for i in range(len(ev_list)):
            t_events[i].append(sol.t_events[i])
            y_events[i].append(sol.y_events[i])
        if sol.status == 1:  # a terminal event ends the whole simulation
            break
        y_start = sol.y[:, -1]
    return SimResult(
        t=np.concatenate(ts), y=np.concatenate(ys, axis=1), u=np.concatenate(us, axis=1),
        nfev=nfev, sol=_piecewise(sols, seg_bounds) if dense_output else None,
        t_events=[np.concatenate(v) for v in t_events],
        y_events=[np.concatenate(v, axis=0) if v else np.empty((0, 8)) for v in y_events],
    )


def _piecewise(sols: list, bounds: list[tuple[float, float]]) -> Callable[[Any], np.ndarray]:
    """Dense output over consecutive segments (right-continuous at switching times)."""
    starts = np.array([b[0] for b in bounds])

    def evaluate(t):
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        t_arr = np.atleast_1d(t_arr)
        idx = np.clip(np.searchsorted(starts, t_arr, side="right") - 1, 0, len(sols) - 1)
        out = np.empty((8, t_arr.size))
        for k in np.unique(idx):
            sel = idx == k
            out[:, sel] = sols[k](t_arr[sel]).reshape(8, -1)
        return out[:, 0] if scalar else out

    return evaluate


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-spatial rotation ``R = Rz(psi) Rx(phi) Ry(theta)`` (body y = axle)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    return rz @ rx @ ry


def centre_position(model: TorusModel, y: Sequence[float]) -> np.ndarray:
    """Centre of mass ``(x, y, z)`` (m, NED) at the state ``y``; ``z = -c3(phi)``."""
    return np.array([y[3], y[4], model.height(y[0])])


def outputs_along(model: TorusModel, res: SimResult) -> dict[str, np.ndarray]:
    """:meth:`TorusModel.outputs` at every sample of ``res`` (dict of arrays)."""
    rows = [model.outputs(list(res.y[:, j]), res.u[0, j], res.u[1, j])
            for j in range(res.t.size)]
    if not rows:
        return {}
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}
