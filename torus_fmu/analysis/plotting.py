"""Shared matplotlib set-up for every PNG the project writes (Agg backend, no display).

Rules a reader relies on: tick labels in plain numbers (no offset notation such as
``1e-8+1.0494246e2``: ``axes.formatter.useoffset`` off), a quantity that stays constant
drawn as a flat line in a band around its value instead of its round-off magnified to
fill the panel (:func:`flat_band`), a panel dominated by a short transient drawn at the
range that follows it with the transient in an inset (:func:`clip_transient`), and one
unit per quantity.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["STYLE", "clip_transient", "figure", "flat_band", "save"]

#: rcParams every figure of the project uses
STYLE = {
    "axes.formatter.useoffset": False,
    "axes.formatter.limits": (-4, 5),
    "axes.formatter.use_mathtext": True,  # a scale factor reads x10^-6, not 1e-6
    "axes.grid": True,
    "legend.fontsize": 7,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
}


def figure(nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Any, Any]:
    """``plt.subplots`` on the Agg backend with :data:`STYLE`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    return plt.subplots(nrows, ncols, **kw)


def save(fig: Any, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Lay out, save as PNG and close ``fig``; the path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def flat_band(ax: Any, *ys: Any, rel: float = 1e-6, floor: float = 1e-9) -> bool:
    """When the curves ``ys`` vary by less than ``rel`` of their size (round-off on a
    constant, e.g. the energy of an undriven run or a torque that stays zero), fix the
    y limits to a band of +-max(1 % of the value, ``floor``) around it so the flat line
    shows flat (+-1 for a constant zero). Returns True when it did."""
    vals = np.concatenate([np.asarray(y, dtype=float).ravel() for y in ys]) if ys else []
    vals = vals[np.isfinite(vals)] if len(vals) else vals
    if not len(vals):
        return False
    lo, hi = float(vals.min()), float(vals.max())
    scale = max(abs(lo), abs(hi))
    if hi - lo > rel * scale and hi - lo > floor:
        return False
    mid = 0.5 * (lo + hi)
    half = 0.01 * abs(mid) if abs(mid) > floor else 1.0
    ax.set_ylim(mid - half, mid + half)
    return True


def clip_transient(ax: Any, t_after: float, bounds: tuple[float, float, float, float] = (
        0.42, 0.06, 0.55, 0.42), pad: float = 0.15) -> Any | None:
    """A panel whose curves (over time) are dominated by a short transient, e.g. a spike
    at t = 0: the y limits become the curves' range from ``t_after`` on (padded by ``pad``
    of it, with 0 inside), and an inset at ``bounds`` (axes fraction) shows every curve up
    to ``t_after`` at its full range. Returns the inset, or None (nothing changed) when
    the transient is not at least twice the range that follows it. Say so in the title."""
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    if not lines:
        return None
    xs = [np.asarray(ln.get_xdata(), dtype=float) for ln in lines]
    ys = [np.asarray(ln.get_ydata(), dtype=float) for ln in lines]
    later = np.concatenate([y[x >= t_after] for x, y in zip(xs, ys)])
    every = np.concatenate(ys)
    later, every = later[np.isfinite(later)], every[np.isfinite(every)]
    if not len(later) or not len(every):
        return None
    lo, hi = min(float(later.min()), 0.0), max(float(later.max()), 0.0)
    span = max(hi - lo, 1e-12)
    if float(every.max() - every.min()) < 2.0 * span:
        return None
    ax.set_ylim(lo - pad * span, hi + pad * span)
    inset = ax.inset_axes(list(bounds))
    for x, y, ln in zip(xs, ys, lines):
        keep = x <= t_after
        inset.plot(x[keep], y[keep], color=ln.get_color(), ls=ln.get_linestyle(), lw=0.8)
    inset.set_xlim(float(min(x[0] for x in xs)), t_after)
    inset.tick_params(labelsize=6)
    inset.grid(True, lw=0.4)
    return inset


def fig3_axes(ax: Any, ylabel: str) -> None:
    """The axes of the paper's Fig. 3 (signed natural frequency against |theta_dot|): the
    zero line, the paper's ranges, the axis labels; shared by the sweep's Fig. 3 by
    simulation and the plan's effort atlas."""
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(-5.0, 12.0)
    ax.set_xlim(0.0, 350.0)
    ax.set_xlabel(r"$|\dot\theta|$ (deg/s)")
    ax.set_ylabel(ylabel)
