"""Shared plumbing of the scenarios: FMU lookup, units and connections, output, plots.

SI units everywhere inside; degrees only on plot axes and in printed summaries.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.cosim import CoSimResult, Master, Unit, connect_by_name, find_fmu
from torus_fmu.viewer.command import add_view_options, views_for

__all__ = [
    "CONTROLLER",
    "NO_TORQUE",
    "arg_parser",
    "TORUS",
    "closed_loop",
    "controller_unit",
    "deg",
    "figure",
    "measure_frequency",
    "measure_growth_rate",
    "out_path",
    "save_figure",
    "torus_unit",
    "ground_track",
    "time_axes",
    "torque_panel",
    "run",
    "views",
    "write_result",
]

TORUS = "torus"
CONTROLLER = "controller"
#: the inputs of an open-loop torus: no torques
NO_TORQUE = {f"{TORUS}.tau_drive": 0.0, f"{TORUS}.tau_steer": 0.0}


def deg(x: Any) -> Any:
    """Radians -> degrees (arrays or floats), for plot axes and summaries only."""
    return np.degrees(x)


def torus_unit(fmu_dir: str | os.PathLike, **start: float) -> Unit:
    """The RollingTorus instance ``torus`` with start values (initial state, parameters)."""
    return Unit(TORUS, find_fmu(fmu_dir, "RollingTorus"), dict(start))


def controller_unit(fmu_dir: str | os.PathLike, **start: float) -> Unit:
    """The SteeringController instance ``controller`` with start values (e.g. references)."""
    return Unit(CONTROLLER, find_fmu(fmu_dir, "SteeringController"), dict(start))


def closed_loop(torus: Unit, controller: Unit) -> list[tuple[str, str]]:
    """Connections by name in both directions: torus outputs -> controller inputs of the
    same name, the controller's tau_* -> the torus."""
    return connect_by_name(torus, controller)


def arg_parser(doc: str | None, duration: float) -> argparse.ArgumentParser:
    """The command line every scenario shares: ``--out``, ``--dist``, ``--duration``."""
    p = argparse.ArgumentParser(description=(doc or "").splitlines()[0] if doc else None)
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--dist", default="dist", help="folder of the built FMUs (dist)")
    p.add_argument("--duration", type=float, default=duration,
                   help=f"simulated time in s ({duration:g})")
    add_view_options(p)  # --animate, --html (torus_fmu.viewer)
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


def write_result(result: CoSimResult, out_dir: str | os.PathLike, name: str) -> Path:
    """Write a result as ``out_dir/<name>.csv`` in fmpy's CSV format."""
    return result.write_csv(out_path(out_dir, name + ".csv"))


def figure(nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Any, Any]:
    """A matplotlib figure on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, **kw)


def save_figure(fig: Any, out_dir: str | os.PathLike, name: str) -> Path:
    """Save ``fig`` as ``out_dir/<name>.png`` and close it."""
    import matplotlib.pyplot as plt

    path = out_path(out_dir, name + ".png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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


def run(units: Sequence[Unit], connections: Sequence[tuple[str, str]], stop_time: float,
        step_size: float, ordering: str = "gauss-seidel",
        inputs: Mapping[str, Any] | None = None, record: Sequence[str] | None = None,
        record_interval: int = 1) -> CoSimResult:
    """One master run (FMUs extracted, simulated, cleaned up)."""
    with Master(units, connections, step_size, ordering=ordering) as m:
        return m.simulate(stop_time, inputs=inputs, record=record,
                          record_interval=record_interval)
