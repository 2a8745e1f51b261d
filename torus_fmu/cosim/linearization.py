"""Linearize any FMI 2.0 / 3.0 Model Exchange FMU: ``A, B, C, D`` at a state and input.

``dx/dt = f(x, u)``, ``y = g(x, u)`` linearized at ``(x0, u0)``::

    A = df/dx,  B = df/du,  C = dg/dx,  D = dg/du

taken through the FMU's own functions, as a toolchain sees it (fmpy's low-level API):

* from **directional derivatives** (``fmi2GetDirectionalDerivative`` /
  ``fmi3GetDirectionalDerivative``: one call per state and input, each giving a whole
  column) when the model description says the FMU provides them
  (``providesDirectionalDerivative(s)``) -- our native RollingTorus and
  SteeringController give them exact to round-off;
* else from **central differences** of ``getDerivatives`` and the outputs, step
  ``h_j = step * max(1, |z_j|)`` per state or input ``z_j`` (error O(h^2)).

:class:`Linearization` says which (``method``, ``step``), carries the names of the
states, inputs and outputs with the matrices, computes the eigenvalues with their
natural frequency and damping, converts to a python-control ``StateSpace``
(:meth:`Linearization.to_statespace`, when python-control is installed) and writes CSV /
JSON. :class:`FMULinearizer` keeps one instance for many operating points;
:meth:`FMULinearizer.steady_turn` trims the rolling torus to a steady turn (eq. (10))
through the FMU's derivatives alone. The CLI is ``torus-fmu linearize``
(:mod:`torus_fmu.apps.cli.linearize_command`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torus_fmu.core.defaults import LINEARIZE_STEP

from .fmi_driver import extracted  # once per process, removed at the end

__all__ = ["FMULinearizer", "Linearization", "critical_speeds", "interconnect", "linearize",
           "modes", "roll_lambda_squared", "stability_chart"]

#: default relative step of the central differences (error ~ h^2 f''' vs eps / h): the
#: one of torus_fmu.core.defaults
STEP = LINEARIZE_STEP


def modes(eigenvalues: Sequence[complex]) -> list[dict]:
    """Eigenvalue, natural frequency ``|lambda|`` (rad/s and Hz), damping ratio
    ``-Re(lambda) / |lambda|`` (1 for a zero eigenvalue's convention: 0/0 -> nan) and
    stability of each eigenvalue."""
    out = []
    for lam in eigenvalues:
        lam = complex(lam)
        wn = abs(lam)
        out.append({"eigenvalue": lam, "real": lam.real, "imag": lam.imag, "wn": wn,
                    "hz": wn / (2.0 * math.pi),
                    "damping": -lam.real / wn if wn > 0.0 else math.nan,
                    "stable": lam.real < 0.0})
    return out


@dataclass
class Linearization:
    """``A, B, C, D`` of an FMU at ``(x, u)``, with the names of its states, inputs and
    outputs and how the derivatives were taken."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    x: np.ndarray
    u: np.ndarray
    #: "directional derivatives" or "central differences"
    method: str
    #: the relative step of the central differences (None for directional derivatives)
    step: float | None = None
    #: the FMU's derivative vector at (x, u) (zero at an equilibrium)
    dx: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A)

    def modes(self) -> list[dict]:
        """:func:`modes` of A's eigenvalues."""
        return modes(self.eigenvalues())

    def select(self, states: Sequence[str] | None = None, inputs: Sequence[str] | None = None,
               outputs: Sequence[str] | None = None) -> Linearization:
        """The sub-system of these states, inputs and outputs (by name; default all): e.g.
        the torus's reduced (6), states ``phi, phi_dot, theta_dot, psi_dot``."""
        si = [self.states.index(n) for n in (states or self.states)]
        ui = [self.inputs.index(n) for n in (inputs or self.inputs)]
        oi = [self.outputs.index(n) for n in (outputs or self.outputs)]
        return Linearization(self.A[np.ix_(si, si)], self.B[np.ix_(si, ui)],
                             self.C[np.ix_(oi, si)], self.D[np.ix_(oi, ui)],
                             tuple(self.states[i] for i in si),
                             tuple(self.inputs[i] for i in ui),
                             tuple(self.outputs[i] for i in oi), self.x[si], self.u[ui],
                             self.method, self.step,
                             self.dx[si] if len(self.dx) else self.dx)

    def to_statespace(self):
        """A python-control ``StateSpace`` with the state, input and output names."""
        try:
            import control
        except ImportError as exc:  # an optional capability
            raise ImportError("to_statespace needs python-control: pip install control"
                              ) from exc
        return control.ss(self.A, self.B, self.C, self.D, states=list(self.states),
                          inputs=list(self.inputs), outputs=list(self.outputs))

    def to_dict(self) -> dict:
        """JSON-ready: the matrices, names, operating point, method and the modes."""
        return {"method": self.method, "step": self.step,
                "states": list(self.states), "inputs": list(self.inputs),
                "outputs": list(self.outputs), "x": self.x.tolist(), "u": self.u.tolist(),
                "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
                "D": self.D.tolist(),
                "eigenvalues": [{**m, "eigenvalue": [m["real"], m["imag"]]}
                                for m in self.modes()]}

    def write(self, out_dir: str | Path, stem: str = "linearization") -> list[Path]:
        """``<stem>.json`` (everything) and ``<stem>_{A,B,C,D}.csv`` (a header row of the
        column names, the row name first in each row), ``<stem>_eigenvalues.csv``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / f"{stem}.json"]
        paths[0].write_text(json.dumps(self.to_dict(), indent=1, allow_nan=True) + "\n")
        blocks = {"A": (self.A, self.states, self.states),
                  "B": (self.B, self.states, self.inputs),
                  "C": (self.C, self.outputs, self.states),
                  "D": (self.D, self.outputs, self.inputs)}
        for name, (mat, rows, cols) in blocks.items():
            p = out / f"{stem}_{name}.csv"
            lines = [",".join(["", *cols])]
            lines += [",".join([r, *(repr(float(v)) for v in mat[i])])
                      for i, r in enumerate(rows)]
            p.write_text("\n".join(lines) + "\n")
            paths.append(p)
        p = out / f"{stem}_eigenvalues.csv"
        lines = ["real,imag,wn_rad_s,frequency_hz,damping,stable"]
        lines += [f"{m['real']!r},{m['imag']!r},{m['wn']!r},{m['hz']!r},{m['damping']!r},"
                  f"{m['stable']}" for m in self.modes()]
        p.write_text("\n".join(lines) + "\n")
        paths.append(p)
        return paths


class FMULinearizer:
    """One Model Exchange instance of an FMU, initialized, for linearizing at many points.

    ``parameters``: start values by name (set before initialization); ``outputs``: the
    output names of C and D (default every Real output); ``method``: ``"auto"``
    (directional derivatives when provided, else central differences), ``"directional"``
    or ``"differences"``; ``step``: the differences' relative step.
    """

    def __init__(self, fmu: str | Path, parameters: Mapping[str, float] | None = None,
                 outputs: Sequence[str] | None = None, method: str = "auto",
                 step: float = STEP) -> None:
        from fmpy import instantiate_fmu

        unzip, md = extracted(fmu)
        if md.modelExchange is None:
            raise ValueError(f"{fmu}: not a Model Exchange FMU (linearize needs getDerivatives)")
        self.md = md
        self.version = 3 if md.fmiVersion.startswith("3") else 2
        provided = _provides_directional(unzip, self.version)
        if method not in ("auto", "directional", "differences"):
            raise ValueError(f"method {method!r}: auto, directional or differences")
        if method == "directional" and not provided:
            raise ValueError(f"{fmu}: the FMU does not provide directional derivatives "
                             "(use method='differences')")
        self.directional = provided if method == "auto" else method == "directional"
        self.step = step
        real = ("Real", "Float64")
        self.vars = {v.name: v for v in md.modelVariables}
        self.der_vr = [d.variable.valueReference for d in md.derivatives]
        self.states = tuple(d.variable.derivative.name for d in md.derivatives)
        self.state_vr = [self.vars[n].valueReference for n in self.states]
        self.inputs = tuple(v.name for v in md.modelVariables
                            if v.causality == "input" and v.type in real)
        self.input_vr = [self.vars[n].valueReference for n in self.inputs]
        if outputs is None:
            outputs = [v.name for v in md.modelVariables
                       if v.causality == "output" and v.type in real]
        self.outputs = tuple(outputs)
        self.output_vr = [self.vars[n].valueReference for n in self.outputs]
        self.n = len(self.states)
        self.f = instantiate_fmu(unzip, md, fmi_type="ModelExchange")
        self._set(parameters or {})
        if self.version == 2:
            self.f.setupExperiment(startTime=0.0)
            self.f.enterInitializationMode()
            self.f.exitInitializationMode()
            while self.f.newDiscreteStates()[0]:
                pass
        else:
            self.f.enterInitializationMode(startTime=0.0)
            self.f.exitInitializationMode()
            while self.f.updateDiscreteStates()[0]:
                pass
        self.f.enterContinuousTimeMode()
        self._x = np.zeros(self.n)
        self._dx = np.zeros(self.n)
        self._px = self._x.ctypes.data_as(_double_p())
        self._pdx = self._dx.ctypes.data_as(_double_p())
        self.f.getContinuousStates(self._px, self.n)
        self.x0 = self._x.copy()

    def close(self) -> None:
        """Terminate and free the instance."""
        if self.f is not None:
            self.f.terminate()
            self.f.freeInstance()
            self.f = None

    def __enter__(self) -> FMULinearizer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ evaluation
    def _set(self, values: Mapping[str, float]) -> None:
        if values:
            vrs = [self.vars[n].valueReference for n in values]
            vals = [float(v) for v in values.values()]
            (self.f.setReal if self.version == 2 else self.f.setFloat64)(vrs, vals)

    def _get(self, vrs: Sequence[int]) -> np.ndarray:
        if not vrs:
            return np.zeros(0)
        return np.array((self.f.getReal if self.version == 2 else self.f.getFloat64)(vrs))

    def state_vector(self, x: Mapping[str, float] | Sequence[float] | None = None) -> np.ndarray:
        """A full state vector: a sequence as it is, a mapping over the initial state."""
        if x is None:
            return self.x0.copy()
        if isinstance(x, Mapping):
            out = self.x0.copy()
            for name, value in x.items():
                out[self.states.index(name)] = float(value)
            return out
        return np.asarray(x, dtype=float).copy()

    def input_vector(self, u: Mapping[str, float] | Sequence[float] | None = None) -> np.ndarray:
        """A full input vector (missing inputs 0)."""
        if u is None:
            return np.zeros(len(self.inputs))
        if isinstance(u, Mapping):
            out = np.zeros(len(self.inputs))
            for name, value in u.items():
                out[self.inputs.index(name)] = float(value)
            return out
        return np.asarray(u, dtype=float).copy()

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(f(x, u), g(x, u))``: the derivatives and the outputs."""
        self._x[:] = x
        self.f.setContinuousStates(self._px, self.n)
        if len(self.inputs):
            (self.f.setReal if self.version == 2 else self.f.setFloat64)(
                self.input_vr, [float(v) for v in u])
        if self.version == 2:
            self.f.getDerivatives(self._pdx, self.n)
        else:
            self.f.getContinuousStateDerivatives(self._pdx, self.n)
        return self._dx.copy(), self._get(self.output_vr)

    def _directional(self, known: int) -> np.ndarray:
        unknowns = self.der_vr + self.output_vr
        if self.version == 2:
            return np.array(self.f.getDirectionalDerivative(unknowns, [known], [1.0]))
        return np.array(self.f.getDirectionalDerivative(unknowns, [known], [1.0],
                                                        len(unknowns)))

    def linearize(self, x: Mapping[str, float] | Sequence[float] | None = None,
                  u: Mapping[str, float] | Sequence[float] | None = None) -> Linearization:
        """``A, B, C, D`` at ``(x, u)`` (defaults: the FMU's initial state, zero inputs)."""
        x0, u0 = self.state_vector(x), self.input_vector(u)
        dx, _ = self.evaluate(x0, u0)
        n, m, p = self.n, len(self.inputs), len(self.outputs)
        cols = []
        if self.directional:
            for vr in self.state_vr + self.input_vr:
                cols.append(self._directional(vr))
        else:
            z0 = np.concatenate([x0, u0])
            for j in range(n + m):
                h = self.step * max(1.0, abs(z0[j]))
                zp, zm = z0.copy(), z0.copy()
                zp[j] += h
                zm[j] -= h
                fp, gp = self.evaluate(zp[:n], zp[n:])
                fm, gm = self.evaluate(zm[:n], zm[n:])
                cols.append(np.concatenate([fp - fm, gp - gm]) / (2.0 * h))
            self.evaluate(x0, u0)  # leave the FMU at the operating point
        J = np.array(cols).T.reshape(n + p, n + m)
        return Linearization(J[:n, :n], J[:n, n:], J[n:, :n], J[n:, n:], self.states,
                             self.inputs, self.outputs, x0, u0,
                             "directional derivatives" if self.directional
                             else "central differences",
                             None if self.directional else self.step, dx)

    # ------------------------------------------------------------------ trim
    def steady_turn(self, phi: float, theta_dot: float | None = None,
                    speed: float | None = None, branch: str = "green",
                    tol: float = 1e-13) -> dict[str, float]:
        """The rolling torus's steady turn at roll ``phi`` (rad): ``phi_dot = 0``, zero
        torques, and the yaw rate ``psi_dot`` that makes ``der(phi_dot)`` vanish (eq.
        (10)), at the pitch rate ``theta_dot`` (rad/s) or at the forward ``speed``
        (m/s, the FMU's output; the pitch rate is solved for). ``branch``: "green" (the
        root of smaller ``|psi_dot|``, the usual turn) or "blue" (the rapid one). Found
        through the FMU's derivatives only (its states and the ``speed`` output by
        name): ``der(phi_dot)`` is a quadratic in ``psi_dot`` at ``phi_dot = 0``, fitted
        from three evaluations, its root polished by Newton's method. Returns the state
        (by name) and the residual; raises ValueError where no steady turn exists."""
        if branch not in ("green", "blue"):
            raise ValueError(f"branch {branch!r}: green or blue")
        if (theta_dot is None) == (speed is None):
            raise ValueError("give theta_dot or speed")
        if theta_dot is not None:
            return self._turn(phi, theta_dot, branch, tol)
        return self._turn_at_speed(phi, speed, branch, tol)

    def _residual(self, phi: float, thd: float, psid: float) -> float:
        x = self.state_vector({"phi": phi, "phi_dot": 0.0, "theta_dot": thd,
                               "psi_dot": psid})
        dx, _ = self.evaluate(x, np.zeros(len(self.inputs)))
        return float(dx[self.states.index("phi_dot")])

    def turn_quadratic(self, phi: float, thd: float) -> tuple[float, float, float]:
        """``(a, b, c)`` of ``der(phi_dot) = a psi_dot^2 + b psi_dot + c`` at roll ``phi``,
        pitch rate ``thd``, ``phi_dot = 0`` and zero inputs (eq. (10) divided by I11),
        fitted exactly from three evaluations of the FMU's derivatives."""
        scale = max(abs(thd), 1.0)
        r0, rp, rm = (self._residual(phi, thd, w) for w in (0.0, scale, -scale))
        return (rp + rm - 2.0 * r0) / (2.0 * scale * scale), (rp - rm) / (2.0 * scale), r0

    def _turn(self, phi: float, thd: float, branch: str, tol: float) -> dict[str, float]:
        if not abs(phi) < 0.5 * math.pi:
            raise ValueError(f"no steady turn at phi = {phi!r} rad ({math.degrees(phi):.6g} "
                             "deg): a rolling wheel's roll angle is below 90 deg in "
                             "magnitude (at 90 deg it lies on the ground)")
        a, b, r0 = self.turn_quadratic(phi, thd)
        if a == 0.0:  # upright: straight running (at rest too, where b = c = 0)
            roots = [-r0 / b] if b != 0.0 else [0.0] if r0 == 0.0 else []
        else:
            disc = b * b - 4.0 * a * r0
            if disc < 0.0:
                raise ValueError(f"no steady turn at phi = {phi!r} rad, theta_dot = {thd!r} "
                                 "rad/s (below the critical pitch rate)")
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            roots = sorted([q / a, r0 / q] if q != 0.0 else [0.0, -b / a], key=abs)
        if not roots:
            raise ValueError(f"no steady turn at phi = {phi!r} rad")
        w = roots[0] if branch == "green" else roots[-1]
        for _ in range(8):  # Newton on the FMU's residual (secant slope from the fit)
            r = self._residual(phi, thd, w)
            slope = 2.0 * a * w + b
            if slope == 0.0 or abs(r) <= tol * max(1.0, abs(r0)):
                break
            w -= r / slope
        state = {"phi": phi, "phi_dot": 0.0, "theta_dot": thd, "psi_dot": w}
        return {**state, "residual": self._residual(phi, thd, w)}

    def _turn_at_speed(self, phi: float, v: float, branch: str, tol: float
                       ) -> dict[str, float]:
        k = self.outputs.index("speed") if "speed" in self.outputs else None
        if k is None:
            raise ValueError("steady_turn(speed=...) needs the FMU's output 'speed'")

        def speed_of(thd: float) -> float:
            t = self._turn(phi, thd, branch, tol)
            x = self.state_vector({n: t[n] for n in ("phi", "phi_dot", "theta_dot",
                                                     "psi_dot")})
            return float(self.evaluate(x, np.zeros(len(self.inputs)))[1][k]) - v

        # secant on the pitch rate, from the upright estimate v = -theta_dot h (h = -z)
        h = -float(self.evaluate(self.state_vector({"phi": 0.0}),
                                 np.zeros(len(self.inputs)))[1][self.outputs.index("z")]) \
            if "z" in self.outputs else 1.0
        t0, t1 = -v / h, -1.01 * v / h
        e0, e1 = speed_of(t0), speed_of(t1)
        for _ in range(50):
            if e1 == e0 or abs(e1) <= 1e-14 * max(1.0, abs(v)):
                break
            t0, t1, e0 = t1, t1 - e1 * (t1 - t0) / (e1 - e0), e1
            e1 = speed_of(t1)
        return self._turn(phi, t1, branch, tol)


