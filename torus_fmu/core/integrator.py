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

Why hand-written rather than :func:`scipy.integrate.solve_ivp`: the FMU carries its
own copy of this module and must run in any host's Python with the standard library
alone (pythonfmu executes the slave in the host interpreter, which need not have
numpy or scipy); its whole state (steps, stages, proposal, pending event) must be a
small JSON document that restores a continuation bit for bit (fmi2Get/SetFMUstate,
fmi2SerializeFMUstate), which scipy's solver objects do not offer; and the
co-simulation policy (look-ahead past communication points, restarts that keep the
step-size proposal, events on the dense output, extrapolation for long intervals) is
not a solve_ivp option. The method and its step-size control are scipy's RK45 ones:
measured on the paper's wheel over 5 s at rtol 1e-8, atol 1e-10 (CPU time, best of 7),
both take 812 steps and 5036 evaluations, reach the same |phi| error (1.7e-9 vs
1.8e-9 rad against DOP853 at rtol 1e-13), and this module needs 58 ms of CPU where
``solve_ivp(method="RK45")`` needs 198 ms (3.4x; numpy's per-call overhead on an
8-element state dominates there).

Everything is plain floats, lists and :mod:`math` (numpy on an 8-element state
costs ~10x per step); the whole state is JSON-serializable for FMU state
save/restore and reproduces a continuation bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

__all__ = ["DormandPrince45", "Event", "Extrapolation", "Stepper", "StepFailure"]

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
        self.h = 0.0  # proposed next step (0: none yet, restart guesses one)
        self.restart(t0, y0, args)

    # -------------------------------------------------------------- lifecycle
    def restart(self, t: float, y: Sequence[float], args: tuple | None = None,
                f: list | None = None, new_step_size: bool = False) -> None:
        """Start afresh at ``(t, y)`` (e.g. after the inputs changed); ``f`` is
        ``fun(y, *args)`` when the caller has it already.

        The proposed step size :attr:`h` is kept: the state is continuous across a
        restart (only the inputs jump), so the last accepted step's proposal is a better
        start than a guess, and the error control corrects it if it is not. With
        ``new_step_size`` (or when there is no proposal yet) Hairer's starting step is
        computed instead (one more evaluation).
        """
        if args is not None:
            self.args = tuple(args)
        self.t = float(t)
        self.y = [float(v) for v in y]
        self.f = list(f) if f is not None else self._eval(self.y)
        self.t_old = self.t
        self.y_old = list(self.y)
        self.h_used = 0.0
        self.K: tuple | None = None
        self._Q: list | None = None
        if new_step_size or not self.h > 0.0:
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
        # a step that would leave a sliver (< 5 %) before h_limit is stretched to it
        # (even past h_max): the sliver would cost a whole step, or underflow
        truncated = h_limit < 1.05 * h_prop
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
        """Restore what :meth:`get_state` returned. The state may come from a file: every
        number is checked (finite, the right count, step sizes >= 0, tolerances > 0)
        before anything changes; ValueError says what is wrong."""
        n = len(self.y)
        t, t_old = _number(st["t"], "t"), _number(st["t_old"], "t_old")
        y, f = _numbers(st["y"], n, "y"), _numbers(st["f"], n, "f")
        y_old = _numbers(st["y_old"], n, "y_old")
        h, h_used = _number(st["h"], "h", 0.0), _number(st["h_used"], "h_used", 0.0)
        K = None if st["K"] is None else tuple(
            _numbers(k, n, "K") for k in _items(st["K"], 7, "K"))
        args = tuple(_numbers(st["args"], len(self.args), "args"))
        rtol, atol = _number(st["rtol"], "rtol", 0.0, True), _number(st["atol"], "atol", 0.0,
                                                                        True)
        h_max = st["h_max"]
        if not (h_max == math.inf or _number(h_max, "h_max", 0.0, True)):
            raise ValueError(f"h_max = {h_max!r} in the state is not > 0")
        counts = [_count(st[k], k) for k in ("n_steps", "n_rejected", "n_evals")]
        if t_old > t:
            raise ValueError("t_old > t in the integrator state")
        self.t, self.y, self.f, self.h, self.t_old, self.y_old = t, y, f, h, t_old, y_old
        self.h_used, self.K, self._Q, self.args = h_used, K, None, args
        self.rtol, self.atol, self.h_max = rtol, atol, float(h_max)
        self.n_steps, self.n_rejected, self.n_evals = counts


#: why Stepper.advance fails at a NaN event function (stepper.c: ST_FAIL_DOMAIN)
EVENT_NAN = "the motion left the model's domain (an event function is not a number)"

