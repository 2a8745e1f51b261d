"""Pure-Python time stepping: Dormand-Prince 5(4) with dense output and events.

Two layers, after scipy.integrate's ``_ivp`` design:

* :class:`DormandPrince45` -- one adaptive embedded Runge-Kutta step at a time
  (error control on ``atol + rtol |y|``, FSAL, Shampine's quartic dense output).
* :class:`Stepper` -- advances to communication points for a co-simulation
  master: piecewise-constant inputs (the arguments of the right-hand side),
  terminal events located on the dense output, and a look-ahead policy (while
  the inputs stay unchanged, steps run past the communication point and the
  output is interpolated, so the cost does not depend on the communication step;
  when the inputs change, the solver restarts at the communication point).

Everything is plain floats, lists and :mod:`math` (numpy on an 8-element state
costs ~10x per step); the whole state is JSON-serializable for FMU state
save/restore and reproduces a continuation bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

__all__ = ["DormandPrince45", "Event", "Stepper", "StepFailure"]

# Dormand & Prince (1980) 5(4) tableau.
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# error estimate: difference of the 5th and embedded 4th order solutions
_E1, _E3, _E4, _E5, _E6, _E7 = (
    -71 / 57600, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40)
# Shampine's dense output: y(t0 + s h) = y0 + h sum_k K_k (P_k1 s + P_k2 s^2 + P_k3 s^3 + P_k4 s^4)
_P = (
    (1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799),
    (0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072),
    (0.0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632),
    (0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844),
    (0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423),
)

_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 5.0


class StepFailure(RuntimeError):
    """The solver could not make progress (step size underflow, non-finite values)."""


class DormandPrince45:
    """Adaptive Dormand-Prince 5(4) for an autonomous ``y' = fun(y, *args)``.

    Attributes after each :meth:`step`: ``t``, ``y`` (list), ``f`` (derivative at
    ``y``), ``h`` (proposed next step), and the dense-output data of the last
    step (``t_old``, ``y_old``, ``h_used``, ``K``).
    """

    def __init__(self, fun: Callable[..., list], t0: float, y0: Sequence[float],
                 rtol: float = 1e-8, atol: float = 1e-10, h_max: float = math.inf,
                 args: tuple = ()) -> None:
        if not (rtol > 0.0 and atol > 0.0):
            raise ValueError("rtol and atol must be > 0")
        if not h_max > 0.0:
            raise ValueError("h_max must be > 0")
        self.fun = fun
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.h_max = float(h_max)
        self.n_steps = 0
        self.n_rejected = 0
        self.n_evals = 0
        self.restart(t0, y0, args)

    # -------------------------------------------------------------- lifecycle
    def restart(self, t: float, y: Sequence[float], args: tuple | None = None) -> None:
        """Start afresh at ``(t, y)`` (e.g. after the inputs changed)."""
        if args is not None:
            self.args = tuple(args)
        self.t = float(t)
        self.y = [float(v) for v in y]
        self.f = self._eval(self.y)
        self.t_old = self.t
        self.y_old = list(self.y)
        self.h_used = 0.0
        self.K: tuple | None = None
        self._Q: list | None = None
        if getattr(self, "h", 0.0) <= 0.0:
            self.h = self._initial_step()

    def set_args(self, args: tuple) -> None:
        """New right-hand-side arguments (inputs) from the current point on."""
        args = tuple(args)
        if args != self.args:
            self.args = args
            self.f = self._eval(self.y)
            self.K = None
            self._Q = None

    def _eval(self, y: list) -> list:
        self.n_evals += 1
        return self.fun(y, *self.args)

    def _initial_step(self) -> float:
        """Hairer, Norsett & Wanner's starting step (one extra evaluation)."""
        y, f = self.y, self.f
        sc = [self.atol + self.rtol * abs(v) for v in y]
        d0 = _rms([a / b for a, b in zip(y, sc)])
        d1 = _rms([a / b for a, b in zip(f, sc)])
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, self.h_max)
        y1 = [a + h0 * b for a, b in zip(y, f)]
        f1 = self._eval(y1)
        d2 = _rms([(a - b) / c for a, b, c in zip(f1, f, sc)]) / h0
        if not math.isfinite(d2):
            return h0
        if max(d1, d2) <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** 0.2
        return min(100 * h0, h1, self.h_max)

    # -------------------------------------------------------------- stepping
    def step(self, h_limit: float = math.inf) -> None:
        """Take one accepted step of size ``<= min(h, h_max, h_limit)``.

        Raises :class:`StepFailure` if the step size underflows or the
        right-hand side keeps returning non-finite values.
        """
        fun, args, y, k1 = self.fun, self.args, self.y, self.f
        t = self.t
        h_prop = min(self.h, self.h_max)
        truncated = h_limit < h_prop
        h = h_limit if truncated else h_prop
        rtol, atol = self.rtol, self.atol
        h_min = 16.0 * math.ulp(max(abs(t), 1.0))
        inv_n = 1.0 / len(y)
        while True:
            if h < h_min:
                raise StepFailure(f"step size underflow at t = {t!r} (h = {h!r})")
            # coefficients times h as locals: module globals cost a dict lookup per element
            a21 = h * _A21
            a31, a32 = h * _A31, h * _A32
            a41, a42, a43 = h * _A41, h * _A42, h * _A43
            a51, a52, a53, a54 = h * _A51, h * _A52, h * _A53, h * _A54
            a61, a62, a63, a64, a65 = h * _A61, h * _A62, h * _A63, h * _A64, h * _A65
            b1, b3, b4, b5, b6 = h * _B1, h * _B3, h * _B4, h * _B5, h * _B6
            e1, e3, e4, e5, e6, e7 = h * _E1, h * _E3, h * _E4, h * _E5, h * _E6, h * _E7
            k2 = fun([a + a21 * b for a, b in zip(y, k1)], *args)
            k3 = fun([a + a31 * b + a32 * c for a, b, c in zip(y, k1, k2)], *args)
            k4 = fun([a + a41 * b + a42 * c + a43 * d
                      for a, b, c, d in zip(y, k1, k2, k3)], *args)
            k5 = fun([a + a51 * b + a52 * c + a53 * d + a54 * e
                      for a, b, c, d, e in zip(y, k1, k2, k3, k4)], *args)
            k6 = fun([a + a61 * b + a62 * c + a63 * d + a64 * e + a65 * g
                      for a, b, c, d, e, g in zip(y, k1, k2, k3, k4, k5)], *args)
            y_new = [a + b1 * b + b3 * d + b4 * e + b5 * g + b6 * q
                     for a, b, d, e, g, q in zip(y, k1, k3, k4, k5, k6)]
            k7 = fun(y_new, *args)
            self.n_evals += 6
            acc = 0.0
            for a, b, c, d, e, g, q, w in zip(y, y_new, k1, k3, k4, k5, k6, k7):
                if a < 0.0:
                    a = -a
                if b < 0.0:
                    b = -b
                err = (e1 * c + e3 * d + e4 * e + e5 * g + e6 * q + e7 * w) / (
                    atol + rtol * (a if a > b else b))
                acc += err * err
            err_norm = math.sqrt(acc * inv_n)
            if err_norm <= 1.0:  # accepted (NaN compares False and is rejected)
                if err_norm == 0.0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * err_norm ** -0.2)
                h_next = h * factor
                self.h = max(h_next, h_prop) if truncated else h_next
                break
            self.n_rejected += 1
            if err_norm != err_norm or math.isinf(err_norm):
                factor = _MIN_FACTOR
            else:
                factor = max(_MIN_FACTOR, _SAFETY * err_norm ** -0.2)
            h *= factor
            truncated = False
            h_prop = h
        self.n_steps += 1
        self.t_old, self.y_old, self.h_used = t, y, h
        self.K = (k1, k2, k3, k4, k5, k6, k7)
        self._Q = None
        self.t = t + h
        self.y = y_new
        self.f = k7

    def dense(self, t: float) -> list:
        """Interpolated state at ``t`` inside the last step (4th order, Shampine)."""
        if self.K is None or self.h_used == 0.0:
            return list(self.y)
        q = self._Q
        if q is None:
            # per component (q1, q2, q3, q4) with q_j = h sum_k P_kj K_k, once per step;
            # then each evaluation is a Horner polynomial in s
            h = self.h_used
            k1, _, k3, k4, k5, k6, k7 = self.K
            (a1, a2, a3, a4), _, (c1, c2, c3, c4), (d1, d2, d3, d4), (e1, e2, e3, e4), \
                (f1, f2, f3, f4), (g1, g2, g3, g4) = [[h * p for p in row] for row in _P]
            q = self._Q = [
                (a1 * b + c1 * d + d1 * e + e1 * g + f1 * r + g1 * z,
                 a2 * b + c2 * d + d2 * e + e2 * g + f2 * r + g2 * z,
                 a3 * b + c3 * d + d3 * e + e3 * g + f3 * r + g3 * z,
                 a4 * b + c4 * d + d4 * e + e4 * g + f4 * r + g4 * z)
                for b, d, e, g, r, z in zip(k1, k3, k4, k5, k6, k7)]
        s = (t - self.t_old) / self.h_used
        return [a + s * (q1 + s * (q2 + s * (q3 + s * q4)))
                for a, (q1, q2, q3, q4) in zip(self.y_old, q)]

    # -------------------------------------------------------------- state
    def get_state(self) -> dict:
        """Everything needed to continue bit for bit (JSON-serializable)."""
        return {
            "t": self.t, "y": list(self.y), "f": list(self.f), "h": self.h,
            "t_old": self.t_old, "y_old": list(self.y_old), "h_used": self.h_used,
            "K": None if self.K is None else [list(k) for k in self.K],
            "args": list(self.args), "rtol": self.rtol, "atol": self.atol,
            "h_max": self.h_max, "n_steps": self.n_steps, "n_rejected": self.n_rejected,
            "n_evals": self.n_evals,
        }

    def set_state(self, st: dict) -> None:
        """Restore what :meth:`get_state` returned."""
        self.t = float(st["t"])
        self.y = [float(v) for v in st["y"]]
        self.f = [float(v) for v in st["f"]]
        self.h = float(st["h"])
        self.t_old = float(st["t_old"])
        self.y_old = [float(v) for v in st["y_old"]]
        self.h_used = float(st["h_used"])
        self.K = None if st["K"] is None else tuple([float(v) for v in k] for k in st["K"])
        self._Q = None
        self.args = tuple(float(v) for v in st["args"])
        self.rtol, self.atol, self.h_max = float(st["rtol"]), float(st["atol"]), float(st["h_max"])
        self.n_steps, self.n_rejected = int(st["n_steps"]), int(st["n_rejected"])
        self.n_evals = int(st["n_evals"])


