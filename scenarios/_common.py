"""Shared plumbing of the scenarios: FMU lookup, units and connections, output, plots.

SI units everywhere inside; degrees only on plot axes and in printed summaries.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.analysis import plotting
from torus_fmu.apps.cli.animate_command import add_view_options, require_views, views_for
from torus_fmu.apps.cli.arguments import ArgumentParser, CLIError, positive
from torus_fmu.apps.cli.arguments import finite as number
from torus_fmu.apps.scenario_registry import written_paths
from torus_fmu.cosim import CoSimResult, FMUNotFoundError, Unit
from torus_fmu.cosim.messages import EXIT_STATUS
from torus_fmu.cosim.systems import (
    CONTROLLER,
    TORUS,
    closed_loop,
    controller_unit,
    run,
    torus_unit,
)

__all__ = [
    "CONTROLLER",
    "NO_TORQUE",
    "arg_parser",
    "TORUS",
    "closed_loop",
    "controller_unit",
    "deg",
    "describe_end",
    "number",
    "positive",
    "execute",
    "figure",
    "measure_frequency",
    "measure_growth_rate",
    "out_path",
    "save_figure",
    "say_end",
    "torus_unit",
    "ground_track",
    "time_axes",
    "torque_panel",
    "run",
    "views",
    "write_result",
]

#: the inputs of an open-loop torus: no torques
NO_TORQUE = {f"{TORUS}.tau_drive": 0.0, f"{TORUS}.tau_steer": 0.0}


def deg(x: Any) -> Any:
    """Radians -> degrees (arrays or floats), for plot axes and summaries only."""
    return np.degrees(x)


def arg_parser(doc: str | None, duration: float, step: float,
               prog: str | None = None) -> argparse.ArgumentParser:
    """The command line every scenario shares: ``--out``, ``--dist``, ``--duration``,
    ``--step`` (each scenario adds its own options: every argument of its ``run``)."""
    p = ArgumentParser(prog=prog,
                                description=(doc or "").splitlines()[0] if doc else None,
                                epilog="Exit status: 0 done, 2 bad arguments or FMUs not "
                                       "built, 3 a run the scenario needs ended early.")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--dist", default="dist", help="folder of the built FMUs (dist)")
    p.add_argument("--duration", type=positive, default=duration,
                   help=f"simulated time in s ({duration:g})")
    p.add_argument("--step", dest="step_size", type=positive, default=step,
                   help=f"communication step in s ({step:g})")
    add_view_options(p)  # --animate, --html (torus_fmu.apps.viewer)
    return p


def views(args: argparse.Namespace, summary: Mapping[str, Any]) -> list[Path]:
    """The videos (``--animate``) and HTML viewers (``--html``) of a scenario's CSVs."""
    csvs = summary.get("csv") or []
    return views_for([csvs] if isinstance(csvs, str) else csvs, args.animate, args.html)