def _number(x, what: str, lo: float | None = None, open_lo: bool = False) -> float:
    """A finite number of a saved state (>= lo, or > lo with open_lo), else ValueError."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or (
            lo is not None and (x <= lo if open_lo else x < lo)):
        raise ValueError(f"{what} = {x!r} in the state is not a finite number"
                         + ("" if lo is None else f" {'>' if open_lo else '>='} {lo!r}"))
    return float(x)


def _items(x, n: int, what: str) -> list:
    if not isinstance(x, list) or len(x) != n:
        raise ValueError(f"{what} in the state is not a list of {n} items")
    return x


def _numbers(x, n: int, what: str) -> list:
    return [_number(v, what) for v in _items(x, n, what)]


def _count(x, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < 0:
        raise ValueError(f"{what} = {x!r} in the state is not a count")
    return x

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


class Extrapolation:
    """Gragg-Bulirsch-Stoer extrapolation of the explicit midpoint rule (order ``2 k``).

    For a step H the midpoint rule runs with ``n_j = 2 j`` substeps (j = 1..k), and
    Aitken-Neville extrapolation in ``h^2`` of the end values gives ``T_kk`` (order
    2k); ``T_kk - T_k,k-1`` estimates the error. Costs ``k^2 + 1`` evaluations per
    step (50 at the default k = 7) but takes steps of the order of the motion's own
    time scale: for long communication intervals it is several times cheaper than
    :class:`DormandPrince45` at the same tolerance. It has no dense output, so the
    :class:`Stepper` uses it only for intervals it integrates to their end.
    """

    def __init__(self, fun: Callable[..., list], rtol: float = 1e-8, atol: float = 1e-10,
                 h_max: float = math.inf, k: int = 7) -> None:
        if not (rtol > 0.0 and atol > 0.0 and h_max > 0.0 and k >= 2):
            raise ValueError("rtol, atol, h_max must be > 0 and k >= 2")
        self.fun = fun
        self.rtol, self.atol, self.h_max, self.k = float(rtol), float(atol), float(h_max), k
        self.h = 0.0  # proposed step (0: none yet)
        self.n_steps = self.n_rejected = self.n_evals = 0
        seq = [2 * (j + 1) for j in range(k)]
        self._seq = seq
        # Aitken-Neville factors 1 / ((n_j / n_{j-l})^2 - 1)
        self._fac = [[1.0 / ((seq[j] / seq[j - l]) ** 2 - 1.0) for l in range(1, j + 1)]
                     for j in range(k)]

    def step(self, t: float, y: list, f0: list, args: tuple, h_limit: float,
             h_guess: float, watch: Callable[[list, list], bool] | None = None
             ) -> tuple[float, list, bool]:
        """One accepted step from ``(t, y)`` (``f0 = fun(y)``) of size ``<= h_limit``.

        ``h_guess`` is used when no step was proposed yet. ``watch(z, f(z))`` is called
        at the ``2 k - 1`` inner points of the finest midpoint sequence of the accepted
        step (a coarse look inside the step, e.g. for a sign change of an event
        function that returns before the step's end). Returns ``(t_new, y_new,
        flagged)``, ``flagged`` when ``watch`` returned True at an inner point.
        """
        fun, rtol, atol = self.fun, self.rtol, self.atol
        h_prop = min(self.h if self.h > 0.0 else h_guess, self.h_max)
        # no sliver before h_limit (see DormandPrince45)
        truncated = h_limit < 1.05 * h_prop
        H = h_limit if truncated else h_prop
        h_min = 16.0 * math.ulp(max(abs(t), 1.0))
        inv_n = 1.0 / len(y)
        expo = 1.0 / (2 * self.k - 1)
        while True:
            if H < h_min:
                raise StepFailure(f"step size underflow at t = {t!r} (h = {H!r})")
            table: list[list] = []
            flagged = False
            last = len(self._seq) - 1
            for j, n in enumerate(self._seq):
                h = H / n
                h2 = 2.0 * h
                z0 = y
                z1 = [a + h * b for a, b in zip(y, f0)]
                look = watch is not None and j == last
                for _ in range(n - 1):
                    fz = fun(z1, *args)
                    if look and not flagged:
                        flagged = watch(z1, fz)
                    z0, z1 = z1, [a + h2 * b for a, b in zip(z0, fz)]
                self.n_evals += n - 1
                row = [z1]
                prev = table[j - 1] if j else None
                for l, c in enumerate(self._fac[j]):
                    tl = row[l]
                    row.append([a + (a - b) * c for a, b in zip(tl, prev[l])])
                table.append(row)
            y_new, y_low = table[-1][-1], table[-1][-2]
            acc = 0.0
            for a, b, c in zip(y, y_new, y_low):
                sc = atol + rtol * max(abs(a), abs(b))
                e = (b - c) / sc
                acc += e * e
            err = math.sqrt(acc * inv_n)
            if err <= 1.0:
                factor = 4.0 if err == 0.0 else min(4.0, 0.94 * (0.65 / err) ** expo)
                h_next = H * factor
                self.h = max(h_next, h_prop) if truncated else h_next
                self.n_steps += 1
                return t + H, y_new, flagged
            self.n_rejected += 1
            factor = 0.25 if err != err or math.isinf(err) else max(
                0.25, 0.94 * (0.65 / err) ** expo)
            H *= factor
            truncated = False
            h_prop = H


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

    With an :class:`Extrapolation` solver, a communication interval of at least
    ``long_interval`` seconds (and longer than two Dormand-Prince steps) is
    integrated by extrapolation to its end instead: fewer, larger steps. When an
    event function changes sign in such a step, that step's interval is redone with
    Dormand-Prince to locate the event on its dense output.
    """

    def __init__(self, solver: DormandPrince45, events: Sequence[Event] = (),
                 extrapolation: Extrapolation | None = None,
                 long_interval: float = 0.05) -> None:
        self.solver = solver
        self.events = list(events)
        self.extrapolation = extrapolation
        self.long_interval = float(long_interval)
        self.t_comm = solver.t
        self.y_comm = list(solver.y)
        self.lookahead = False
        self._inputs_changed = False  # set_inputs() ran since the last advance()
        self.event_pending: tuple[int, float, list] | None = None
        # event function values at the solver's (y, f) after its last step, and that f
        self._g_end: list = []
        self._g_end_f: list | None = None

    def reset(self, t: float, y: Sequence[float], args: tuple) -> None:
        """Start afresh at ``(t, y)``, forgetting the step-size history."""
        self.solver.restart(t, y, args, new_step_size=True)
        if self.extrapolation is not None:
            self.extrapolation.h = 0.0
        self.t_comm = self.solver.t
        self.y_comm = list(self.solver.y)
        self.lookahead = False
        self._inputs_changed = False
        self.event_pending = None

    def _g(self, ev: Event, y: list) -> float:
        return ev.g(y, self.solver.fun(y, *self.solver.args))

    def advance(self, t_end: float, args: tuple) -> Event | None:
        args = tuple(args)
        span = t_end - self.t_comm
        if (self.extrapolation is not None and self.event_pending is None
                and span >= self.long_interval and span > 2.0 * self.solver.h):
            return self._advance_long(t_end, args)
        return self._advance_dopri(t_end, args, allow_lookahead=True)

    def set_inputs(self, args: tuple) -> list:
        """New inputs from the communication point on; returns the derivative there.

        :meth:`advance` does this itself when its ``args`` differ; a caller that needs
        the derivative at the new inputs first (to check them) calls it before, and the
        solver's restart evaluates the right-hand side only once.
        """
        args = tuple(args)
        sv = self.solver
        if args != sv.args:
            if sv.t != self.t_comm:  # a look-ahead step ran past t_comm: cut it there
                sv.restart(self.t_comm, self.y_comm, args)
            else:
                sv.set_args(args)
            self.event_pending = None
            self._inputs_changed = True
        return sv.f

    def _advance_dopri(self, t_end: float, args: tuple, allow_lookahead: bool) -> Event | None:
        sv = self.solver
        if args != sv.args:
            self.set_inputs(args)
        if self._inputs_changed:  # steps are cut at t_end until the inputs settle again
            self._inputs_changed = False
            self.lookahead = False
        else:
            self.lookahead = allow_lookahead
        events = self.events
        # event functions at the step start, computed when a step is taken; those at the
        # end of the last step are reused while the derivative there is still valid
        # (constant inputs: two event evaluations, 10.7k instructions, less per step)
        g_old = self._g_end if self._g_end_f is sv.f else None
        while True:
            pend = self.event_pending
            if pend is not None and pend[1] <= t_end:
                self.t_comm, self.y_comm = pend[1], list(pend[2])
                sv.restart(pend[1], pend[2], args)
                self.event_pending = None
                return self.events[pend[0]]
            if sv.t >= t_end or pend is not None:
                break
            if g_old is None:
                g_old = [ev.g(sv.y, sv.f) for ev in events]
            sv.step(math.inf if self.lookahead else t_end - sv.t)
            for i, ev in enumerate(events):
                g_new = ev.g(sv.y, sv.f)
                if g_new != g_new:
                    raise FloatingPointError(EVENT_NAN)
                if (g_old[i] > 0.0) != (g_new > 0.0):
                    te = self._locate(ev, g_old[i], sv.t_old, sv.t)
                    self.event_pending = (i, te, sv.dense(te))
                    break
                g_old[i] = g_new
            else:
                self._g_end, self._g_end_f = g_old, sv.f
        if sv.t == t_end:
            self.y_comm = sv.y  # (the solver replaces its lists, never mutates them)
        else:
            self.y_comm = sv.dense(t_end)
        self.t_comm = t_end
        return None

    def _advance_long(self, t_end: float, args: tuple) -> Event | None:
        """``[t_comm, t_end]`` by extrapolation steps cut at ``t_end`` (no look-ahead)."""
        sv, ex, events = self.solver, self.extrapolation, self.events
        fun = sv.fun
        t, y = self.t_comm, list(self.y_comm)
        f = sv.f if (sv.t == t and sv.args == args) else fun(y, *args)
        g_old = [ev.g(y, f) for ev in events]
        signs = [g > 0.0 for g in g_old]
        funcs = [ev.g for ev in events]

        def watch(z: list, fz: list) -> bool:
            # an event function with another sign than at the step's start (NaN counts)
            for g, sg in zip(funcs, signs):
                v = g(z, fz)
                if (v > 0.0) != sg or v != v:
                    return True
            return False

        while t < t_end:
            t_new, y_new, flagged = ex.step(t, y, f, args, t_end - t, h_guess=10.0 * sv.h,
                                            watch=watch if events else None)
            f_new = fun(y_new, *args)
            g_new = [ev.g(y_new, f_new) for ev in events]
            if flagged or any((a > 0.0) != (b > 0.0) or b != b for a, b in zip(g_old, g_new)):
                # an event in this step (or a sign change inside it): redo the step's
                # interval with Dormand-Prince to locate the event on its dense output
                sv.restart(t, y, args, f)
                self.t_comm, self.y_comm = t, y
                self.event_pending = None
                hit = self._advance_dopri(t_new, args, allow_lookahead=False)
                if hit is not None:
                    return hit
                t_new, y_new, f_new = self.t_comm, self.y_comm, sv.f
                g_new = [ev.g(y_new, f_new) for ev in events]
            t, y, f, g_old = t_new, y_new, f_new, g_new
            signs[:] = [g > 0.0 for g in g_old]
        sv.restart(t_end, y, args, f)
        self.t_comm, self.y_comm = t_end, list(y)
        self.lookahead = False
        self._inputs_changed = False
        self.event_pending = None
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
        ex = self.extrapolation
        return {
            "solver": self.solver.get_state(), "t_comm": self.t_comm,
            "y_comm": list(self.y_comm), "lookahead": self.lookahead,
            "event_pending": None if pend is None else [pend[0], pend[1], list(pend[2])],
            "extrapolation": None if ex is None else [ex.h, ex.n_steps, ex.n_rejected,
                                                       ex.n_evals],
        }

    def set_state(self, st: dict) -> None:
        """Restore what :meth:`get_state` returned, every field checked first
        (ValueError); on a refusal the stepper is unchanged."""
        n = len(self.y_comm)
        t_comm = _number(st["t_comm"], "t_comm")
        y_comm = _numbers(st["y_comm"], n, "y_comm")
        if not isinstance(st["lookahead"], bool):
            raise ValueError("lookahead in the state is not a boolean")
        pend = st["event_pending"]
        if pend is not None:
            pend = _items(pend, 3, "event_pending")
            i = _count(pend[0], "the pending event")
            if i >= len(self.events):
                raise ValueError(f"pending event {i} in the state: there are {len(self.events)}")
            pend = (i, _number(pend[1], "the pending event's time"),
                    _numbers(pend[2], n, "the pending event's state"))
        ex, saved = self.extrapolation, st.get("extrapolation")
        if ex is not None and saved is not None:
            saved = _items(saved, 4, "extrapolation")
            saved = [_number(saved[0], "the extrapolation step", 0.0),
                     *(_count(v, "an extrapolation counter") for v in saved[1:])]
        solver = self.solver
        backup = solver.get_state()
        solver.set_state(st["solver"])
        if t_comm > solver.t:
            solver.set_state(backup)
            raise ValueError("t_comm is after the integrator's time in the state")
        self.t_comm, self.y_comm, self.lookahead = t_comm, y_comm, st["lookahead"]
        self._inputs_changed = False
        self.event_pending = pend
        if ex is not None and saved is not None:
            ex.h = saved[0]
            ex.n_steps, ex.n_rejected, ex.n_evals = saved[1:]