def _provides_directional(unzip: str, version: int) -> bool:
    """The ModelExchange element's ``providesDirectionalDerivative`` (FMI 2.0) or
    ``providesDirectionalDerivatives`` (FMI 3.0; fmpy 0.3 does not read it)."""
    import xml.etree.ElementTree as ET

    me = ET.parse(Path(unzip) / "modelDescription.xml").getroot().find("ModelExchange")
    attr = "providesDirectionalDerivative" + ("s" if version == 3 else "")
    return me is not None and me.get(attr) in ("true", "1")


def _double_p():
    from ctypes import POINTER, c_double

    return POINTER(c_double)


def linearize(fmu: str | Path, x: Mapping[str, float] | Sequence[float] | None = None,
              u: Mapping[str, float] | Sequence[float] | None = None, *,
              parameters: Mapping[str, float] | None = None,
              outputs: Sequence[str] | None = None, method: str = "auto",
              step: float = STEP) -> Linearization:
    """``A, B, C, D`` of the Model Exchange FMU ``fmu`` at the state ``x`` and input ``u``
    (by name over the FMU's initial state and zero inputs, or full vectors): see
    :class:`FMULinearizer` for the arguments."""
    with FMULinearizer(fmu, parameters, outputs, method, step) as lin:
        return lin.linearize(x, u)


