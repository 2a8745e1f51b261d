"""Run-time law of the manoeuvre-tracking controller (standard library only).

The ManoeuvreController FMU carries a copy of this file and the tracking plan, a JSON
resource (:data:`PLAN_FORMAT`) written at build time by
:func:`torus_fmu.analysis.tracking_design.design_tracking`: a planned manoeuvre of the
rolling torus (``torus-fmu plan``: the states of (6), (7) and the torques) resampled on a
fine time grid, with the gain ``K(t)`` of a time-varying LQR along it (the Riccati
differential equation on the linearization of (6), (7) along the plan). Over the plan,
with ``x`` the tracked states (the four reduced states of (6) and, where the plan fixes
it, the pose)::

    (tau_drive, tau_steer) = sat(u_plan(t) - K(t) (x - x_plan(t)))

``u_plan`` held over each interval of the grid (the plan's zero-order hold), ``x_plan``
and ``K`` linear between the grid points. From the plan's end on the steady-turn
regulation of the SteeringController (:class:`torus_fmu.core.control_law.SteeringLaw`)
holds the plan's final turn (roll and speed references at their final values, its filters
at rest there, its integrators at zero). The handover is bumpless: the difference of the
two laws' torques at that instant, ``d``, is added and decays,
``u = u_steady + d exp(-(t - T) / blend)`` (``blend``,
:data:`~torus_fmu.core.defaults.TRACKING_BLEND`). (Setting the steady law's integrators
so that its torque matched instead loaded them with the plan's last held torque, whose
unwinding rolled the lane change's end 0.19 deg off, against 0.064 deg with the decaying
difference, both measured through the FMUs with the 1 deg start disturbance in a first
version of the design.)

The plan file comes from outside the FMU (anyone may unzip and edit it):
:func:`parse_plan` checks everything the law reads -- the format, the sizes, that every
number is finite, that the grid increases, the names -- and says what is wrong.
"""

from __future__ import annotations

import json
import math
from bisect import bisect_right
from pathlib import Path
from typing import Any

from .control_law import SteeringLaw
from .defaults import TRACKING_BLEND

__all__ = ["MAX_PLAN_BYTES", "PLAN_FILE", "PLAN_FORMAT", "PlanError", "TRACKABLE",
           "TrackingLaw", "TrackingPlan", "load_plan", "parse_plan"]

PLAN_FORMAT = "torus_fmu.tracking_plan/1"
#: the resource's file name, beside this module in the FMU's vendored core
PLAN_FILE = "tracking_plan.json"
#: a plan file larger than this is refused unread: initialization parses and checks it
#: (measured: the lane change's 0.38 MB in 0.05 s, 19 MB in 3.3 s: 4 MB, about 40 s of
#: plan at 5 ms, in about 0.7 s)
MAX_PLAN_BYTES = 4 << 20
#: most grid points a plan may have
MAX_POINTS = 20_000
#: the full state of the plan (core.dynamics.STATE_NAMES, repeated: the FMU imports
#: nothing but this module and the law)
STATES = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")
#: the states a plan may track (theta is cyclic in (6), (7): never fed back)
TRACKABLE = ("phi", "phi_dot", "theta_dot", "psi_dot", "psi", "x", "y")
#: the reduced states of (6), always tracked
REDUCED = ("phi", "phi_dot", "theta_dot", "psi_dot")


class PlanError(ValueError):
    """A tracking plan that cannot be used (malformed, inconsistent, non-finite)."""


