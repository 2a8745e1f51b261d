"""The ``torus-fmu`` command: build, validate, simulate, scenarios, stability chart, demo.

Every subcommand has ``--help``. Long work reports progress on stderr; results
(CSV, PNG) go to ``--out`` (default ``results/``), FMUs to ``dist/``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from . import result_plot
from .arguments import (
    EXTRAS,
    ArgumentParser,
    CLIError,
    assignment,
    assignments,
    count,
    finite,
    install_line,
    missing_modules,
    positive,
    progress,
    require_extra,
    value_for,
)

__all__ = ["CLIError", "finite", "main", "positive"]


def _progress(msg: str) -> None:
    progress(msg)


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
def _fmu_path(fmu_dir: Path, name: str) -> Path:
    path = fmu_dir / f"{name}.fmu"
    if not path.exists():
        raise CLIError(f"{path} does not exist: run 'torus-fmu build' (or 'python build_fmu.py')")
    return path


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("torus-fmu")
    except Exception:  # noqa: BLE001 - not installed: the package's own number
        from torus_fmu import __version__

        return __version__


# --------------------------------------------------------------------- commands
def cmd_build(args: argparse.Namespace) -> int:
    from torus_fmu.fmu import build
    from torus_fmu.native import build_native

    t0 = time.perf_counter()
    dist = Path(args.dist)
    results = build.build_all(dist, native=False, log=_progress)
    paths = [r.fmu for r in results]
    paths += build_native(dist, names=[r.spec.model_name for r in results], log=_progress)
    for p in paths:  # every FMU built, the count the last line says
        print(p)
    _progress(f"built {len(paths)} FMU(s) in {time.perf_counter() - t0:.1f} s")
    return 0


def _check_fmu_file(path: Path) -> None:
    """One line for a path that is not a readable FMU."""
    import zipfile

    if not path.exists():
        raise CLIError(f"{path} does not exist")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise CLIError(f"{path} is not an FMU (an FMU is a zip archive)")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise CLIError(f"{path} is not an FMU (no modelDescription.xml in the archive)")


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
        _check_fmu_file(p)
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


def _read_model(fmu: Path):
    from fmpy import read_model_description

    _check_fmu_file(fmu)
    try:
        return read_model_description(str(fmu))
    except Exception as err:  # noqa: BLE001 - fmpy raises several kinds
        raise CLIError(f"{fmu}: cannot read its model description: {err}") from None


def _initial_state(variables: dict) -> dict[str, str]:
    """State output -> the variable that sets its initial value: the output itself when its
    start value is the initial condition (``initial="exact"``), or a parameter
    ``<state>_start``."""
    out = {}
    for n, v in variables.items():
        if v.causality != "output":
            continue
        p = variables.get(f"{n}_start")
        if p is not None and p.causality == "parameter":
            out[n] = p.name
        elif v.initial == "exact":
            out[n] = n
    return out


def _start_values(args: argparse.Namespace, md: object, variables: dict,
                  fmu: Path) -> dict[str, float | int | bool]:
    """``--start`` by the variable to set, in its type (SI for Reals, ``true``/``false``
    for Booleans); refused, as fmpy refuses them: unknown names, inputs, calculated outputs
    -- among them the old-style state names (``phi`` for ``phi_start``), answered with the
    parameter to use -- and a name given twice."""
    states = _initial_state(variables)
    start: dict[str, float | int | bool] = {}
    for name, a in assignments(args.start, "--start").items():
        var = variables.get(name)
        if var is None:
            raise CLIError(f"--start {name}: no such variable in {fmu.name}")
        if var.causality == "input":
            raise CLIError(f"--start {name}: {name} is an input; use --input")
        if var.causality != "parameter" and states.get(name) != name:
            if name in states:  # an output whose initial value is a parameter
                raise CLIError(f"--start {name}: {name} is a calculated output; its initial "
                               f"value is the parameter {states[name]}: write --start "
                               f"{states[name]}={a.text} (the old-style name is refused, "
                               "as fmpy refuses it)")
            raise CLIError(f"--start {name}: {name} is a calculated {var.causality} of "
                           f"{md.modelName}, it has no start value (settable: parameters and "
                           f"the initial state {', '.join(states.values())})")
        start[name] = value_for("--start", a, var, md)
    return start


def _input_signal(args: argparse.Namespace, md: object, variables: dict, fmu: Path):
    """The inputs as one table for fmpy (constants and tabulated columns), or None;
    and a description of them for the title and the sidecar."""
    import numpy as np

    inputs = {n for n, v in variables.items() if v.causality == "input"}
    const: dict[str, float] = {}
    for name, a in assignments(args.input, "--input").items():
        if name not in inputs:
            raise CLIError(f"--input {name}: not an input of {fmu.name} (inputs: {sorted(inputs)})")
        const[name] = float(value_for("--input", a, variables[name], md))
    signal = None
    if args.input_csv:
        signal = _read_input_table(Path(args.input_csv), inputs)
        overlap = set(const) & set(signal.dtype.names[1:])
        if overlap:
            raise CLIError(f"{sorted(overlap)} given both as --input and in --input-csv")
    described: dict[str, object] = {n: float(variables[n].start or 0.0) for n in sorted(inputs)}
    described.update(const)
    if signal is not None:
        described.update({n: f"table {args.input_csv}" for n in signal.dtype.names[1:]})
    if not const and signal is None:
        return None, described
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
    return np.array(list(zip(times, *cols.values())), dtype=dtype), described


def _recorded(args: argparse.Namespace, variables: dict, fmu: Path) -> list[str]:
    """Variables to record: ``--output`` names (checked) or every output; plus the inputs."""
    names = [n for n, v in variables.items() if v.causality == "output"]
    if args.output:
        unknown = [n for n in args.output if n not in variables]
        if unknown:
            raise CLIError(f"--output {', '.join(unknown)}: no such variable in {fmu.name} "
                           f"(outputs: {', '.join(names)})")
        names = list(dict.fromkeys(args.output))
    inputs = [n for n, v in variables.items() if v.causality == "input"]
    return [n for n in names if n != "time"] + [n for n in inputs if n not in names]


def cmd_simulate(args: argparse.Namespace) -> int:
    from fmpy import simulate_fmu

    from torus_fmu.cosim import results
    from torus_fmu.cosim.messages import MessageLog, run_end

    fmu = Path(args.fmu) if args.fmu else _fmu_path(Path(args.dist), "RollingTorus")
    out = Path(args.out)
    # this run's files, or none: a failed run never leaves an earlier run's result behind
    csv_path, png = out / f"{fmu.stem}_simulate.csv", out / f"{fmu.stem}_simulate.png"
    for old in (csv_path, results.sidecar_path(csv_path), png):
        old.unlink(missing_ok=True)
    md = _read_model(fmu)
    variables = {v.name: v for v in md.modelVariables}
    start = _start_values(args, md, variables, fmu)
    signal, inputs_used = _input_signal(args, md, variables, fmu)
    record = _recorded(args, variables, fmu)

    t0 = time.perf_counter()
    last = {"wall": t0, "t": 0.0}

    def step_finished(time_: float, recorder: object) -> bool:
        last["t"] = time_
        now = time.perf_counter()
        if now - last["wall"] > 2.0:  # progress every 2 s of wall time
            last["wall"] = now
            _progress(f"  t = {time_:.3f} s ({100.0 * time_ / args.stop_time:.0f} %)")
        return True

    # logging on always: warnings are printed as they come, the error or terminal event
    # that ended the run in the last line; every message (the debug chatter) with --log
    log = MessageLog(echo=_progress, verbose=args.log, echo_statuses=(1,))
    _progress(f"simulating {fmu.name} for {args.stop_time:g} s, communication step "
              f"{args.step:g} s")
    try:
        # FMI 3.0: early return allowed, so a terminal event ends the step at the event
        # with fmi3OK (as FMI 2.0's Discard + fmi2Terminated does), not as a failed call
        result = simulate_fmu(
            str(fmu), stop_time=args.stop_time, output_interval=args.step, start_values=start,
            input=signal, step_finished=step_finished, output=record,
            debug_logging=True, logger=log.logger_for(md), early_return_allowed=True,
        )
    except Exception as err:  # noqa: BLE001 - fmpy raises plain Exceptions
        end = run_end(log, 0.0, args.stop_time)
        if end.status != "failed":  # the FMU said nothing: fmpy's own words
            raise CLIError(f"the simulation could not run: {err}") from None
        if last["t"] > 0.0:  # a call failed mid-run: fmpy returns no rows then
            raise CLIError(f"the run failed after t = {last['t']:g} s, nothing was "
                           f"written: {end.cause}") from None
    else:
        t_last = float(result["time"][-1]) if len(result) else 0.0
        end = run_end(log, t_last, args.stop_time)
    wall = time.perf_counter() - t0
    if end.status == "failed" and end.end_time <= 0.0:
        if "DoStep" in end.cause and "invalid configuration" not in end.cause:
            # the set-up was accepted; its first step failed (a huge torque, ...)
            raise CLIError(f"the first step failed (from t = 0 to {args.step:g} s), nothing "
                           f"was recorded: {end.cause}")
        raise CLIError(f"invalid set-up, nothing was simulated: {end.cause}")
    # an importer that stops at a Discard records the last state again, labelled with the
    # step's start: give that row the event's time (results.end_row_at)
    data = results.end_row_at(result, end.end_time if end.status != "completed" else None)
    out.mkdir(parents=True, exist_ok=True)
    csv = results.write_result(
        csv_path, data, model=md.modelName,
        units=results.fmu_units(md), parameters=results.fmu_parameters(md, start),
        start_values=start, inputs=inputs_used, status=end.status, message=end.cause,
        end_time=end.end_time, stop_time=args.stop_time, step=args.step)
    result_plot.plot_result(data, png, result_plot.title(
        md.modelName, start, inputs_used, end, variables, _initial_state(variables)), variables)
    print(csv)
    print(png)
    _progress(f"done in {wall:.1f} s: the run {end.sentence}")
    return end.exit_status


def cmd_scenario(args: argparse.Namespace) -> int:
    """``torus-fmu scenario NAME [scenario options]``: the scenario's own command line
    (``--help`` after the name lists its options), found in the scenario registry."""
    from .. import scenario_registry

    try:
        registry = scenario_registry.registered()
        if args.list or not args.name:
            if not registry:
                scenario_registry.get("")  # raises: says how to register them
            width = max(len(n) for n in registry)
            for name, sc in registry.items():
                print(f"{name:<{width}}  {sc.description}")
            return 0
        scenario = scenario_registry.get(args.name)
    except scenario_registry.UnknownScenario as err:
        raise CLIError(str(err)) from None
    argv = ["--out", args.out, "--dist", args.dist, *args.options]
    return scenario.main(argv, prog=f"torus-fmu scenario {args.name}")


def cmd_stability(args: argparse.Namespace) -> int:
    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis

    model = paper_wheel()
    with _Stage(1, 1, "stability chart (paper Fig. 3)"):
        paths = analysis.write_stability_chart(model, Path(args.out), n_speeds=args.n_speeds)
    for p in paths:
        print(p)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis
    from torus_fmu.cosim.messages import EXIT_STATUS
    from torus_fmu.fmu import build

    from .. import scenario_registry

    try:
        flagship = scenario_registry.flagship()
    except scenario_registry.UnknownScenario as err:
        raise CLIError(str(err)) from None
    dist, out = Path(args.dist), Path(args.out)
    with _Stage(1, 4, "building the FMUs"):
        paths = [r.fmu for r in build.build_all(dist, log=_progress)]
    with _Stage(2, 4, "validating the FMUs"):
        status = _validate(paths)
    if status:
        raise CLIError("validation found problems (listed above)")
    with _Stage(3, 4, f"flagship scenario '{flagship.name}'"):
        summary = flagship.run(out_dir=str(out), fmu_dir=str(dist))
    with _Stage(4, 4, "stability chart (paper Fig. 3)"):
        chart = analysis.write_stability_chart(paper_wheel(), out)
    for path in scenario_registry.written_paths(summary):
        print(path)
    for p in chart:
        print(p)
    print(f"results in {out}/")
    return EXIT_STATUS.get(summary.get("status", "completed"), 0)


def cmd_bench(args: argparse.Namespace) -> int:
    from ..bench import suite as bench

    needs = {name: extra for name, extra in bench.EXTRA_OF.items()
             if (not args.only or name in args.only) and missing_modules(EXTRAS[extra])}
    if needs:
        extras = sorted(set(needs.values()))
        raise CLIError(f"the bench section(s) {', '.join(needs)} need the "
                       f"{' and '.join(extras)} extra(s): {install_line(','.join(extras))} "
                       "(or run the other sections with --only SECTION)")
    if not (Path(args.dist) / "RollingTorus.fmu").exists():
        raise CLIError(f"{args.dist}/RollingTorus.fmu missing: run 'torus-fmu build' first")
    unknown = [x for x in args.only if x not in bench.SECTIONS]
    if unknown:
        raise CLIError(f"unknown bench section(s) {', '.join(unknown)}; the sections: "
                       + ", ".join(bench.SECTIONS))
    return bench.main(["--size", args.size, "--dist", args.dist, "--out", args.out,
                       *[a for x in args.only for a in ("--only", x)]])


def cmd_docs(args: argparse.Namespace) -> int:
    from ..docsite import REQUIRED, DocsUnavailable, build_docs

    require_extra("docs", "the documentation build", REQUIRED)  # before the stage line
    try:
        what = "notebooks executed" if args.execute else "notebooks not executed"
        with _Stage(1, 1, f"documentation site (Sphinx, {what})"):
            index = build_docs(args.out, execute=args.execute)
    except DocsUnavailable as err:
        raise CLIError(str(err)) from None
    except RuntimeError as err:
        print(f"torus-fmu docs: {err}", file=sys.stderr)
        return 1
    print(index)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep_command import run_command

    return run_command(args, CLIError)


# --------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="torus-fmu",
        description="The driven rolling torus (Hauser & Saccon 2007) as FMI 2.0 CS FMUs.",
        epilog="Exit status: 0 done; 1 validation found problems; 2 bad arguments or an "
               "invalid set-up (nothing simulated); 3 a run ended before its stop time "
               "(the wheel fell over, left the road, ...: the cause and time are printed).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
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
    p.add_argument("--stop-time", type=positive, default=10.0, help="stop time in s (10)")
    p.add_argument("--step", type=positive, default=0.01,
                   help="communication step in s (0.01)")
    p.add_argument("--start", action="append", metavar="NAME=VALUE",
                   type=assignment("--start"),
                   help="parameter or start value, e.g. phi_start=5deg, theta_dot_start=-12, "
                   "slip_ends_run=true (repeatable; the initial state is phi_start ... "
                   "psi_dot_start)")
    p.add_argument("--input", action="append", metavar="NAME=VALUE",
                   type=assignment("--input"),
                   help="constant input, e.g. tau_drive=-0.5 (forward rolling has theta_dot "
                   "< 0, so a negative drive torque speeds it up; repeatable)")
    p.add_argument("--input-csv", metavar="FILE",
                   help="tabulated inputs: CSV with a 'time' column, then input columns")
    p.add_argument("--output", action="append", metavar="NAME",
                   help="record only these variables (repeatable; default: all outputs)")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--log", action="store_true", help="print the FMU's log messages")

    p = add("scenario", cmd_scenario,
            "run a scenario (see --list) writing CSV and plots; options after the name are "
            "the scenario's own (torus-fmu scenario NAME --help)")
    p.add_argument("name", nargs="?", help="scenario name")
    p.add_argument("options", nargs=argparse.REMAINDER,
                   help="the scenario's options, e.g. --duration 5 --pattern slalom")
    p.add_argument("--list", action="store_true", help="list the scenarios, one line each")
    p.add_argument("--out", default="results", help="output folder (results)")

    p = add("stability", cmd_stability,
            "compute the stability chart of the paper's Fig. 3 (CSV and PNG)")
    p.add_argument("--out", default="results", help="output folder (results)")
    p.add_argument("--n-speeds", type=count(2), default=400,
                   help="speeds per roll angle, at least 2 (400)")

    p = add("demo", cmd_demo,
            "build and validate both FMUs, run the flagship closed-loop scenario, "
            "draw the stability chart")
    p.add_argument("--out", default="results", help="output folder (results)")

    p = add("bench", cmd_bench, "run the benchmarks (table + JSON)")
    p.add_argument("--size", choices=["tiny", "full"], default="full",
                   help="full (the default): the measured run that judges the targets; tiny: "
                        "a smoke run of every section, judging none")
    p.add_argument("--out", default="bench/results", help="output folder (bench/results)")
    p.add_argument("--only", action="append", default=[], metavar="SECTION",
                   help="run only this section (repeatable; an unknown name lists the "
                        "sections)")

    p = add("docs", cmd_docs, "build the documentation site offline into docs/_build/html "
            "(warnings are errors; executes the example notebooks)")
    p.add_argument("--out", default=str(Path("docs") / "_build" / "html"),
                   help="output folder (docs/_build/html)")
    p.add_argument("--no-execute", dest="execute", action="store_false",
                   help="do not run the example notebooks (a quick preview: they render "
                        "without outputs)")

    from .sweep_command import add_arguments as sweep_arguments

    sweep_arguments(add("sweep", cmd_sweep, "run a built-in sweep of many co-simulations on "
                        "dask (table + picture; see --list)"))

    from .animate_command import add_animate

    add_animate(add)

    from .linearize_command import add_linearize

    add_linearize(add)

    from .plan_command import add_plan

    add_plan(add)

    from .track_command import add_track

    add_track(add)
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