def interconnect(*systems: Linearization) -> Linearization:
    """The linearized system of FMUs connected by name, as the project's master connects
    them (:func:`torus_fmu.cosim.connect_by_name`): every input with the name of another
    system's output is fed by it; the other inputs stay inputs. States and outputs are
    the systems' own, prefixed ``<k>.`` by the system's position when names clash.
    Direct feedthrough is solved exactly (``y = (I - D M)^-1 (C x + D E r)``)."""
    names_out = [o for s in systems for o in s.outputs]
    clash = len(set(names_out)) < len(names_out) or len(
        {n for s in systems for n in s.states}) < sum(len(s.states) for s in systems)

    def label(k: int, n: str) -> str:
        return f"{k}.{n}" if clash else n

    def block(mats):
        rows = sum(m.shape[0] for m in mats)
        cols = sum(m.shape[1] for m in mats)
        out = np.zeros((rows, cols))
        r = c = 0
        for m in mats:
            out[r:r + m.shape[0], c:c + m.shape[1]] = m
            r, c = r + m.shape[0], c + m.shape[1]
        return out

    A, B = block([s.A for s in systems]), block([s.B for s in systems])
    C, D = block([s.C for s in systems]), block([s.D for s in systems])
    inputs = [(k, n) for k, s in enumerate(systems) for n in s.inputs]
    outputs = [(k, n) for k, s in enumerate(systems) for n in s.outputs]
    source = {}
    for j, (k, n) in enumerate(outputs):
        source.setdefault(n, []).append((k, j))
    M = np.zeros((len(inputs), len(outputs)))  # u = M y + E r
    external = []
    for i, (k, n) in enumerate(inputs):
        feeds = [j for kk, j in source.get(n, []) if kk != k]
        if len(feeds) > 1:
            raise ValueError(f"input {n!r} of system {k} has {len(feeds)} sources")
        if feeds:
            M[i, feeds[0]] = 1.0
        else:
            external.append(i)
    E = np.zeros((len(inputs), len(external)))
    for c, i in enumerate(external):
        E[i, c] = 1.0
    L = np.linalg.inv(np.eye(len(outputs)) - D @ M)
    Cy, Dy = L @ C, L @ D @ E
    Acl = A + B @ M @ Cy
    Bcl = B @ (M @ Dy + E)
    x = np.concatenate([s.x for s in systems])
    u_all = np.concatenate([s.u for s in systems])
    return Linearization(Acl, Bcl, Cy, Dy,
                         tuple(label(k, n) for k, s in enumerate(systems) for n in s.states),
                         tuple(label(*inputs[i]) for i in external),
                         tuple(label(k, n) for k, n in outputs), x, u_all[external],
                         " + ".join(sorted({s.method for s in systems})),
                         max((s.step for s in systems if s.step), default=None))


