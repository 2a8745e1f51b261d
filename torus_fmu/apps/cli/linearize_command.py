"""``torus-fmu linearize``: A, B, C, D of a Model Exchange FMU, its eigenvalues, CSV/JSON.

``torus-fmu linearize FMU --phi 18deg --speed 130deg/s`` trims the rolling torus to the
steady turn at that roll angle and pitch rate (or ``--speed 2.5``: forward speed in m/s;
``--branch blue`` for the rapid turn) through the FMU's derivatives and linearizes there;
without ``--phi`` it linearizes at the FMU's initial state with ``--state`` / ``--input``
overrides (any ME FMU). Prints the matrices and the eigenvalues with natural frequency
and damping, and writes them (:meth:`torus_fmu.cosim.linearization.Linearization.write`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from torus_fmu.core.defaults import LINEARIZE_STEP

from .arguments import CLIError, assignments, positive, steady_turn_at, value_for

__all__ = ["add_linearize", "cmd_linearize"]

DEFAULT_FMU = Path("native") / "fmi2" / "RollingTorus.fmu"
REDUCED = ("phi", "phi_dot", "theta_dot", "psi_dot")


def add_linearize(add: Callable[..., argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Register the ``linearize`` subcommand through the CLI's ``add(name, func, help)``."""
    p = add("linearize", cmd_linearize,
            "linearize a Model Exchange FMU (A, B, C, D; eigenvalues with frequency and "
            "damping; CSV and JSON), at a steady turn of the torus (--phi, --speed) or a "
            "given state")
    p.add_argument("fmu", nargs="?",
                   help=f"the FMU (default: DIST/{DEFAULT_FMU.as_posix()}, the native one "
                        "with exact directional derivatives)")
    p.add_argument("--phi", help="roll angle of the steady turn, e.g. 18deg (rad without a "
                                 "unit)")
    p.add_argument("--speed", help="of the steady turn: forward speed in m/s (2.5) or the "
                                   "pitch rate's magnitude in deg/s (130deg/s)")
    p.add_argument("--branch", choices=("green", "blue"), default="green",
                   help="green: the usual turn (smaller yaw rate), blue: the rapid one")
    p.add_argument("--state", action="append", metavar="NAME=VALUE",
                   help="state value, e.g. phi=5deg (repeatable)")
    p.add_argument("--input", action="append", metavar="NAME=VALUE",
                   help="input value, e.g. tau_drive=0.5 (repeatable)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="parameter (start value) set before initialization (repeatable)")
    p.add_argument("--method", choices=("auto", "directional", "differences"), default="auto",
                   help="directional derivatives when the FMU provides them (auto), or "
                        "central differences")
    p.add_argument("--step", type=positive, default=LINEARIZE_STEP,
                   help=f"relative step of the central differences ({LINEARIZE_STEP:g})")
    p.add_argument("--reduced", action="store_true",
                   help="print and write only the paper's states (6): phi, phi_dot, "
                        "theta_dot, psi_dot")
    p.add_argument("--out", default=str(Path("results") / "linearize"),
                   help="output folder (results/linearize)")
    return p


def _values(lin, items, what: str) -> dict[str, float]:
    out = {}
    for name, a in assignments(items, what).items():
        if name not in lin.vars:
            raise CLIError(f"{what} '{a.item}': the FMU has no variable {name!r}")
        out[name] = value_for(what, a, lin.vars[name], lin.md)
    return out


def _matrix(name: str, mat: np.ndarray, rows, cols) -> str:
    w = max([len(c) for c in cols] + [12])
    lines = [f"{name} ({len(rows)} x {len(cols)}):",
             " " * 12 + "".join(f"{c:>{w + 1}}" for c in cols)]
    for r, row in zip(rows, mat):
        lines.append(f"{r:>12}" + "".join(f"{v:>{w + 1}.6g}" for v in row))
    return "\n".join(lines)


def cmd_linearize(args: argparse.Namespace) -> int:
    from torus_fmu.cosim.linearization import FMULinearizer

    fmu = Path(args.fmu) if args.fmu else Path(args.dist) / DEFAULT_FMU
    if not fmu.exists():
        raise CLIError(f"{fmu} does not exist: run 'torus-fmu build'"
                           + ("" if args.fmu else " (or give the FMU)"))
    if not args.step > 0.0:
        raise CLIError("--step must be > 0")
    if (args.phi is None) != (args.speed is None):
        raise CLIError("a steady turn needs both --phi and --speed")
    try:
        lin = FMULinearizer(fmu, method=args.method, step=args.step)
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    try:
        params = _values(lin, args.param, "--param")
        if params:  # parameters are set before initialization: a fresh instance
            lin.close()
            lin = FMULinearizer(fmu, parameters=params, method=args.method, step=args.step)
        x = _values(lin, args.state, "--state")
        u = _values(lin, args.input, "--input")
        if args.phi is not None:
            phi, at = steady_turn_at(args.phi, args.speed)
            try:
                turn = lin.steady_turn(phi, branch=args.branch, **at)
            except ValueError as exc:
                raise CLIError(str(exc)) from exc
            print(f"steady turn ({args.branch}): phi = {math.degrees(turn['phi']):.6g} deg, "
                  f"theta_dot = {math.degrees(turn['theta_dot']):.8g} deg/s, psi_dot = "
                  f"{math.degrees(turn['psi_dot']):.8g} deg/s (residual der(phi_dot) = "
                  f"{turn['residual']:.3g} rad/s2)")
            x = {**x, **{n: turn[n] for n in REDUCED}}
        missing = [n for n in x if n not in lin.states]
        if missing:
            raise CLIError(f"--state: {', '.join(missing)} not a continuous state of "
                               f"the FMU ({', '.join(lin.states)})")
        result = lin.linearize(x, u)
    finally:
        lin.close()
    if args.reduced:
        if not set(REDUCED) <= set(result.states):
            raise CLIError(f"--reduced: the FMU's states are {', '.join(result.states)}")
        result = result.select(states=REDUCED)
    how = result.method + (f" (relative step {result.step:g})" if result.step else
                           " (exact, from the FMU)")
    print(f"{fmu}: linearized by {how}")
    for name, mat, rows, cols in (("A", result.A, result.states, result.states),
                                  ("B", result.B, result.states, result.inputs),
                                  ("C", result.C, result.outputs, result.states),
                                  ("D", result.D, result.outputs, result.inputs)):
        print(_matrix(name, mat, rows, cols))
    print("eigenvalues:            real          imag   wn (rad/s)   f (Hz)   damping")
    modes = sorted(result.modes(), key=lambda m: (m["real"], m["imag"]))
    zero = 1e-9 * max([m["wn"] for m in modes] + [1e-300])  # round-off zeros
    for m in modes:
        note = "  (unstable)" if m["real"] > zero else ""
        print(f"  {m['real']:>24.10g} {m['imag']:>13.8g} {m['wn']:>12.6g} {m['hz']:>8.4g} "
              f"{m['damping']:>9.4g}{note}")
    paths = result.write(args.out)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
