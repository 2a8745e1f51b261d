"""``python -m torus_fmu.cosim FILE.ssp``: run an SSP in several engines and compare them.

Runs the SSP unchanged (its own experiment and parameter sets) in each engine of
:data:`torus_fmu.cosim.engines.ENGINES` asked for (default: the master in Jacobi
ordering, OSP libcosim, ``fmpy.ssp``), writes each engine's trajectory as
``OUT/<ssp>_<engine>.csv`` (with its sidecar ``.meta.json``: units, parameters, how the
run ended) and a comparison plot ``OUT/<ssp>_engines_compared.png`` (OUT: the SSP's folder unless
``--out``), and prints how each engine's run ended (the FMUs' warnings, and the cause and
time of an early end), then, for every engine against the first, the largest difference,
where and when it occurs, how it evolves, and why the engines differ.

Exit status (:data:`torus_fmu.cosim.messages.EXIT_STATUS`): 0 every engine reached the stop
time, 2 a bad argument, an unreadable SSP or a failed run, 3 a run ended early by an event
(the wheel fell over, ...).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .engines import ENGINES, common_rows, compare_engines
from .master import CoSimResult
from .messages import EXIT_STATUS

#: why two engines differ, by engine (against the Jacobi master or libcosim)
_CAUSES = {
    "libcosim": (
        "libcosim initializes like the master (start values before initialization, outputs "
        "exchanged in initialization mode) and steps Jacobi, so the two should agree to "
        "round-off; its time is integer nanoseconds, so communication points differ by "
        "about 1 ulp"),
    "fmpy.ssp": (
        "fmpy.ssp starts every connector at 0.0 and exchanges nothing at initialization: in "
        "its first step every connected input is zero instead of the connected output (a "
        "controller sees phi = speed = 0), so the outputs computed from them in that step "
        "differ (a start transient); afterwards it steps Jacobi like the master"),
    "master-gs": (
        "Gauss-Seidel steps the units in order, each seeing the outputs of the same step, "
        "while Jacobi delays every connection by one communication step: they differ by the "
        "order of one step's change of the coupled signals"),
    "master": (
        "the Jacobi master exchanges outputs at initialization and delays every connection "
        "by one communication step"),
}


def _diff_series(ref: CoSimResult, res: CoSimResult, col: str) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = common_rows(ref.time, res.time, None)
    return ref.time[ia], np.abs(ref[col][ia] - res[col][ib])


def explain(ref_name: str, ref: CoSimResult, name: str, res: CoSimResult,
            diff: dict[str, float]) -> str:
    """One paragraph: how ``res`` differs from ``ref`` (measured) and why (the engines)."""
    cols = [k for k in diff if not k.startswith("_")]
    lines = []
    if res.status != ref.status:
        lines.append(f"{name} ended '{res.status}' but {ref_name} '{ref.status}'"
                     + (f" ({res.message or ref.message})" if res.message or ref.message
                        else "") + ".")
    if not cols:
        return " ".join(lines + ["no common columns to compare."])
    worst = max(cols, key=lambda k: diff[k])
    t, d = _diff_series(ref, res, worst)
    k = int(np.argmax(d))
    tail = t >= t[-1] - max(1.0, 0.1 * (t[-1] - t[0])) - 1e-9
    scale = max(float(np.max(np.abs(ref[worst]))), 1e-300)
    text = (f"largest difference {d[k]:.3e} in {worst} at t = {t[k]:.6g} s "
            f"({d[k] / scale:.2g} x its largest |value| in {ref_name}); over the last "
            f"{t[-1] - t[tail][0]:.3g} s at most {np.max(d[tail]):.3e}, at the end "
            f"{d[-1]:.3e}.")
    if d[k] <= 1e-9 * scale:
        text += " The two agree to round-off."
    elif np.max(d[tail]) <= 1e-3 * d[k]:
        text += (f" The difference is a transient: by the end it has decayed to "
                 f"{np.max(d[tail]) / d[k]:.1e} of its peak.")
    else:
        text += " The difference has not decayed by the end."
    lines.append(text)
    base = name.split(" ")[0]
    cause = _CAUSES.get(base)
    if cause:
        lines.append(f"Why: {cause}.")
    if ref.time[0] < res.time[0] - 1e-12:
        lines.append(f"Compared on the {int(diff['_rows'])} common communication points "
                     f"({name} reports none before t = {res.time[0]:.6g} s).")
    return " ".join(lines)


def _file_tag(engine: str) -> str:
    return engine.replace(".", "_").replace("-", "_")


def plot(out: dict[str, Any], path: Path, title: str) -> Path:
    """Trajectories of the (up to) three most different columns per engine, and |diff|."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = out["results"][out["reference"]]
    worst: dict[str, float] = {}
    for d in out["diff"].values():
        for k, v in d.items():
            if not k.startswith("_"):
                worst[k] = max(worst.get(k, 0.0), v)
    cols: list[str] = []   # the most different signals; a connected pair once
    for c in sorted(worst, key=lambda k: -worst[k]):
        if c.split(".", 1)[1] not in {x.split(".", 1)[1] for x in cols}:
            cols.append(c)
    cols = cols[:3]
    if "torus.phi" in worst and "torus.phi" not in cols:
        cols = ["torus.phi"] + cols[:2]
    fig, axes = plt.subplots(len(cols) + 1, 1, figsize=(10, 2.6 * (len(cols) + 1)),
                             squeeze=False)
    ax = axes[:, 0]
    t_end = float(ref.time[-1])
    styles = ["-", "--", ":", "-."]
    for i, col in enumerate(cols):
        for j, (name, res) in enumerate(out["results"].items()):
            if col in res.names:
                ax[i].plot(res.time, res[col], styles[j % 4], label=name)
        unit = ((ref.meta or {}).get("units") or {}).get(col, "")
        ax[i].set_ylabel(f"{col} ({unit.replace('.', ' ')})" if unit and unit != "1" else col,
                         fontsize=8)
        ax[i].set_xlim(float(ref.time[0]), min(t_end, float(ref.time[0]) + 3.0))
        ax[i].legend(fontsize=7)
        ax[i].grid(True)
    for name, res in out["results"].items():
        if name == out["reference"]:
            continue
        common = [c for c in worst if c in res.names]
        if not common:
            continue
        ia, ib = common_rows(ref.time, res.time, None)
        d = np.max([np.abs(ref[c][ia] - res[c][ib]) for c in common], axis=0)
        ax[-1].semilogy(ref.time[ia], np.maximum(d, 1e-17),
                        label=f"{name} vs {out['reference']}")
    ax[-1].set_ylabel("largest |difference| of the\nsignals above, in their units\n"
                      "(equal values drawn at 1e-17)", fontsize=8)
    for a in ax:
        a.set_xlabel("time (s)")
    ax[-1].grid(True)
    if ax[-1].get_legend_handles_labels()[0]:  # (one engine: nothing to compare)
        ax[-1].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module doc); 0 when every engine reached the stop time."""
    p = argparse.ArgumentParser(prog="python -m torus_fmu.cosim",
                                description="Run an SSP in several co-simulation engines, "
                                "write their trajectories and explain their differences")
    p.add_argument("ssp")
    p.add_argument("--stop-time", type=float, default=None,
                   help="override the SSP's DefaultExperiment stopTime (s)")
    p.add_argument("--step", type=float, default=None,
                   help="override the SSP's communication step (s)")
    p.add_argument("--engines", default="master,libcosim,fmpy.ssp",
                   help=f"comma-separated, the first is the reference: {', '.join(ENGINES)}")
    p.add_argument("--out", default=None, help="output folder (default: the SSP's folder)")
    p.add_argument("--log", action="store_true",
                   help="also print every FMU message of the runs (the debug chatter)")
    a = p.parse_args(argv)
    ssp = Path(a.ssp)
    out_dir = Path(a.out) if a.out else ssp.parent
    engines = [e.strip() for e in a.engines.split(",") if e.strip()]
    unknown = [e for e in engines if e not in ENGINES]
    if not ssp.is_file() or unknown or not engines:
        why = (f"{ssp}: no such file" if not ssp.is_file() else
               f"unknown engine(s) {', '.join(unknown) or '(none given)'}; choose from "
               f"{', '.join(ENGINES)}")
        print(f"{p.prog}: error: {why}", file=sys.stderr)
        return EXIT_STATUS["failed"]
    try:
        out = compare_engines(ssp, a.stop_time, a.step, engines=engines)
    except (ValueError, KeyError, OSError, RuntimeError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return EXIT_STATUS["failed"]
    ends = {}
    for name, res in out["results"].items():
        csv = res.write(out_dir / f"{ssp.stem}_{_file_tag(name)}.csv", model=ssp.stem)
        end = ends[name] = res.end
        if a.log:
            for line in res.log:
                print(f"{name}: {line}")
        for w in res.warnings():
            print(f"{name}: {w}")
        print(f"{name}: {end.sentence}; {res.steps} steps in {res.wall_time:.2f} s -> {csv}")
    ref = out["results"][out["reference"]]
    for name, d in out["diff"].items():
        m = out["max_diff"][name]
        print(f"{name} vs {out['reference']}: max |diff| "
              + (f"{m:.3e}" if math.isfinite(m) else "n/a") + ". "
              + explain(out["reference"], ref, name, out["results"][name], d))
    # (not <ssp>_engines.png: the stabilized_turn scenario writes its own figure there)
    png = plot(out, out_dir / f"{ssp.stem}_engines_compared.png",
               f"{ssp.name} in {', '.join(out['results'])}")
    print(f"plot: {png}")
    statuses = {e.status for e in ends.values()}
    # a failed run outweighs one that ended early, which outweighs completed ones
    for status in ("failed", "ended_early"):
        if status in statuses:
            return EXIT_STATUS[status]
    return EXIT_STATUS["completed"]


if __name__ == "__main__":
    sys.exit(main())