# ------------------------------------------------------------------ the paper's Fig. 3
#: the reduced states of (6), in the paper's order
REDUCED = ("phi", "phi_dot", "theta_dot", "psi_dot")


def roll_lambda_squared(A: np.ndarray) -> float:
    """``lambda^2`` of the non-zero eigenvalue pair of the reduced (6) at a steady turn,
    from its 4x4 Jacobian ``A`` alone: there the characteristic polynomial is
    ``lambda^2 (lambda^2 + E2)`` (trace and the odd coefficients vanish), ``E2`` the sum of
    the principal 2x2 minors, so ``lambda^2 = -E2`` -- no eigensolver."""
    e2 = 0.0
    for i in range(4):
        for j in range(i + 1, 4):
            e2 += A[i, i] * A[j, j] - A[i, j] * A[j, i]
    return -e2


def _reduced_a(lin: FMULinearizer, turn: dict[str, float]) -> np.ndarray:
    res = lin.linearize({n: turn[n] for n in REDUCED})
    return res.select(states=REDUCED).A


def stability_chart(fmu: str | Path | FMULinearizer, phis_deg=range(0, 41, 2),
                    n_speeds: int = 400, theta_dot_max_deg: float = 350.0):
    """The paper's Fig. 3 from an FMU: at each roll angle and pitch-rate magnitude on
    ``linspace(0, theta_dot_max_deg, n_speeds)`` (deg/s), both steady turns trimmed
    through the FMU (:meth:`FMULinearizer.steady_turn`) and the signed natural frequency
    (rad/s) of the FMU's Jacobian there (:func:`roll_lambda_squared`). Returns an
    :class:`torus_fmu.analysis.stability.StabilityChart` (``critical``: from
    :func:`critical_speeds`),
    to compare with :func:`torus_fmu.analysis.stability.stability_chart`."""
    from torus_fmu.analysis.stability import StabilityChart, signed_frequency

    lin = fmu if isinstance(fmu, FMULinearizer) else FMULinearizer(fmu)
    try:
        chart = StabilityChart.empty(phis_deg, n_speeds, theta_dot_max_deg)
        phis, speeds, psi, freq, critical = (chart.phis_deg, chart.speeds_deg, chart.psi_dot,
                                             chart.frequency, chart.critical)
        for i, phi_deg in enumerate(phis):
            phi = math.radians(phi_deg)
            crit = critical_pitch_rate(lin, phi)
            if phi_deg != 0.0:
                turn = lin.steady_turn(phi, theta_dot=-crit * (1.0 + 1e-12))
                critical[i] = (math.degrees(crit), turn["psi_dot"], signed_frequency(
                    roll_lambda_squared(_reduced_a(lin, turn))))
            for j, speed in enumerate(speeds):
                thd = -math.radians(speed)
                if abs(thd) < crit:
                    continue
                for branch in ("green", "blue") if phi_deg != 0.0 else ("green",):
                    try:
                        turn = lin.steady_turn(phi, theta_dot=thd, branch=branch)
                    except ValueError:
                        continue
                    psi[branch][i, j] = turn["psi_dot"]
                    freq[branch][i, j] = signed_frequency(
                        roll_lambda_squared(_reduced_a(lin, turn)))
        return chart
    finally:
        if lin is not fmu:
            lin.close()


