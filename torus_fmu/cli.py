"""The ``torus-fmu`` command: build, validate, simulate, scenarios, stability chart, demo.

Every subcommand has ``--help``. Long work reports progress on stderr; results
(CSV, PNG) go to ``--out`` (default ``results/``), FMUs to ``dist/``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported where it is used (fast --help)
    import numpy

__all__ = ["main"]


class CLIError(Exception):
    """A user error: printed without a traceback, exit status 2."""


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class _Stage:
    """Context manager printing '[i/n] what ... done in x s' around a stage."""

    def __init__(self, i: int, n: int, what: str) -> None:
        self.label = f"[{i}/{n}] {what}"

    def __enter__(self) -> _Stage:
        self.t0 = time.perf_counter()
        _progress(f"{self.label} ...")
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            _progress(f"{self.label}: done in {time.perf_counter() - self.t0:.1f} s")


# --------------------------------------------------------------------- helpers
def _parse_assignments(items: Sequence[str] | None, what: str) -> dict[str, float]:
    """Parse ``NAME=VALUE`` pairs (VALUE a float; ``deg`` suffix converts to rad)."""
    out: dict[str, float] = {}
    for item in items or ():
        if "=" not in item:
            raise CLIError(f"{what} '{item}' is not of the form NAME=VALUE")
        name, _, text = item.partition("=")
        name, text = name.strip(), text.strip()
        scale = 1.0
        if text.endswith("deg"):
            text, scale = text[:-3], math.pi / 180.0
        try:
            value = float(text) * scale
        except ValueError:
            raise CLIError(f"{what} '{item}': '{text}' is not a number") from None
        if not math.isfinite(value):
            raise CLIError(f"{what} '{item}': the value must be finite")
        out[name] = value
    return out


def _fmu_path(fmu_dir: Path, name: str) -> Path:
    path = fmu_dir / f"{name}.fmu"
    if not path.exists():
        raise CLIError(f"{path} does not exist: run 'torus-fmu build' (or 'python build_fmu.py')")
    return path


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} must be a positive number")
    return value


# --------------------------------------------------------------------- commands
def cmd_build(args: argparse.Namespace) -> int:
    from .fmu import build

    t0 = time.perf_counter()
    results = build.build_all(Path(args.dist), log=_progress)
    for r in results:
        print(r.fmu)
    _progress(f"built {len(results)} FMU(s) in {time.perf_counter() - t0:.1f} s")
    return 0


def _validate(paths: Sequence[Path]) -> int:
    from fmpy.validation import validate_fmu

    bad = 0
    for path in paths:
        problems = validate_fmu(str(path))
        if problems:
            bad += 1
            print(f"{path}: {len(problems)} problem(s)")
            for prob in problems:
                print(f"  - {prob}")
        else:
            print(f"{path}: No problems found")
    return 1 if bad else 0


def cmd_validate(args: argparse.Namespace) -> int:
    paths = [Path(p) for p in args.fmu] if args.fmu else sorted(Path(args.dist).glob("*.fmu"))
    if not paths:
        raise CLIError(f"no FMU given and none in {args.dist}: run 'torus-fmu build' first")
    for p in paths:
        if not p.exists():
            raise CLIError(f"{p} does not exist")
    return _validate(paths)


def _read_input_table(path: Path, names: set[str]):
    import numpy as np

    if not path.exists():
        raise CLIError(f"input table {path} does not exist")
    try:
        table = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
    except ValueError as err:
        raise CLIError(f"cannot read input table {path}: {err}") from None
    cols = table.dtype.names or ()
    if not cols or cols[0] != "time":
        raise CLIError(f"{path}: the first column must be 'time'")
    unknown = [c for c in cols[1:] if c not in names]
    if unknown:
        raise CLIError(f"{path}: {', '.join(unknown)} are not inputs (inputs: {sorted(names)})")
    if table.size < 2 or np.any(np.diff(table["time"]) < 0) or not np.all(
            np.isfinite(table.view((float, len(cols))))):
        raise CLIError(f"{path}: need >= 2 rows, non-decreasing time, finite values")
    return table


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np
    from fmpy import read_model_description, simulate_fmu
    from fmpy.util import write_csv

    fmu = Path(args.fmu) if args.fmu else _fmu_path(Path(args.dist), "RollingTorus")
    if not fmu.exists():
        raise CLIError(f"{fmu} does not exist")
    md = read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    inputs = {n for n, v in variables.items() if v.causality == "input"}
    start = _parse_assignments(args.start, "--start")
    for name in start:
        if name not in variables:
            raise CLIError(f"--start {name}: no such variable in {fmu.name}")
        if variables[name].causality == "input":
            raise CLIError(f"--start {name}: {name} is an input; use --input")
    const = _parse_assignments(args.input, "--input")
    for name in const:
        if name not in inputs:
            raise CLIError(f"--input {name}: not an input of {fmu.name} (inputs: {sorted(inputs)})")
    signal = None
    if args.input_csv:
        signal = _read_input_table(Path(args.input_csv), inputs)
        overlap = set(const) & set(signal.dtype.names[1:])
        if overlap:
            raise CLIError(f"{sorted(overlap)} given both as --input and in --input-csv")
    if const or signal is not None:
        # constant inputs (and inputs not given: their start values) as columns of one
        # table, merged with the tabulated ones; fmpy then sees every input
        if signal is None:
            times = np.array([0.0, args.stop_time])
            cols: dict = {}
        else:
            times = signal["time"]
            cols = {n: signal[n] for n in signal.dtype.names[1:]}
        for n in sorted(inputs):
            if n not in cols:
                value = const.get(n, float(variables[n].start or 0.0))
                cols[n] = np.full(times.shape, value)
        dtype = [("time", float)] + [(n, float) for n in cols]
        signal = np.array(list(zip(times, *cols.values())), dtype=dtype)

    t0 = time.perf_counter()
    last = {"wall": t0}

    def step_finished(time_: float, recorder: object) -> bool:
        now = time.perf_counter()
        if now - last["wall"] > 2.0:  # progress every 2 s of wall time
            last["wall"] = now
            _progress(f"  t = {time_:.3f} s ({100.0 * time_ / args.stop_time:.0f} %)")
        return True

    _progress(f"simulating {fmu.name} for {args.stop_time} s, communication step {args.step} s")
    result = simulate_fmu(
        str(fmu), stop_time=args.stop_time, output_interval=args.step, start_values=start,
        input=signal, step_finished=step_finished, output=args.output or None,
        debug_logging=args.log, logger=None,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{fmu.stem}_simulate.csv"
    write_csv(str(csv), result)
    png = out / f"{fmu.stem}_simulate.png"
    _plot_result(result, png)
    _progress(f"done in {time.perf_counter() - t0:.1f} s; final time {result['time'][-1]:.4g} s")
    print(csv)
    print(png)
    return 0


#: plot panels of ``simulate``: (title, variables, unit label, scale from SI)
_PANELS = (
    ("roll and heading", ("phi", "psi"), "deg", 180.0 / math.pi),
    ("roll and yaw rate", ("phi_dot", "psi_dot"), "deg/s", 180.0 / math.pi),
    ("pitch rate", ("theta_dot",), "deg/s", 180.0 / math.pi),
    ("speed", ("speed",), "m/s", 1.0),
    ("contact force (tire on road)", ("F_long", "F_lat", "F_normal"), "N", 1.0),
    ("energy", ("energy",), "J", 1.0),
    ("supplied power", ("power",), "W", 1.0),
    ("friction needed", ("mu_required",), "1", 1.0),
)


def _plot_result(result: numpy.ndarray, png: Path) -> None:
    """Time histories by quantity (degrees for angles) and the ground track."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = set(result.dtype.names) - {"time"}
    panels = [(title, [n for n in vs if n in names], unit, scale)
              for title, vs, unit, scale in _PANELS if any(n in names for n in vs)]
    known = {n for _, vs, _, _ in _PANELS for n in vs} | {"x", "y", "x_contact", "y_contact",
                                                          "theta", "z"}
    panels += [(n, [n], "", 1.0) for n in sorted(names - known)]
    has_track = {"x", "y"} <= names
    n_plots = len(panels) + (1 if has_track else 0)
    ncols = 2
    nrows = max(1, (n_plots + 1) // 2)
    fig, axes = plt.subplots(nrows, ncols, figsize=(11, 2.6 * nrows), squeeze=False)
    flat = [ax for row in axes for ax in row]
    t = result["time"]
    for ax, (title, vs, unit, scale) in zip(flat, panels):
        for n in vs:
            ax.plot(t, result[n] * scale, label=n)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("time (s)")
        if unit:
            ax.set_ylabel(unit)
        ax.grid(True)
        if len(vs) > 1:
            ax.legend(fontsize=7)
    used = len(panels)
    if has_track:
        ax = flat[used]
        used += 1
        ax.plot(result["y"], result["x"], label="centre of mass")
        if {"x_contact", "y_contact"} <= names:
            ax.plot(result["y_contact"], result["x_contact"], "--", label="contact path")
        ax.set_title("ground track", fontsize=9)
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True)
        ax.legend(fontsize=7)
    for ax in flat[used:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def _scenario_registry() -> dict[str, Callable]:
    try:
        import scenarios
    except ImportError as err:  # pragma: no cover - installation problem
        raise CLIError(f"the scenarios package cannot be imported: {err}") from None
    return scenarios.SCENARIOS


def cmd_scenario(args: argparse.Namespace) -> int:
    registry = _scenario_registry()
    if args.list or not args.name:
        for name in registry:
            print(name)
        return 0
    if args.name not in registry:
        raise CLIError(f"unknown scenario '{args.name}'; choose one of: {', '.join(registry)}")
    with _Stage(1, 1, f"scenario {args.name}"):
        summary = registry[args.name](out_dir=args.out, fmu_dir=args.dist)
    _print_summary(summary)
    return 0


def _print_summary(summary: object) -> None:
    """The files a scenario wrote (its measured summary it prints itself)."""
    if isinstance(summary, dict):
        for key in ("csv", "png", "ssp"):
            value = summary.get(key)
            for path in value if isinstance(value, (list, tuple)) else [value]:
                if path:
                    print(path)


def cmd_stability(args: argparse.Namespace) -> int:
    from . import analysis, paper_wheel

    model = paper_wheel()
    with _Stage(1, 1, "stability chart (paper Fig. 3)"):
        paths = analysis.write_stability_chart(model, Path(args.out), n_speeds=args.n_speeds)
    for p in paths:
        print(p)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from . import analysis, paper_wheel
    from .fmu import build

    registry = _scenario_registry()
    import scenarios

    dist, out = Path(args.dist), Path(args.out)
    with _Stage(1, 4, "building the FMUs"):
        paths = [r.fmu for r in build.build_all(dist, log=_progress)]
    with _Stage(2, 4, "validating the FMUs"):
        status = _validate(paths)
    if status:
        raise CLIError("validation found problems (listed above)")
    with _Stage(3, 4, f"flagship scenario '{scenarios.FLAGSHIP}'"):
        summary = registry[scenarios.FLAGSHIP](out_dir=str(out), fmu_dir=str(dist))
    with _Stage(4, 4, "stability chart (paper Fig. 3)"):
        chart = analysis.write_stability_chart(paper_wheel(), out)
    _print_summary(summary)
    for p in chart:
        print(p)
    print(f"results in {out}/")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    if not (Path(args.dist) / "RollingTorus.fmu").exists():
        raise CLIError(f"{args.dist}/RollingTorus.fmu missing: run 'torus-fmu build' first")
    return bench.main(["--size", args.size, "--dist", args.dist, "--out", args.out])


def cmd_docs(args: argparse.Namespace) -> int:
    from .docsite import DocsUnavailable, build_docs

    try:
        with _Stage(1, 1, "documentation site (Sphinx, notebooks executed)"):
            index = build_docs(args.out)
    except DocsUnavailable as err:
        raise CLIError(str(err)) from None
    except RuntimeError as err:
        print(f"torus-fmu docs: {err}", file=sys.stderr)
        return 1
    print(index)
    return 0


# --------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="torus-fmu",
        description="The driven rolling torus (Hauser & Saccon 2007) as FMI 2.0 CS FMUs.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def add(name: str, func: Callable[[argparse.Namespace], int],
            help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(func=func)
        p.add_argument("--dist", default="dist", help="folder of the FMUs (default: dist)")
        return p

    p = add("build", cmd_build, "build dist/RollingTorus.fmu and dist/SteeringController.fmu")
    p = add("validate", cmd_validate, "validate FMUs with fmpy (default: every FMU in dist/)")
    p.add_argument("fmu", nargs="*", help="FMU files (default: dist/*.fmu)")

    p = add("simulate", cmd_simulate,
            "simulate one FMU with start values and constant or tabulated inputs "
            "(writes CSV and a plot)")
    p.add_argument("--fmu", help="FMU file (default: dist/RollingTorus.fmu)")
    p.add_argument("--stop-time", type=_positive, default=10.0, help="stop time in s (10)")
    p.add_argument("--step", type=_positive, default=0.01,
                   help="communication step in s (0.01)")
    p.add_argument("--start", action="append", metavar="NAME=VALUE",
                   help="start value or parameter, e.g. phi=5deg or theta_dot=-12 (repeatable)")
    p.add_argument("--input", action="append", metavar="NAME=VALUE",
                   help="constant input, e.g. tau_drive=0.5 (repeatable)")
    p.add_argument("--input-csv", metavar="FILE",
                   help="tabulated inputs: CSV with a 'time' column, then input columns")
    p.add_argument("--output", action="append", metavar="NAME",
                   help="record only these variables (repeatable; default: all outputs)")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--log", action="store_true", help="print the FMU's log messages")

    p = add("scenario", cmd_scenario, "run a scenario (see --list) writing CSV and plots")
    p.add_argument("name", nargs="?", help="scenario name")
    p.add_argument("--list", action="store_true", help="list the scenarios")
    p.add_argument("--out", default="results", help="output folder (results)")

    p = add("stability", cmd_stability,
            "compute the stability chart of the paper's Fig. 3 (CSV and PNG)")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--n-speeds", type=int, default=400, help="speeds per roll angle (400)")

    p = add("demo", cmd_demo,
            "build and validate both FMUs, run the flagship closed-loop scenario, "
            "draw the stability chart")
    p.add_argument("--out", default="results", help="output folder (results)")

    p = add("bench", cmd_bench, "run the benchmarks (table + JSON)")
    p.add_argument("--size", choices=["tiny", "full"], default="full", help="problem size")
    p.add_argument("--out", default="bench/results", help="output folder (bench/results)")

    p = add("docs", cmd_docs, "build the documentation site offline into docs/_build/html "
            "(warnings are errors; executes the example notebooks)")
    p.add_argument("--out", default=str(Path("docs") / "_build" / "html"),
                   help="output folder (docs/_build/html)")

    from .viewer.command import add_animate  # torus-fmu animate (torus_fmu.viewer)

    add_animate(add)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CLIError as err:
        print(f"torus-fmu {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """Console-script entry point: :func:`main`'s status is the exit status."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
