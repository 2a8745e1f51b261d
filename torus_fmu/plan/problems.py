"""Optimal control problems of the rolling torus: the built-in manoeuvres and a user's own.

A :class:`Problem` states everything but the model: the fixed initial state, the final
conditions (the states fixed at the end; the others free), the horizon (fixed, or free
between bounds for a minimum-time problem), the cost, the torque bounds and which path
constraints keep the wheel on the road (on by default, each switchable):

* ``no_slip``: ``mu_required <= mu_road`` -- written ``F_long^2 + F_lat^2 <= (mu_road
  F_normal)^2`` with ``F_normal >= 0`` (the same set; ``mu_required`` itself has a kink
  where the tangential force vanishes, as it does in straight rolling);
* ``contact``: ``F_normal > 0`` -- as the FMU's validity monitor reads it, at least 1 % of
  ``m g``;
* ``roll_limit``: ``|phi| < phi_max``.

``mu_road`` and ``phi_max`` are the model's (the FMU's parameters). The built-in problems
(:data:`PROBLEMS`) take the model's physics core for their steady turns
(:mod:`torus_fmu.core.steady`, the green branch of (10)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from torus_fmu.core.dynamics import STATE_NAMES, TorusModel
from torus_fmu.core.steady import steady_turn_at_speed, steady_yaw_rates
from torus_fmu.cosim.systems import FLAGSHIP_TURN

__all__ = ["PROBLEMS", "Problem", "lane_change", "min_time_roll_in", "problem", "roll_in",
           "steady_turn", "turn_reversal"]

#: the flagship turn: roll 18 deg at |theta_dot| = 135 deg/s (cosim.systems)
PHI_TURN, THETA_DOT_TURN = FLAGSHIP_TURN


@dataclass(frozen=True)
class Problem:
    """An optimal control problem for :func:`torus_fmu.plan.solve` (SI units).

    ``initial``: every state at t = 0 (:data:`STATE_NAMES`; a missing one is 0).
    ``final``: the states fixed at the end (others free). ``time``: the horizon T (s), or
    the first guess of it when ``free_time = (T_min, T_max)`` makes it a variable.
    ``cost``: ``"effort"`` (the integral of ``tau_drive^2 + tau_steer^2``), ``"time"`` (T),
    or a function ``(x, u) -> integrand`` of CasADi expressions (``x`` the 8 states,
    ``u = (tau_drive, tau_steer)``), integrated with the torque held over each interval.
    ``tau_max``: the bounds ``|tau_drive| <= tau_max[0]``, ``|tau_steer| <= tau_max[1]``
    (N m). ``guess``: optional ``(t) -> state dict`` first guess of the trajectory.
    """

    name: str
    description: str
    initial: dict[str, float]
    final: dict[str, float]
    time: float
    cost: str | Callable[[Any, Any], Any] = "effort"
    tau_max: tuple[float, float] = (20.0, 20.0)
    free_time: tuple[float, float] | None = None
    no_slip: bool = True
    contact: bool = True
    roll_limit: bool = True
    guess: Callable[[float], dict[str, float]] | None = None
    #: the problem's own numbers as given (for the record)
    settings: dict[str, Any] = field(default_factory=dict)

    def problems(self) -> list[str]:
        """What is wrong with the statement (empty when it can be solved)."""
        out = []
        unknown = sorted(set(self.initial) - set(STATE_NAMES)) + \
            sorted(set(self.final) - set(STATE_NAMES))
        if unknown:
            out.append(f"unknown states {unknown}: the states are {list(STATE_NAMES)}")
        values = [*self.initial.values(), *self.final.values(), self.time, *self.tau_max]
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            out.append("every number of the problem must be finite")
        if not self.time > 0.0:
            out.append(f"the horizon {self.time!r} s must be > 0")
        if not all(t > 0.0 for t in self.tau_max):
            out.append(f"the torque bounds {self.tau_max} must be > 0")
        if self.free_time is not None:
            lo, hi = self.free_time
            if not 0.0 < lo < hi:
                out.append(f"free_time {self.free_time}: need 0 < T_min < T_max")
        if not (self.cost in ("effort", "time") or callable(self.cost)):
            out.append(f"cost {self.cost!r}: 'effort', 'time' or a function (x, u)")
        if self.cost == "time" and self.free_time is None:
            out.append("a minimum-time problem needs free_time = (T_min, T_max)")
        return out

    def with_options(self, **changes: Any) -> Problem:
        """A copy with fields changed (``no_slip=False``, ``tau_max=(5, 5)``, ...)."""
        return replace(self, **changes)

    def describe(self) -> dict[str, Any]:
        """The statement as JSON values (the plan's record)."""
        return {
            "name": self.name, "description": self.description,
            "initial": dict(self.initial), "final": dict(self.final),
            "time": self.time, "free_time": list(self.free_time) if self.free_time else None,
            "cost": self.cost if isinstance(self.cost, str) else
            getattr(self.cost, "__name__", "user function"),
            "tau_max": {"tau_drive": self.tau_max[0], "tau_steer": self.tau_max[1]},
            "path_constraints": {"no_slip": self.no_slip, "contact": self.contact,
                                 "roll_limit": self.roll_limit},
            "settings": dict(self.settings),
        }


def steady_turn(core: TorusModel, phi: float, theta_dot: float | None = None,
                speed: float | None = None) -> dict[str, float]:
    """The green steady turn (10) at roll ``phi`` and pitch rate ``theta_dot`` (or forward
    ``speed``, m/s): ``{phi, phi_dot, theta_dot, psi_dot}``."""
    if (theta_dot is None) == (speed is None):
        raise ValueError("give the turn's theta_dot or its speed")
    if speed is not None:
        thd, psid = steady_turn_at_speed(core, phi, speed)
    else:
        thd = -abs(theta_dot)
        psid = steady_yaw_rates(core, phi, thd)[0] if phi != 0.0 else 0.0
    return {"phi": phi, "phi_dot": 0.0, "theta_dot": thd, "psi_dot": psid}


def _upright(theta_dot: float) -> dict[str, float]:
    return {n: 0.0 for n in STATE_NAMES} | {"theta_dot": theta_dot}


def roll_in(core: TorusModel, phi: float = PHI_TURN, theta_dot: float | None = THETA_DOT_TURN,
            speed: float | None = None, time: float = 2.0, **options: Any) -> Problem:
    """From upright straight rolling to the green steady turn at ``phi`` with the same
    theta_dot, in ``time``, least effort (the flagship turn: 18 deg at 135 deg/s, 2 s)."""
    turn = steady_turn(core, phi, None if speed is not None else theta_dot, speed)
    return Problem(
        "roll-in", f"from upright straight rolling to the green steady turn at phi = "
        f"{math.degrees(phi):.4g} deg with the same theta_dot = "
        f"{math.degrees(turn['theta_dot']):.6g} deg/s in {time:g} s, least effort",
        _upright(turn["theta_dot"]), turn, time,
        settings={"phi": phi, "theta_dot": turn["theta_dot"], "psi_dot": turn["psi_dot"],
                  "time": time}, **options)


def turn_reversal(core: TorusModel, phi: float = PHI_TURN,
                  theta_dot: float | None = THETA_DOT_TURN, speed: float | None = None,
                  time: float = 3.0, **options: Any) -> Problem:
    """From the green turn at ``phi`` to the mirrored one at ``-phi`` (same theta_dot)."""
    turn = steady_turn(core, phi, None if speed is not None else theta_dot, speed)
    mirrored = {**turn, "phi": -turn["phi"], "psi_dot": -turn["psi_dot"]}
    return Problem(
        "turn-reversal", f"from the green steady turn at phi = {math.degrees(phi):.4g} deg to "
        f"the mirrored turn at {-math.degrees(phi):.4g} deg, theta_dot = "
        f"{math.degrees(turn['theta_dot']):.6g} deg/s, in {time:g} s, least effort",
        {n: 0.0 for n in STATE_NAMES} | turn, mirrored, time,
        settings={"phi": phi, "theta_dot": turn["theta_dot"], "psi_dot": turn["psi_dot"],
                  "time": time}, **options)


def lane_change(core: TorusModel, speed: float | None = 3.0, offset: float = 2.0,
                time: float = 4.0, theta_dot: float | None = None,
                **options: Any) -> Problem:
    """From straight upright rolling at ``speed`` (m/s; or at the pitch rate ``theta_dot``)
    to straight upright rolling ``offset`` m to the side (east, y), the same heading and
    speed, in ``time``."""
    if theta_dot is not None:
        thd, speed = -abs(theta_dot), core.speed(0.0, -abs(theta_dot), 0.0)
    else:
        thd = steady_turn(core, 0.0, speed=speed)["theta_dot"]
    final = {"phi": 0.0, "phi_dot": 0.0, "theta_dot": thd, "psi_dot": 0.0, "psi": 0.0,
             "y": offset}
    return Problem(
        "lane-change", f"from straight upright rolling at {speed:g} m/s to straight upright "
        f"rolling {offset:g} m to the side (y), the same heading and speed, in {time:g} s, "
        "least effort", _upright(thd), final, time,
        settings={"speed": speed, "offset": offset, "theta_dot": thd, "time": time},
        **options)


def min_time_roll_in(core: TorusModel, phi: float = PHI_TURN,
                     theta_dot: float | None = THETA_DOT_TURN, speed: float | None = None,
                     tau_max: tuple[float, float] = (5.0, 5.0), time: float = 2.0,
                     time_bounds: tuple[float, float] = (0.1, 10.0),
                     **options: Any) -> Problem:
    """The roll-in in least time with ``|tau_drive|, |tau_steer| <= 5 N m``; ``time`` is
    the first guess of the horizon."""
    base = roll_in(core, phi, theta_dot, speed, time)
    return replace(base, name="min-time-roll-in", cost="time", tau_max=tuple(tau_max),
                   free_time=tuple(time_bounds),
                   description=base.description.split(" in ")[0] + f" in least time, "
                   f"|tau_drive| <= {tau_max[0]:g} N m, |tau_steer| <= {tau_max[1]:g} N m",
                   settings={**base.settings, "time_bounds": list(time_bounds)}, **options)


#: the built-in problems: name -> (builder, one line)
PROBLEMS: dict[str, tuple[Callable[..., Problem], str]] = {
    "roll-in": (roll_in, "upright straight rolling at 135 deg/s into the green 18 deg turn "
                         "in 2 s, least effort"),
    "turn-reversal": (turn_reversal, "the 18 deg turn into the mirrored -18 deg turn at the "
                                     "same theta_dot in 3 s, least effort"),
    "lane-change": (lane_change, "straight rolling at 3 m/s to 2 m to the side, same heading "
                                 "and speed, in 4 s, least effort"),
    "min-time-roll-in": (min_time_roll_in, "the roll-in in least time with |tau| <= 5 N m"),
}


def problem(name: str, core: TorusModel, **numbers: Any) -> Problem:
    """The built-in problem ``name`` for the wheel ``core``, its numbers overridden."""
    try:
        builder = PROBLEMS[name][0]
    except KeyError:
        raise ValueError(f"no problem {name!r}: the problems are {', '.join(PROBLEMS)}") \
            from None
    return builder(core, **numbers)