def critical_pitch_rate(lin: FMULinearizer, phi: float) -> float:
    """Smallest |theta_dot| (rad/s) with a steady turn at roll ``phi``: where the
    discriminant of the FMU's quadratic (:meth:`FMULinearizer.turn_quadratic`) reaches 0
    (0 upright: straight running at any speed)."""
    from scipy.optimize import brentq

    if phi == 0.0:
        return 0.0

    def disc(speed: float) -> float:
        a, b, c = lin.turn_quadratic(phi, -speed)
        return b * b - 4.0 * a * c

    hi = 1.0
    while disc(hi) < 0.0:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"no steady turn at phi = {phi!r} rad below 1e6 rad/s")
    return brentq(disc, 0.0, hi, xtol=1e-14, rtol=1e-14) if disc(0.0) < 0.0 else 0.0


def critical_speeds(fmu: str | Path | FMULinearizer, phi: float, branch: str = "green",
                    speed_max: float = math.radians(350.0), n_scan: int = 200
                    ) -> list[float]:
    """|theta_dot| (rad/s) at roll ``phi``: the critical pitch rate (the slowest steady
    turn), then where the branch changes stability (``lambda^2`` of the FMU's Jacobian
    changes sign; a scan, then Brent's method) -- at 18 deg the paper's 107, 118, 152
    deg/s."""
    from scipy.optimize import brentq

    lin = fmu if isinstance(fmu, FMULinearizer) else FMULinearizer(fmu)
    try:
        crit = critical_pitch_rate(lin, phi)

        def lam2(speed: float) -> float:
            return roll_lambda_squared(_reduced_a(lin, lin.steady_turn(
                phi, theta_dot=-speed, branch=branch)))

        speeds = np.linspace(crit * (1.0 + 1e-9) + 1e-12, speed_max, n_scan)
        vals = [lam2(s) for s in speeds]
        out = [crit]
        for s0, v0, s1, v1 in zip(speeds, vals, speeds[1:], vals[1:]):
            if (v0 > 0.0) != (v1 > 0.0):
                out.append(brentq(lam2, s0, s1, xtol=1e-12, rtol=1e-12))
        return out
    finally:
        if lin is not fmu:
            lin.close()
