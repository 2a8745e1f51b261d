"""The pictures and one-line findings of the built-in sweeps (matplotlib, Agg backend).

* ``basin.png`` -- one panel per speed kick: roll kick (x) against roll-rate kick (y),
  coloured by the settling time into 18 +- 0.2 deg; black: the wheel fell; the white
  line encloses the kicks the controller recovers from by 5 s (by the end of a shorter run).
* ``robustness.png`` -- the plant's wheel scale factors, pairwise: green dots hold the
  turn, orange crosses stay upright but miss it (roll or speed), red crosses fall; at
  ``--size large`` (1e5 plants) instead: the probability of holding the turn against
  each plant parameter (ranked by influence, with 95 % bands) and over the two that
  matter most.
* ``fig3-by-simulation.png`` -- left: the linearized Fig. 3 chart (lines) with the
  frequencies measured in the simulations (dots); right: |measured - linearized|
  against the distance to the nearest stability boundary.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .measure import HOLD_FROM_S

__all__ = ["plot_basin", "plot_fig3", "pyplot", "plot_robustness", "plot_robustness_large",
           "summary_basin", "summary_fig3", "summary_robustness"]

#: the inputs of a robustness sweep that describe the plant, in display order
PLANT_INPUTS = ("m_scale", "Ix_scale", "Iy_scale", "rho_scale", "r_scale", "castor_deg")

#: cases closer than this (deg/s) to a stability boundary are "near" it in fig3's summary
NEAR_BOUNDARY_DEG_S = 10.0


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out_dir: Path, name: str) -> list[Path]:
    path = Path(out_dir) / f"{name}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return [path]


def _ok(table: Any) -> Any:
    return table[table["status"] == "ok"]


def _failed_note(table: Any) -> str:
    n = int((table["status"] != "ok").sum())
    return f"; {n} case(s) failed (see the table's message column)" if n else ""


# ------------------------------------------------------------------------------ basin
def plot_basin(table: Any, out_dir: Path, name: str) -> list[Path]:
    import numpy as np

    plt = pyplot()
    ok = _ok(table)
    levels = sorted(table["speed_kick_rel"].unique())
    fig, axes = plt.subplots(1, len(levels), figsize=(5.0 * len(levels), 4.6), squeeze=False)
    t_max = float(ok["t_end_s"].max()) if len(ok) else 1.0
    mesh = None
    for ax, lev in zip(axes[0], levels):
        d = ok[ok["speed_kick_rel"] == lev]
        xs = np.sort(d["roll_kick_deg"].unique())
        ys = np.sort(d["roll_rate_kick_deg_s"].unique())
        settle = np.full((len(ys), len(xs)), np.nan)
        fell = np.zeros_like(settle)
        rec = np.zeros_like(settle)
        i = np.searchsorted(ys, d["roll_rate_kick_deg_s"].to_numpy())
        j = np.searchsorted(xs, d["roll_kick_deg"].to_numpy())
        settle[i, j] = np.minimum(d["settling_time_s"].to_numpy(dtype=float), t_max)
        fell[i, j] = d["fell"].to_numpy(dtype=bool)
        rec[i, j] = d["recovered"].to_numpy(dtype=bool)
        shown = np.where(fell > 0, np.nan, settle)
        mesh = ax.pcolormesh(xs, ys, shown, shading="nearest", cmap="viridis", vmin=0.0,
                             vmax=t_max)
        ax.pcolormesh(xs, ys, np.where(fell > 0, 1.0, np.nan), shading="nearest",
                      cmap="gray_r", vmin=0.0, vmax=1.0)
        if len(xs) > 1 and len(ys) > 1 and 0 < rec.sum() < rec.size:
            ax.contour(xs, ys, rec, levels=[0.5], colors="white", linewidths=1.5)
        ax.plot([0.0], [0.0], "w+", ms=8)
        ax.set_title(f"speed kick {100 * lev:+.0f} %: recovers {int(rec.sum())} of "
                     f"{rec.size}, falls {int(fell.sum())}", fontsize=9)
        ax.set_xlabel("roll kick (deg)")
    axes[0][0].set_ylabel("roll-rate kick (deg/s)")
    if mesh is not None:
        fig.colorbar(mesh, ax=axes[0].tolist(),
                     label=f"settling time into 18 +- 0.2 deg (s); {t_max:g} = not within the run")
    by = min(HOLD_FROM_S, t_max)  # a run shorter than 5 s (size tiny): by its end
    fig.suptitle(f"Basin of the stabilized turn (18 deg, 135 deg/s), runs of {t_max:g} s: "
                 f"white line = recovers by {by:g} s, black = falls", fontsize=10)
    path = Path(out_dir) / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return [path]


def summary_basin(table: Any) -> str:
    ok = _ok(table)
    parts = []
    for lev in sorted(ok["speed_kick_rel"].unique()):
        d = ok[ok["speed_kick_rel"] == lev]
        rec = d[d["recovered"].astype(bool)]
        only_roll = rec[rec["roll_rate_kick_deg_s"] == 0.0]
        lo, hi = (only_roll["roll_kick_deg"].min(), only_roll["roll_kick_deg"].max())
        tried = sorted(d[d["roll_rate_kick_deg_s"] == 0.0]["roll_kick_deg"].unique())
        of = f" (of {', '.join(f'{x:+g}' for x in tried)} deg)" if len(tried) <= 4 else ""
        span = ("" if not len(only_roll) else
                f", without a rate kick only the roll kick {lo:+g} deg{of}" if lo == hi else
                f", without a rate kick the roll kicks {lo:+g}...{hi:+g} deg{of}")
        parts.append(f"speed kick {100 * lev:+.0f} %: {len(rec)} of {len(d)} recover, "
                     f"{int(d['fell'].astype(bool).sum())} fall{span}")
    return "; ".join(parts) + _failed_note(table)


# ------------------------------------------------------------------------- robustness
def plot_robustness(table: Any, out_dir: Path, name: str) -> list[Path]:
    plt = pyplot()
    ok = _ok(table)
    names = [c for c in ("m_scale", "Ix_scale", "Iy_scale", "rho_scale") if c in ok.columns]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    holds = ok["holds_turn"].astype(bool)
    fell = ok["fell"].astype(bool)
    miss = ~holds & ~fell
    for ax, (a, b) in zip(axes.flat, pairs):
        ax.plot(ok[a][holds], ok[b][holds], "o", color="tab:green", ms=3.5, label="holds")
        ax.plot(ok[a][miss], ok[b][miss], "x", color="tab:orange", ms=5, label="misses")
        ax.plot(ok[a][fell], ok[b][fell], "x", color="tab:red", ms=5, label="falls")
        ax.plot([1.0], [1.0], "k*", ms=10, label="design wheel")
        ax.set_xlabel(f"plant {a.removesuffix('_scale')} / design")
        ax.set_ylabel(f"plant {b.removesuffix('_scale')} / design")
        ax.grid(True, lw=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Robustness of the stabilized turn: controller for the paper's wheel, "
                 f"plant wheel scaled; holds in {int(holds.sum())} of {len(ok)} cases "
                 f"(0.2 deg from 5 s, speed within 1 %)", fontsize=10)
    return _save(fig, out_dir, name)


def _plant_inputs(table: Any) -> list[str]:
    return [c for c in PLANT_INPUTS if c in table.columns and table[c].nunique() > 1]


def _pretty(name: str) -> str:
    return "castor angle (deg)" if name == "castor_deg" else \
        f"plant {name.removesuffix('_scale')} / design"


def plot_robustness_large(table: Any, out_dir: Path, name: str) -> list[Path]:
    """A Monte Carlo's picture: P(holds the turn) against each plant parameter, ranked by
    influence, with 95 % bands; the two most influential as a map."""
    import numpy as np

    from .stats import binned_probability, sensitivity, wilson_interval

    plt = pyplot()
    ok = _ok(table)
    names = _plant_inputs(ok)
    holds = ok["holds_turn"].astype(bool)
    ranking = sensitivity(ok, names, "holds_turn")
    k, n = int(holds.sum()), len(ok)
    lo, hi = wilson_interval(k, n)
    cols = 4
    rows = math.ceil((len(ranking) + 1) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    flat = list(axes.flat)
    for ax, sens in zip(flat, ranking):
        c, p, plo, phi = binned_probability(ok[sens.name], holds, bins=24)
        ax.fill_between(c, plo, phi, color="tab:green", alpha=0.25, lw=0)
        ax.plot(c, p, "-", color="tab:green", lw=1.6)
        ax.axhline(k / n, color="k", lw=0.6, ls=":")
        ax.axvline(0.0 if sens.name == "castor_deg" else 1.0, color="gray", lw=0.6)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(_pretty(sens.name))
        ax.set_title(f"#{ranking.index(sens) + 1}: KS distance {sens.ks_distance:.2f}",
                     fontsize=9)
        ax.grid(True, lw=0.3)
    flat[0].set_ylabel("P(holds the turn), 95 % band")
    ax = flat[len(ranking)]
    if len(ranking) >= 2:
        a, b = ranking[0].name, ranking[1].name
        hb = ax.hexbin(ok[a], ok[b], C=holds.astype(float), reduce_C_function=np.mean,
                       gridsize=28, cmap="RdYlGn", vmin=0.0, vmax=1.0)
        fig.colorbar(hb, ax=ax, label="P(holds the turn)")
        ax.set_xlabel(_pretty(a))
        ax.set_ylabel(_pretty(b))
        ax.set_title("the two that matter most", fontsize=9)
    for extra in flat[len(ranking) + 1:]:
        extra.axis("off")
    fig.suptitle(f"Robustness of the stabilized turn over {n} plant wheels (controller for "
                 f"the paper's wheel, +1 deg kick): holds the turn with probability "
                 f"{k / n:.4f} (95 % interval {lo:.4f}..{hi:.4f}); falls in "
                 f"{int(ok['fell'].astype(bool).sum())}", fontsize=10)
    return _save(fig, out_dir, name)


def summary_robustness(table: Any) -> str:
    from .stats import sensitivity, wilson_interval

    ok = _ok(table)
    holds = ok["holds_turn"].astype(bool)
    k, n = int(holds.sum()), len(ok)
    lo, hi = wilson_interval(k, n)
    parts = [f"holds the turn in {k} of {n} plants: P = {k / max(n, 1):.4f} "
             f"(95 % interval {lo:.4f}..{hi:.4f}), falls in "
             f"{int(ok['fell'].astype(bool).sum())}"]
    names = _plant_inputs(ok)
    if names and n:
        ranked = sensitivity(ok, names, "holds_turn")
        parts.append("what matters (KS distance; P in the lowest / highest tenth): " + ", ".join(
            f"{s.name.removesuffix('_scale')} {s.ks_distance:.2f} "
            f"({100 * s.p_low:.0f} % / {100 * s.p_high:.0f} %)" for s in ranked))
    return "; ".join(parts) + _failed_note(table)


# ------------------------------------------------------------------------------- fig3
def _away(ok: Any) -> Any:
    return ok[ok["boundary_distance_deg_s"] >= NEAR_BOUNDARY_DEG_S]


def plot_fig3(table: Any, out_dir: Path, name: str) -> list[Path]:
    import numpy as np

    from torus_fmu import paper_wheel
    from torus_fmu.analysis import plotting
    from torus_fmu.analysis import stability as analysis

    plt = pyplot()
    ok = _ok(table)
    phis = sorted(table["phi_deg"].unique())
    chart = analysis.stability_chart(paper_wheel(), phis_deg=phis, n_speeds=400)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(14, 5.5), gridspec_kw={"width_ratios": [3, 2]})
    colours = {"green": "tab:green", "blue": "tab:blue"}
    for branch in ("green", "blue"):
        for i in range(len(chart.phis_deg)):
            ax.plot(chart.speeds_deg, chart.frequency[branch][i], color=colours[branch],
                    lw=0.7, alpha=0.6)
        d = ok[ok["branch"] == branch]
        ax.plot(d["speed_deg_s"], d["measured_signed_frequency"], "o", ms=3,
                color=colours[branch], mec="k", mew=0.4,
                label=f"{branch} branch, measured in the FMU")
        near = d["boundary_distance_deg_s"] < NEAR_BOUNDARY_DEG_S
        diff = np.abs(d["difference"]) + 1e-16
        ax2.semilogy(d["boundary_distance_deg_s"][~near], diff[~near], "o", ms=3,
                     color=colours[branch], label=f"{branch}")
        ax2.semilogy(d["boundary_distance_deg_s"][near], diff[near], "o", ms=3, mfc="none",
                     color=colours[branch], label=f"{branch}, near a boundary")
    ax.plot([], [], color="gray", lw=0.7, label="linearization (lines, paper Fig. 3)")
    plotting.fig3_axes(ax, "signed natural frequency (rad/s)\n"
                       r"$\omega>0$: stable pair $\pm i\omega$;  $-|\lambda|$: unstable")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(True, lw=0.3)
    ax.set_title(f"Fig. 3 by simulation: {len(ok)} steady turns, roll {phis[0]:g}..{phis[-1]:g}"
                 " deg", fontsize=9)
    ax2.axvline(NEAR_BOUNDARY_DEG_S, color="gray", lw=0.6, ls=":")
    ax2.set_xlabel("distance to the nearest stability boundary or critical speed (deg/s)")
    ax2.set_ylabel("|measured - linearized| (rad/s)")
    ax2.legend(fontsize=7)
    ax2.grid(True, lw=0.3)
    away = _away(ok)
    if len(away):
        w = away.loc[away["difference"].abs().idxmax()]
        ax2.set_title(f"away from the boundaries: largest |difference| "
                      f"{abs(w['difference']):.2e} rad/s", fontsize=9)
    return _save(fig, out_dir, name)


def summary_fig3(table: Any) -> str:
    ok = _ok(table)
    away = _away(ok)
    agree = (ok["measured_signed_frequency"] > 0) == (ok["predicted_signed_frequency"] > 0)
    text = (f"{len(ok)} steady turns: stability class agrees in {int(agree.sum())}; "
            f"{len(away)} at least {NEAR_BOUNDARY_DEG_S:g} deg/s from a stability boundary")
    if len(away):
        w = away.loc[away["difference"].abs().idxmax()]
        r = away.loc[away["rel_difference"].idxmax()]
        text += (f": largest |measured - linearized| {abs(w['difference']):.3e} rad/s "
                 f"({w['branch']}, {w['phi_deg']:g} deg, {w['speed_deg_s']:.1f} deg/s, "
                 f"linearized {w['predicted_signed_frequency']:.4g}), largest relative "
                 f"{r['rel_difference']:.2e} ({r['branch']}, {r['phi_deg']:g} deg, "
                 f"{r['speed_deg_s']:.1f} deg/s)")
    if not math.isfinite(float(ok["measured_signed_frequency"].abs().max() or 0.0)):
        text += "; some measurements are NaN"
    return text + _failed_note(table)