def out_path(out_dir: str | os.PathLike, name: str) -> Path:
    """``out_dir/name`` with ``out_dir`` created."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    return d / name


def describe_end(result: CoSimResult, stop_time: float, label: str = "") -> dict[str, Any]:
    """How a co-simulation run ended, from its FMUs' messages (:attr:`CoSimResult.end`):
    ``{"status": "completed" | "ended_early" | "failed", "end_time": s, "message": the
    cause in words, "warnings": the FMUs' warnings}``."""
    end = dataclasses.replace(result, stop_time=float(stop_time)).end
    return {"label": label, "status": end.status, "end_time": end.end_time,
            "stop_time": float(stop_time), "message": end.cause, "sentence": end.sentence,
            "warnings": result.warnings()}


def say_end(name: str, what: str, end: Mapping[str, Any]) -> None:
    """Print a run's FMU warnings and, when it did not reach its stop time, how it ended
    (cause and time): ``[name] what ended early at t = ... s ...``."""
    for w in end.get("warnings", ()):
        print(f"[{name}] {what}: {w}")
    if end["status"] != "completed":
        print(f"[{name}] {what} {end['sentence']}")


def model_description(fmu: Any) -> Any:
    from fmpy import read_model_description

    return read_model_description(str(fmu), validate=False)


def write_result(result: CoSimResult, out_dir: str | os.PathLike, name: str,
                 units: Sequence[Unit], stop_time: float, model: str,
                 inputs: Mapping[str, Any] | None = None) -> Path:
    """Write a run as ``out_dir/<name>.csv`` (fmpy's format) with its sidecar
    ``<name>.meta.json`` (:meth:`CoSimResult.write`)."""
    from torus_fmu.cosim.master import describe_inputs, run_metadata

    run = dataclasses.replace(result, stop_time=float(stop_time),
                              meta=result.meta or run_metadata(units))
    described = None if inputs is None else describe_inputs(inputs, "signal (see the scenario)")
    return run.write(out_path(out_dir, name + ".csv"), model=model, inputs=described)


def execute(parser: argparse.ArgumentParser, run_fn: Any, args: Any = None,
            **kwargs: Any) -> int:
    """Run a scenario for its command line: a missing FMU or a bad value is one line on
    stderr and exit status 2; then the views ``args`` asks for (``--animate``, ``--html``);
    otherwise the exit status from the summary (see
    :data:`torus_fmu.cosim.messages.EXIT_STATUS`: 3 when a run the scenario needs ended early)."""
    import sys

    try:
        if args is not None:  # before the run: a missing extra is said at once
            require_views(video=args.animate, html=args.html)
        summary = run_fn(**kwargs)
    except (FMUNotFoundError, ValueError, CLIError) as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    for path in written_paths(summary):  # what the run wrote, one path a line
        print(path)
    if args is not None:
        for path in views(args, summary):  # --animate / --html
            print(path)
    return EXIT_STATUS.get(summary.get("status", "completed"), 0)


def figure(nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Any, Any]:
    """A matplotlib figure in the project's style (:func:`torus_fmu.analysis.plotting.figure`)."""
    return plotting.figure(nrows, ncols, **kw)


def save_figure(fig: Any, out_dir: str | os.PathLike, name: str) -> Path:
    """Save ``fig`` as ``out_dir/<name>.png`` and close it."""
    return plotting.save(fig, out_path(out_dir, name + ".png"), dpi=110)


def time_axes(*axes: Any) -> None:
    """Label the x axis as time and draw the grid on each of ``axes``."""
    for a in axes:
        a.set_xlabel("time (s)")
        a.grid(True)


def torque_panel(ax: Any, result: CoSimResult, prefix: str = CONTROLLER) -> None:
    """The controller's steer and drive torques against time."""
    ax.plot(result.time, result[f"{prefix}.tau_steer"], label="tau_steer")
    ax.plot(result.time, result[f"{prefix}.tau_drive"], label="tau_drive")
    ax.set_ylabel("torque (N m)")
    ax.legend(fontsize=7)


def ground_track(ax: Any, result: CoSimResult, label: str = "", prefix: str = TORUS) -> None:
    """Centre-of-mass path and contact path on the ground (x north up, y east right)."""
    x, y = result[f"{prefix}.x"], result[f"{prefix}.y"]
    tag = f" {label}" if label else ""
    ax.plot(y, x, lw=1.2, label="centre of mass" + tag)
    if f"{prefix}.x_contact" in result.names:
        ax.plot(result[f"{prefix}.y_contact"], result[f"{prefix}.x_contact"], "--", lw=0.9,
                label="contact path" + tag)
    ax.plot(y[:1], x[:1], "ko", ms=4)
    ax.set_xlabel("y east (m)")
    ax.set_ylabel("x north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True)
    ax.legend(fontsize=7)


# ------------------------------------------------------------------ measurements
def measure_frequency(t: np.ndarray, y: np.ndarray, t_from: float = 0.0) -> tuple[float, int]:
    """Angular frequency (rad/s) of an oscillation about zero, from its zero crossings.

    Crossing times by linear interpolation; ``omega = pi (n - 1) / (t_last - t_first)``
    for ``n`` crossings (half periods). Returns ``(omega, n)``; ``(nan, n)`` with < 3.
    """
    sel = t >= t_from
    t, y = t[sel], y[sel]
    s = np.sign(y)
    idx = np.nonzero((s[:-1] * s[1:]) < 0)[0]
    if len(idx) < 3:
        return math.nan, len(idx)
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return float(math.pi * (len(tc) - 1) / (tc[-1] - tc[0])), len(tc)


def measure_growth_rate(t: np.ndarray, y: np.ndarray, hi: float) -> tuple[float, float]:
    """Growth rate ``lambda`` (1/s) of a saddle mode from the start of a trajectory.

    Fits ``y(t) = A exp(lambda t) + B exp(-lambda t)`` (the linearized motion of a
    quantity that carries only the ``+-lambda`` pair) by least squares, relative weights,
    on the samples before ``|y|`` first exceeds ``hi`` (the linear regime); ``A, B`` by
    linear least squares for each trial ``lambda``, ``lambda`` by bounded scalar
    minimization. Returns ``(lambda, t_end_of_fit)``; ``(nan, nan)`` with < 10 samples.
    """
    from scipy.optimize import minimize_scalar

    over = np.nonzero(np.abs(y) > hi)[0]
    n = int(over[0]) if len(over) else len(y)
    if n < 10:
        return math.nan, math.nan
    ts, ys = t[:n] - t[0], y[:n]
    w = 1.0 / (np.abs(ys) + 1e-3 * hi)

    def residual(lam: float) -> float:
        m = np.column_stack([np.exp(lam * ts), np.exp(-lam * ts)]) * w[:, None]
        c, *_ = np.linalg.lstsq(m, ys * w, rcond=None)
        r = m @ c - ys * w
        return float(r @ r)

    sol = minimize_scalar(residual, bounds=(1e-4, 50.0), method="bounded",
                          options={"xatol": 1e-10})
    return float(sol.x), float(t[n - 1])