def _rms(v: list) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v))


class Event:
    """A terminal event: the solver stops where ``g(y)`` changes sign.

    ``g(y, f)`` gets the state and its derivative (available for free at step
    ends); ``name`` and ``message`` describe it for logs.
    """

    __slots__ = ("name", "g", "message")

    def __init__(self, name: str, g: Callable[[list, list], float], message: str = "") -> None:
        self.name = name
        self.g = g
        self.message = message or name


class Stepper:
    """Advance a :class:`DormandPrince45` from communication point to point.

    ``advance(t_end, args)`` integrates with the inputs ``args`` held constant
    over ``[t_comm, t_end]`` and returns ``None`` or the :class:`Event` that
    stopped it (then :attr:`t_comm`/:attr:`y_comm` hold the state at the event).

    While ``args`` is the same as in the previous interval, the solver keeps
    its own steps and the state at ``t_end`` comes from its dense output
    (look-ahead: cost independent of the communication step). When ``args``
    changes, the solver restarts from the state at ``t_comm``, and steps are
    cut at ``t_end`` until the inputs settle again.
    """

    def __init__(self, solver: DormandPrince45, events: Sequence[Event] = ()) -> None:
        self.solver = solver
        self.events = list(events)
        self.t_comm = solver.t
        self.y_comm = list(solver.y)
        self.lookahead = False
        self.event_pending: tuple[int, float, list] | None = None

    def reset(self, t: float, y: Sequence[float], args: tuple) -> None:
        self.solver.h = 0.0
        self.solver.restart(t, y, args)
        self.t_comm = self.solver.t
        self.y_comm = list(self.solver.y)
        self.lookahead = False
        self.event_pending = None

    def _g(self, ev: Event, y: list) -> float:
        return ev.g(y, self.solver.fun(y, *self.solver.args))

    def advance(self, t_end: float, args: tuple) -> Event | None:
        sv = self.solver
        args = tuple(args)
        if args != sv.args:
            if sv.t != self.t_comm:  # a look-ahead step ran past t_comm: cut it there
                sv.restart(self.t_comm, self.y_comm, args)
            else:
                sv.set_args(args)
            self.event_pending = None
            self.lookahead = False
        else:
            self.lookahead = True
        events = self.events
        g_old = [ev.g(sv.y, sv.f) for ev in events] if events else []
        while True:
            pend = self.event_pending
            if pend is not None and pend[1] <= t_end:
                self.t_comm, self.y_comm = pend[1], list(pend[2])
                sv.restart(pend[1], pend[2], args)
                self.event_pending = None
                return self.events[pend[0]]
            if sv.t >= t_end or pend is not None:
                break
            sv.step(math.inf if self.lookahead else t_end - sv.t)
            for i, ev in enumerate(events):
                g_new = ev.g(sv.y, sv.f)
                if (g_old[i] > 0.0) != (g_new > 0.0) or g_new != g_new:
                    te = self._locate(ev, g_old[i], sv.t_old, sv.t)
                    self.event_pending = (i, te, sv.dense(te))
                    break
                g_old[i] = g_new
        if sv.t == t_end:
            self.y_comm = list(sv.y)
        else:
            self.y_comm = sv.dense(t_end)
        self.t_comm = t_end
        return None

    def _locate(self, ev: Event, g_a: float, ta: float, tb: float) -> float:
        """Earliest sign change of ``ev.g`` in ``[ta, tb]`` by bisection on the dense output.

        Returns the last time at which ``g`` still has its old sign (the state
        there is the last valid one).
        """
        sv = self.solver
        sign_a = g_a > 0.0
        for _ in range(200):
            if tb - ta <= 4.0 * math.ulp(max(abs(tb), 1.0)):
                break
            tm = 0.5 * (ta + tb)
            gm = self._g(ev, sv.dense(tm))
            if (gm > 0.0) == sign_a and gm == gm:
                ta = tm
            else:
                tb = tm
        return ta

    def get_state(self) -> dict:
        pend = self.event_pending
        return {
            "solver": self.solver.get_state(), "t_comm": self.t_comm,
            "y_comm": list(self.y_comm), "lookahead": self.lookahead,
            "event_pending": None if pend is None else [pend[0], pend[1], list(pend[2])],
        }

    def set_state(self, st: dict) -> None:
        self.solver.set_state(st["solver"])
        self.t_comm = float(st["t_comm"])
        self.y_comm = [float(v) for v in st["y_comm"]]
        self.lookahead = bool(st["lookahead"])
        pend = st["event_pending"]
        self.event_pending = None if pend is None else (
            int(pend[0]), float(pend[1]), [float(v) for v in pend[2]])