def _finite_list(value: Any, what: str, n: int | None = None) -> list[float]:
    if not isinstance(value, list) or (n is not None and len(value) != n):
        raise PlanError(f"{what}: expected a list of {n if n is not None else 'some'} numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise PlanError(f"{what}: every entry must be a finite number, got {v!r}")
        out.append(float(v))
    return out


class TrackingPlan:
    """A validated tracking plan (see the module docstring); build with :func:`parse_plan`.

    ``times`` (n, s, from 0, increasing), ``states`` (n rows of :data:`STATES`),
    ``torques`` (n - 1 rows ``(tau_drive, tau_steer)``, held over ``[t_k, t_k+1)``),
    ``tracked`` (names, :data:`REDUCED` first), ``gains`` (n matrices, 2 rows
    ``(tau_drive, tau_steer)`` by ``len(tracked)`` columns), ``final`` (the handover's
    references ``phi`` rad and ``speed`` m/s), ``wheel`` (the parameters it was
    designed for), ``tau_max`` (``(tau_drive, tau_steer)`` limits it was planned with).
    """

    def __init__(self, data: dict[str, Any]) -> None:
        if not isinstance(data, dict):
            raise PlanError("the plan must be a JSON object")
        if data.get("format") != PLAN_FORMAT:
            raise PlanError(f"format {data.get('format')!r}: expected {PLAN_FORMAT!r}")
        times = _finite_list(data.get("times"), "times")
        n = len(times)
        if not 2 <= n <= MAX_POINTS:
            raise PlanError(f"times: {n} points, need 2 to {MAX_POINTS}")
        if times[0] != 0.0:
            raise PlanError(f"times must start at 0, got {times[0]!r}")
        for a, b in zip(times, times[1:]):
            if not b > a:
                raise PlanError(f"times must increase strictly ({a!r} then {b!r})")
        tracked = data.get("tracked")
        if (not isinstance(tracked, list) or not all(isinstance(s, str) for s in tracked)
                or tuple(tracked[:4]) != REDUCED or len(set(tracked)) != len(tracked)
                or not set(tracked) <= set(TRACKABLE)):
            raise PlanError(f"tracked {tracked!r}: {list(REDUCED)} then any of psi, x, y")
        if ("x" in tracked or "y" in tracked) and "psi" not in tracked:
            raise PlanError("tracked: the position (x, y) needs the heading psi too")
        states = data.get("states")
        if not isinstance(states, list) or len(states) != n:
            raise PlanError(f"states: expected {n} rows (one per time)")
        torques = data.get("torques")
        if not isinstance(torques, list) or len(torques) != n - 1:
            raise PlanError(f"torques: expected {n - 1} rows (one per interval)")
        gains = data.get("gains")
        if not isinstance(gains, list) or len(gains) != n:
            raise PlanError(f"gains: expected {n} matrices (one per time)")
        nt = len(tracked)
        self.times = times
        self.states = [_finite_list(r, f"states[{k}]", len(STATES)) for k, r in enumerate(states)]
        self.torques = [_finite_list(r, f"torques[{k}]", 2) for k, r in enumerate(torques)]
        self.gains = []
        for k, g in enumerate(gains):
            if not isinstance(g, list) or len(g) != 2:
                raise PlanError(f"gains[{k}]: expected 2 rows (tau_drive, tau_steer)")
            self.gains.append([_finite_list(g[0], f"gains[{k}][0]", nt),
                               _finite_list(g[1], f"gains[{k}][1]", nt)])
        self.tracked = tuple(tracked)
        self.columns = tuple(STATES.index(s) for s in tracked)
        final = data.get("final")
        if not isinstance(final, dict):
            raise PlanError("final: expected {phi, speed}")
        self.final_phi, self.final_speed = _finite_list(
            [final.get("phi"), final.get("speed")], "final (phi, speed)", 2)
        wheel = data.get("wheel")
        if not isinstance(wheel, dict) or not wheel:
            raise PlanError("wheel: expected the parameters the plan was designed for")
        self.wheel = dict(zip(wheel, _finite_list(list(wheel.values()), "wheel")))
        self.tau_max = tuple(_finite_list(data.get("tau_max"), "tau_max", 2))
        if not all(t > 0.0 for t in self.tau_max):
            raise PlanError(f"tau_max {self.tau_max}: both must be > 0")
        self.name = str(data.get("name", ""))
        self.horizon = times[-1]
        self.n = n
        self._k = 0  # the last interval found (the law asks for times in order)

    def locate(self, t: float) -> tuple[int, float]:
        """Interval ``k`` and weight ``w`` with ``t ~ (1 - w) t_k + w t_k+1``, clamped to
        the plan; a time within 1e-9 of a grid point counts as that point (communication
        points computed as ``k h`` fall a rounding error before or after)."""
        times = self.times
        last = self.n - 2
        if t <= 0.0:
            return 0, 0.0
        if t >= times[-1]:
            return last, 1.0
        k = self._k
        if not times[k] <= t < times[k + 1]:
            k = self._k = bisect_right(times, t) - 1  # times[k] <= t < times[k + 1]
        t0, t1 = times[k], times[k + 1]
        if t1 - t <= 1e-9 * max(1.0, t1):
            return (k + 1, 0.0) if k < last else (k, 1.0)
        return k, (t - t0) / (t1 - t0)

    def state_at(self, t: float) -> list[float]:
        """The planned full state at ``t`` (linear between grid points)."""
        k, w = self.locate(t)
        a, b = self.states[k], self.states[k + 1]
        if w == 0.0 or w == 1.0:  # a grid point: its numbers, exactly
            return list(a if w == 0.0 else b)
        return [p + w * (q - p) for p, q in zip(a, b)]

    def torque_at(self, t: float) -> tuple[float, float]:
        """The planned torques ``(tau_drive, tau_steer)`` at ``t`` (held over intervals;
        the last interval's from the end on)."""
        k, w = self.locate(t)
        u = self.torques[k]
        return u[0], u[1]


def parse_plan(text: str | bytes) -> TrackingPlan:
    """The plan of a JSON text, validated (:class:`PlanError` says what is wrong)."""
    if len(text) > MAX_PLAN_BYTES:
        raise PlanError(f"the plan has {len(text)} bytes, more than {MAX_PLAN_BYTES}")
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise PlanError(f"not valid JSON: {exc}") from None
    return TrackingPlan(data)


def load_plan(path: str | Path | None = None) -> TrackingPlan:
    """The plan file at ``path`` (default: :data:`PLAN_FILE` beside this module)."""
    path = Path(path) if path is not None else Path(__file__).with_name(PLAN_FILE)
    try:
        size = path.stat().st_size
        if size > MAX_PLAN_BYTES:
            raise PlanError(f"{path.name} has {size} bytes, more than {MAX_PLAN_BYTES}")
        text = path.read_bytes()
    except OSError as exc:
        raise PlanError(f"cannot read the plan {path.name}: {exc}") from None
    return parse_plan(text)


class TrackingLaw:
    """The time-varying LQR along a plan, then the steady-turn law (module docstring).

    :meth:`output` is a pure function of the time, the measurements and the internal
    state, except at the first call at or after the plan's end, which hands over (keeps
    the difference of the two laws' torques, which then decays over ``blend`` s);
    :meth:`advance` moves the steady-turn law's state over a step once handed over.
    ``handover``: the steady-turn law (already built for the plan's wheel), or None to
    keep the tracking law at the plan's end values.
    """

    def __init__(self, plan: TrackingPlan, tau_drive_max: float, tau_steer_max: float,
                 handover: SteeringLaw | None, blend: float = TRACKING_BLEND) -> None:
        for name, val in (("tau_drive_max", tau_drive_max), ("tau_steer_max", tau_steer_max),
                          ("blend", blend)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} = {val!r} must be finite and > 0")
        self.plan = plan
        self.tau_drive_max = float(tau_drive_max)
        self.tau_steer_max = float(tau_steer_max)
        self.steady = handover
        self.handed_over = False
        self.handover_time: float | None = None
        self.blend = float(blend)
        self.offset = (0.0, 0.0)
        if handover is not None:
            handover.reset(plan.final_phi, plan.final_speed)

    def on_plan(self, t: float) -> bool:
        """True while ``t`` is inside the plan (its end within 1e-9 counts as after)."""
        T = self.plan.horizon
        return not self.handed_over and T - t > 1e-9 * max(1.0, T)

    def tracking(self, t: float, y: list[float]) -> tuple[float, float]:
        """Unsaturated ``(tau_drive, tau_steer)`` of the tracking law at ``t`` (clamped to
        the plan) with the measured full state ``y`` (:data:`STATES` order)."""
        plan = self.plan
        k, w = plan.locate(t)
        a, b = plan.states[k], plan.states[k + 1]
        ga, gb = plan.gains[k], plan.gains[k + 1]
        u = plan.torques[k]
        v = 1.0 - w
        s_dr = s_st = 0.0
        for i, j in enumerate(plan.columns):
            e = y[j] - (v * a[j] + w * b[j])
            s_dr += (v * ga[0][i] + w * gb[0][i]) * e
            s_st += (v * ga[1][i] + w * gb[1][i]) * e
        return u[0] - s_dr, u[1] - s_st

    def _hand_over(self, t: float, y: list[float], speed: float) -> None:
        """Start the steady-turn law (filters at rest on the final turn, integrators at
        zero) and keep the difference of the two laws' torques now, which decays."""
        self.handed_over = True
        self.handover_time = t
        law = self.steady
        if law is None:
            return
        law.reset(self.plan.final_phi, self.plan.final_speed)
        target = self.tracking(t, y)
        r0 = law._raw_uncached(y[0], y[5], y[7], speed)
        self.offset = (target[0] - r0[0], target[1] - r0[1])

    def output(self, t: float, y: list[float], speed: float) -> tuple[float, float]:
        """``(tau_drive, tau_steer)`` (N m) at ``t``, each saturated at its limit, from the
        measured states ``y`` (in the order of :data:`STATES`) and the forward speed (m/s:
        the steady-turn law after the handover measures its pitch-rate error through it)."""
        if self.on_plan(t) or self.steady is None:
            u_dr, u_st = self.tracking(t, y)
        else:
            if not self.handed_over:
                self._hand_over(t, y, speed)
            u_st, u_dr = self.steady.output(y[0], y[5], y[7], speed)
            f = math.exp(-(t - self.handover_time) / self.blend)
            u_dr += f * self.offset[0]
            u_st += f * self.offset[1]
        m_dr, m_st = self.tau_drive_max, self.tau_steer_max
        return (min(max(u_dr, -m_dr), m_dr) if u_dr == u_dr else u_dr,
                min(max(u_st, -m_st), m_st) if u_st == u_st else u_st)

    def advance(self, t0: float, dt: float, y: list[float], speed: float) -> None:
        """Move the internal state over ``[t0, t0 + dt]`` with the inputs held."""
        if self.steady is not None and not self.on_plan(t0):
            if not self.handed_over:
                self._hand_over(t0, y, speed)
            self.steady.advance(dt, y[0], y[5], y[7], speed)

    def get_state(self) -> dict[str, Any]:
        """The internal state (JSON-safe)."""
        return {"handed_over": self.handed_over, "handover_time": self.handover_time,
                "offset": list(self.offset),
                "steady": None if self.steady is None else self.steady.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""
        self.handed_over = bool(state["handed_over"])
        ht = state.get("handover_time")
        self.handover_time = None if ht is None else float(ht)
        off = [float(v) for v in state.get("offset", (0.0, 0.0))]
        if len(off) != 2 or not all(math.isfinite(v) for v in off):
            raise ValueError("the saved handover offset must be two finite numbers")
        self.offset = (off[0], off[1])
        if self.steady is not None and state.get("steady") is not None:
            self.steady.set_state(state["steady"])
