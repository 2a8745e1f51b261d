"""Benchmarks: cost per step against the FMI floor, accuracy against cost, scaling.

Run ``torus-fmu bench`` (or ``python bench/run.py``); ``--size tiny`` is the CI
smoke test (not timed there). Everything is measured in one run and reported
as ratios, since this machine is small and noisy: medians of repeats.

Sections (issue 6):

* ``floor``: an empty pythonfmu slave with the same number of inputs and
  outputs as RollingTorus, stepped through fmpy's FMU2Slave with the same
  set/get pattern, against RollingTorus at 1, 10 and 100 ms (inputs constant,
  and inputs changing every step as in a closed loop);
* ``controller``: the SteeringController at 1 ms, every input changing, against its empty
  twin with the same set/get pattern;
* ``physics``: one right-hand-side call, one internal step, our stepper against
  scipy's ``solve_ivp`` (RK45, DOP853) on the same right-hand side and span;
* ``accuracy``: error in phi after 5 s against a tight reference versus wall
  time, for each communication step and tolerance;
* ``coupled``: the closed-loop scenario (torus + controller) at 1 ms;
* ``scaling``: wall time against simulated time and against the number of
  instances stepped in one process; peak memory;
* ``stability_chart``: the physics core's Fig. 3 computation;
* ``sweep``: closed-loop cases on 1 and 2 dask workers, the per-case overhead, the
  ``fig3-by-simulation`` sweep (:mod:`torus_fmu.apps.bench.sweep_rates`).
"""

from __future__ import annotations

import json
import math
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from torus_fmu.cosim.fmi_driver import Slave, cleanup_extracted

from ..cli.arguments import ArgumentParser
from .timing import START, interleaved_medians, median_time

__all__ = ["main", "run_benchmarks"]

ROLLING_TORUS_OUTPUTS = (
    "phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "x", "y", "z", "speed",
    "x_contact", "y_contact", "F_long", "F_lat", "F_normal", "mu_required", "energy", "power",
)
INPUTS = ("tau_drive", "tau_steer")

# The empty slaves derive from the project's CompatSlave (its pythonfmu_compat module is
# copied into them): the floor pays pythonfmu's own doStep/set/get and nothing of ours, and
# carries the exit-time fix, so a process that loaded one exits cleanly.
_EMPTY_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu_compat import CompatSlave


class {name}(CompatSlave):
    """Empty slave: the Real variables of {like}, a doStep that does nothing."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
{fields}
{registrations}

    def do_step(self, current_time, step_size):
        return True
'''

SIZES = {
    # name: (sim seconds at 1 ms, repeats, accuracy tolerances, scaling spans, instances)
    "tiny": dict(span_1ms=0.05, repeats=1, tolerances=(1e-6,), spans=(0.1,),
                 instances=(1, 2), coupled=0.05, coupled_repeats=1, chart=(3, 20),
                 acc_span=1.0),
    "full": dict(span_1ms=2.0, repeats=5, tolerances=(1e-6, 1e-7, 1e-8, 1e-9, 1e-10),
                 spans=(1.0, 10.0, 100.0), instances=(1, 4, 16), coupled=10.0,
                 coupled_repeats=3, chart=(21, 400), acc_span=5.0),
}


def build_empty_slave(out_dir: Path, like: Path | None = None) -> Path:
    """Build an empty reference slave (pythonfmu, a doStep that does nothing).

    Without ``like``: the inputs and outputs of RollingTorus that :class:`_Slave` sets and
    reads. With ``like`` (an FMU): every Real input, output and parameter of that FMU with
    its start value, so that a master can drive the twin exactly as it drives ``like``
    (same connections, same start values, same set/get pattern).
    """
    from pythonfmu.builder import FmuBuilder

    if like is None:
        name, what = "BenchEmpty", "RollingTorus's bench pattern"
        variables = [(n, "input", 0.0) for n in INPUTS] + [
            (n, "output", 0.0) for n in ROLLING_TORUS_OUTPUTS]
    else:
        from fmpy import read_model_description

        md = read_model_description(str(like))
        name, what = f"Empty{md.modelName}", md.modelName
        variables = [(v.name, v.causality, float(v.start or 0.0)) for v in md.modelVariables
                     if v.type == "Real" and v.causality in ("input", "output", "parameter")]
    fields = "\n".join(f"        self.{n} = {start!r}" for n, _, start in variables)
    extra = {"parameter": ", variability=Fmi2Variability.tunable"}
    regs = "\n".join(
        f"        self.register_variable(Real({n!r}, causality=Fmi2Causality.{c}"
        f"{extra.get(c, '')}))" for n, c, _ in variables)
    src_dir = Path(tempfile.mkdtemp(prefix="bench_empty_"))
    src = src_dir / f"{name}.py"
    src.write_text(_EMPTY_SLAVE.format(name=name, like=what, fields=fields,
                                       registrations=regs))
    from torus_fmu.fmu import pythonfmu_compat

    compat = src_dir / "pythonfmu_compat.py"  # beside the script: the builder imports it
    shutil.copyfile(pythonfmu_compat.__file__, compat)
    out_dir.mkdir(parents=True, exist_ok=True)
    return Path(FmuBuilder.build_FMU(src, dest=out_dir, project_files=[compat]))


class _Slave(Slave):
    """An instantiated, initialized instance (no logging, as a production master), stepped
    with RollingTorus's set/get pattern (:mod:`torus_fmu.cosim.fmi_driver` underneath)."""

    def __init__(self, path: Path, start: dict[str, float] | None = None,
                 instance: str = "bench") -> None:
        super().__init__(path, instance, logging=False)
        self.initialize(**(start or {}))

    def run(self, n: int, dt: float,  # type: ignore[override]
            inputs: Callable[[int], Sequence[float]]) -> None:
        """n steps: set the inputs, doStep, get RollingTorus's outputs."""
        super().run(n, dt, inputs, INPUTS, ROLLING_TORUS_OUTPUTS)


def _const_inputs(k: int) -> tuple[float, float]:
    return (0.0, 0.0)


def _varying_inputs(k: int) -> tuple[float, float]:
    # a small, ever-changing torque like a controller's output
    return (1e-3 * math.sin(1e-2 * k), 1e-3 * math.cos(1e-2 * k))


def bench_floor(torus: Path, empty: Path, size: dict, report: Callable[[str], None]) -> dict:
    """Microseconds per doStep: empty slave vs RollingTorus at 1, 10, 100 ms.

    The cases are timed in interleaved rounds (empty slave, then every RollingTorus case,
    ``repeats`` times) and each is the median of its rounds, so that a change of the
    machine's load during the run shifts all of them alike and the ratios hold.
    """
    repeats = size["repeats"]
    span = size["span_1ms"]
    n_empty = int(round(span / 1e-3))
    cases = [(label, inputs, dt, max(2, int(round(span / 1e-3 * (1e-3 / dt) ** 0.5))))
             for label, inputs in (("constant inputs", _const_inputs),
                                   ("inputs change every step", _varying_inputs))
             for dt in (1e-3, 1e-2, 1e-1)]
    empty_slave = _Slave(empty)
    slaves = [_Slave(torus, START, instance=f"bench{i}") for i in range(len(cases))]
    walls = interleaved_medians(
        [lambda: empty_slave.run(n_empty, 1e-3, _const_inputs)]
        + [lambda s=s, n_=nsteps, d=dt, f=inputs: s.run(n_, d, f)
           for s, (_, inputs, dt, nsteps) in zip(slaves, cases)], repeats)
    for x in [empty_slave] + slaves:
        x.close()
    t_empty = walls[0] / n_empty
    out: dict = {"rows": [], "empty_us_per_step": t_empty * 1e6}
    report(f"  empty slave: {t_empty * 1e6:.1f} us/doStep")
    for (label, _, dt, nsteps), wall in zip(cases, walls[1:]):
        per = wall / nsteps
        row = {"inputs": label, "step_s": dt, "us_per_step": per * 1e6,
               "ms_per_sim_s": per / dt * 1e3, "ratio_to_empty": per / t_empty}
        out["rows"].append(row)
        report(f"  RollingTorus dt={dt:g} s ({label}): {per * 1e6:.1f} us/doStep, "
               f"{per / dt * 1e3:.2f} ms per simulated s, {per / t_empty:.2f}x empty")
    const = {r["step_s"]: r for r in out["rows"] if r["inputs"] == "constant inputs"}
    vary = {r["step_s"]: r for r in out["rows"] if r["inputs"] != "constant inputs"}
    out["ratio_1ms_to_empty"] = const[1e-3]["ratio_to_empty"]
    out["ratio_1ms_changing_to_empty"] = vary[1e-3]["ratio_to_empty"]
    out["cost_per_sim_s_100ms_over_1ms"] = const[1e-1]["ms_per_sim_s"] / const[1e-3]["ms_per_sim_s"]
    return out


CONTROLLER_INPUTS = ("phi", "phi_dot", "theta_dot", "psi_dot", "speed")
CONTROLLER_OUTPUTS = ("tau_steer", "tau_drive", "phi_ref_filtered", "speed_ref_filtered")


def bench_controller(fmu_dir: Path, size: dict, report: Callable[[str], None]) -> dict:
    """Microseconds per doStep of the SteeringController at 1 ms against its empty twin
    (:func:`build_empty_slave` ``like=``), both with the controller's set/get pattern in a
    closed loop (the five measurements set, the four outputs read); interleaved rounds,
    medians (as :func:`bench_floor`)."""
    from torus_fmu.cosim import systems as C

    ctrl = fmu_dir / "SteeringController.fmu"
    phi, theta_dot = C.FLAGSHIP_TURN
    op = C.green_turn(phi, theta_dot)
    start = {"phi_ref": phi, "speed_ref": op["speed"]}

    def measured(k: int) -> tuple[float, ...]:
        # the flagship turn with a small roll oscillation: every input changes every step
        w = math.sin(2e-2 * k)
        return (phi + 1e-2 * w, 0.1 * math.cos(2e-2 * k), theta_dot, op["psi_dot"],
                op["speed"] * (1.0 + 1e-3 * w))

    n = int(round(size["span_1ms"] / 1e-3))
    with tempfile.TemporaryDirectory() as tmp:
        twin_fmu = build_empty_slave(Path(tmp), like=ctrl)
        slaves = [Slave(p, f"bench_ctrl{i}", logging=False) for i, p in
                  enumerate((twin_fmu, ctrl))]
        for x in slaves:
            x.initialize(**start)
        walls = interleaved_medians(
            [lambda x=x: x.run(n, 1e-3, measured, CONTROLLER_INPUTS, CONTROLLER_OUTPUTS)
             for x in slaves], size["repeats"])
        for x in slaves:
            x.close()
    t_empty, t_ctrl = (w / n for w in walls)
    out = {"empty_twin_us_per_step": t_empty * 1e6, "us_per_step": t_ctrl * 1e6,
           "ratio_to_empty_twin": t_ctrl / t_empty}
    report(f"  empty twin of the SteeringController: {t_empty * 1e6:.1f} us/doStep; "
           f"SteeringController at 1 ms (inputs changing every step): {t_ctrl * 1e6:.1f} "
           f"us/doStep, {t_ctrl / t_empty:.2f}x its empty twin")
    return out


def bench_physics(size: dict, report: Callable[[str], None]) -> dict:
    """One RHS call, one internal step, our stepper vs scipy solve_ivp on the same RHS."""
    from scipy.integrate import solve_ivp

    from torus_fmu import paper_wheel
    from torus_fmu.core.integrator import DormandPrince45, Stepper

    model = paper_wheel()
    rhs = model.make_rhs()
    y0 = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -12.0, 0.5]
    n = 20000 if size is SIZES["full"] else 200
    t_rhs = median_time(lambda: [rhs(y0, 0.0, 0.0) for _ in range(n)], size["repeats"]) / n
    solver = DormandPrince45(rhs, 0.0, y0, rtol=1e-8, atol=1e-10, args=(0.0, 0.0))

    def steps() -> None:
        for _ in range(n // 10):
            solver.step()

    t_step = median_time(steps, size["repeats"]) / (n // 10)
    span = size["acc_span"]
    out = {"rhs_us": t_rhs * 1e6, "internal_step_us": t_step * 1e6, "span_s": span}

    def ours() -> None:
        st = Stepper(DormandPrince45(rhs, 0.0, y0, rtol=1e-8, atol=1e-10, args=(0.0, 0.0)))
        st.advance(span, (0.0, 0.0))

    out["stepper_ms"] = median_time(ours, size["repeats"]) * 1e3
    for method in ("RK45", "DOP853"):
        def scipy_run(method=method) -> None:
            solve_ivp(lambda t, y: rhs(y, 0.0, 0.0), (0.0, span), y0, method=method,
                      rtol=1e-8, atol=1e-10)
        out[f"solve_ivp_{method}_ms"] = median_time(scipy_run, size["repeats"]) * 1e3
    report(f"  one RHS call: {t_rhs * 1e6:.2f} us; one internal DOPRI5 step: "
           f"{t_step * 1e6:.1f} us")
    report(f"  {span:g} s span at rtol 1e-8: ours {out['stepper_ms']:.1f} ms, solve_ivp RK45 "
           f"{out['solve_ivp_RK45_ms']:.1f} ms, DOP853 {out['solve_ivp_DOP853_ms']:.1f} ms")
    return out


def bench_accuracy(torus: Path, size: dict, report: Callable[[str], None]) -> dict:
    """Error in phi after the span against a tight reference, versus wall time."""
    from torus_fmu import paper_wheel
    from torus_fmu.analysis.reference import simulate

    span = size["acc_span"]
    start = START

    # piecewise-constant drive (steps at multiples of 100 ms, the same for every dt)
    def torque(t: float) -> tuple[float, float]:
        return (0.5, 0.2) if 0.5 * span <= t < 0.8 * span else (0.0, 0.0)

    y0 = [start["phi_start"], 0.0, 0.0, 0.0, 0.0, 0.0, start["theta_dot_start"],
          start["psi_dot_start"]]
    schedule = [(t, torque(t)) for t in (0.0, 0.5 * span, 0.8 * span)]
    phi_ref = float(simulate(paper_wheel(), y0, (0.0, span), u=schedule).y[0, -1])
    rows = []
    for tol in size["tolerances"]:
        for dt in (1e-3, 1e-2, 1e-1):
            n = int(round(span / dt))
            slave = _Slave(torus, dict(start, tolerance=tol))
            vr_phi = slave.vr["phi"]
            t0 = time.perf_counter()
            slave.run(n, dt, lambda k, dt=dt: torque(k * dt))
            wall = time.perf_counter() - t0
            err = abs(slave.slave.getReal([vr_phi])[0] - phi_ref)
            slave.close()
            rows.append({"tolerance": tol, "step_s": dt, "phi_error_rad": err, "wall_s": wall})
            report(f"  tol {tol:g} dt {dt:g}: |phi error| {err:.2e} rad, wall {wall * 1e3:.1f} ms")
    return {"span_s": span, "rows": rows}


def bench_scaling(torus: Path, size: dict, report: Callable[[str], None]) -> dict:
    """Wall time vs simulated time and vs number of instances; peak memory."""
    rows_t, rows_n = [], []
    dt = 1e-2
    for span in size["spans"]:
        slave = _Slave(torus, START)
        n = int(round(span / dt))
        t0 = time.perf_counter()
        slave.run(n, dt, _const_inputs)
        wall = time.perf_counter() - t0
        slave.close()
        rows_t.append({"sim_s": span, "wall_s": wall, "wall_per_sim_s": wall / span})
        report(f"  {span:g} s simulated at dt {dt:g}: {wall:.3f} s wall")
    span = size["spans"][0]
    for count in size["instances"]:
        slaves = [_Slave(torus, START, instance=f"i{i}") for i in range(count)]
        n = int(round(span / dt))
        t0 = time.perf_counter()
        for _ in range(n):
            for s in slaves:
                s.run(1, dt, _const_inputs)
        wall = time.perf_counter() - t0
        for s in slaves:
            s.close()
        rows_n.append({"instances": count, "wall_s": wall, "wall_per_instance_s": wall / count})
        report(f"  {count} instance(s), {span:g} s each: {wall:.3f} s wall")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    report(f"  peak resident memory of the benchmark process: {peak:.0f} MB")
    return {"time": rows_t, "instances": rows_n, "peak_rss_mb": peak}


def bench_coupled(fmu_dir: Path, size: dict, report: Callable[[str], None]) -> dict:
    """The flagship closed loop (torus + controller, Gauss-Seidel) at 1 ms: wall time, RTF.

    Against the floor of the master: the same master, connections and start values with
    both FMUs replaced by empty twins (:func:`build_empty_slave` ``like=``), timed in
    interleaved rounds; the ratio of the medians is the closed loop's cost per step over
    the master's and the FMI bridge's own. Where the build made the native FMUs, the same
    closed loop with them (same master) is timed in the same rounds.
    """
    from torus_fmu.cosim import Unit
    from torus_fmu.cosim import systems as C
    from torus_fmu.native.make import native_dir

    span = size["coupled"]
    torus, ctrl = C.flagship_units(fmu_dir)
    connections = C.closed_loop(torus, ctrl)
    native = native_dir(fmu_dir)
    has_native = all((native / f"{n}.fmu").is_file()
                     for n in ("RollingTorus", "SteeringController"))
    with tempfile.TemporaryDirectory() as tmp:
        twins = [Unit(u.name, build_empty_slave(Path(tmp) / u.name, like=Path(u.fmu)),
                      dict(u.start_values)) for u in (torus, ctrl)]
        last: dict[str, list] = {"python": [], "native": []}  # results, for their status
        cases = [lambda: last["python"].append(C.run([torus, ctrl], connections, span, 1e-3)),
                 lambda: C.run(twins, connections, span, 1e-3)]
        if has_native:
            units = list(C.flagship_units(native))
            cases.append(lambda: last["native"].append(C.run(units, connections, span, 1e-3)))
        walls = interleaved_medians(cases, size["coupled_repeats"])
    wall, floor = walls[:2]
    status = last["python"][-1].status
    steps = int(round(span / 1e-3))
    rtf = span / wall
    out = {"sim_s": span, "wall_s": wall, "faster_than_real_time": rtf, "status": status,
           "us_per_step": wall / steps * 1e6, "empty_twins_wall_s": floor,
           "empty_twins_us_per_step": floor / steps * 1e6, "ratio_to_empty_twins": wall / floor}
    report(f"  closed loop {span:g} s at 1 ms ({status}): {wall:.2f} s wall, "
           f"{rtf:.1f}x faster than real time, {out['us_per_step']:.1f} us per step")
    report(f"  same master, two empty twins: {floor:.2f} s wall, "
           f"{out['empty_twins_us_per_step']:.1f} us per step; closed loop "
           f"{wall / floor:.2f}x that")
    if has_native:
        nat = walls[2]
        out["native"] = {"wall_s": nat, "faster_than_real_time": span / nat,
                         "us_per_step": nat / steps * 1e6, "ratio_to_empty_twins": nat / floor,
                         "status": last["native"][-1].status}
        report(f"  same master, the native FMUs ({out['native']['status']}): {nat:.2f} s wall, "
               f"{span / nat:.1f}x faster than real time, {nat / steps * 1e6:.1f} us per step, "
               f"{nat / floor:.2f}x the empty twins")
    else:
        report("  same master, the native FMUs: not built (no C compiler at 'torus-fmu build')")
    return out


def bench_chart(size: dict, report: Callable[[str], None]) -> dict:
    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis

    n_phi, n_speeds = size["chart"]
    phis = [2.0 * i for i in range(n_phi)]
    model = paper_wheel()
    t0 = time.perf_counter()
    analysis.stability_chart(model, phis_deg=phis, n_speeds=n_speeds)
    wall = time.perf_counter() - t0
    report(f"  stability chart {n_phi} roll angles x {n_speeds} speeds: {wall:.2f} s")
    return {"roll_angles": n_phi, "speeds": n_speeds, "wall_s": wall}


def _floor(ctx: dict) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        ctx["report"]("building the empty reference slave ...")
        empty = build_empty_slave(Path(tmp))
        return bench_floor(ctx["torus"], empty, ctx["size"], ctx["report"])


def _native(ctx: dict) -> dict:
    from .native_speed import bench_native

    return bench_native(ctx["dist"], ctx["size"], ctx["report"])


def _sweep(ctx: dict) -> dict:
    from .sweep_rates import bench_sweep

    out = bench_sweep(ctx["dist"], ctx["size_name"], ctx["report"])
    cleanup_extracted()
    return out


def _plan(ctx: dict) -> dict:
    from .plan_solve import bench_plan

    return bench_plan(ctx["dist"], ctx["size_name"], ctx["report"])


def _viewer(ctx: dict) -> dict:
    from .viewer_frames import bench_viewer

    return bench_viewer(ctx["dist"], ctx["size_name"], ctx["report"])


#: the sections in the order they run: name -> (title, runner(context) -> its results)
SECTIONS: dict[str, tuple[str, Callable[[dict], dict]]] = {
    "floor": ("cost per doStep through fmpy", _floor),
    "controller": ("cost per doStep of the SteeringController through fmpy",
                   lambda c: bench_controller(c["dist"], c["size"], c["report"])),
    "physics": ("the right-hand side and stepper alone",
                lambda c: bench_physics(c["size"], c["report"])),
    "accuracy": ("error in phi against cost",
                 lambda c: bench_accuracy(c["torus"], c["size"], c["report"])),
    "coupled": ("closed-loop co-simulation",
                lambda c: bench_coupled(c["dist"], c["size"], c["report"])),
    "native": ("the C FMUs (dist/native)", _native),
    "scaling": ("simulated time, instances, memory",
                lambda c: bench_scaling(c["torus"], c["size"], c["report"])),
    "stability_chart": ("the stability chart of Fig. 3",
                        lambda c: bench_chart(c["size"], c["report"])),
    "sweep": ("cases on dask workers", _sweep),
    "viewer": ("the flagship as MP4 and as the HTML viewer", _viewer),
    "plan": ("the roll-in planned through the FMU and the symbolic model", _plan),
}


#: the sections that need an optional extra of the project (the rest need none)
EXTRA_OF = {"sweep": "sweep", "viewer": "viewer", "plan": "plan"}


def targets(results: dict, size_name: str) -> dict[str, bool]:
    """The targets judged from the sections that ran (name -> met)."""
    r = results.get
    checks: dict[str, tuple[str, Callable[[dict], bool]]] = {
        "doStep_1ms_at_most_1.5x_empty": ("floor", lambda f: f["ratio_1ms_to_empty"] <= 1.5),
        "doStep_1ms_changing_inputs_at_most_2x_empty":
            ("floor", lambda f: f["ratio_1ms_changing_to_empty"] <= 2.0),
        "cost_per_sim_s_100ms_at_most_1/20_of_1ms":
            ("floor", lambda f: f["cost_per_sim_s_100ms_over_1ms"] <= 1.0 / 20.0),
        "controller_doStep_1ms_at_most_1.5x_empty_twin":
            ("controller", lambda c: c["ratio_to_empty_twin"] <= 1.5),
        "coupled_at_least_20x_real_time":
            ("coupled", lambda c: c["faster_than_real_time"] >= 20.0),
        "coupled_step_at_most_2.5x_empty_twins":
            ("coupled", lambda c: c["ratio_to_empty_twins"] <= 2.5),
        "stability_chart_under_5s": ("stability_chart", lambda c: c["wall_s"] < 5.0),
        "sweep_2_workers_at_least_1.7x_1_worker":
            ("sweep", lambda w: w["speedup_2_over_1"] >= 1.7),
        "sweep_overhead_per_case_under_5%": ("sweep", lambda w: w["overhead_fraction"] < 0.05),
        "fig3_by_simulation_under_10_min": ("sweep", lambda w: w["fig3"]["wall_s"] < 600.0),
    }
    out = {name: fn(r(sec)) for name, (sec, fn) in checks.items() if r(sec) is not None}
    out.update((r("native") or {}).get("targets", {}))
    out.update((r("sweep") or {}).get("targets", {}))  # --native sweeps (sweep.bench)
    out.update((r("plan") or {}).get("targets", {}))
    if size_name == "full" and r("viewer"):  # the 35 s flagship (tiny draws 1 s, no browser)
        out["viewer_mp4_of_35s_under_60s"] = r("viewer")["mp4"]["wall_s"] < 60.0
        out["viewer_html_opens_and_plays_under_5s"] = \
            r("viewer")["html"].get("open_and_play_s", math.inf) < 5.0
    return out


#: the pythonfmu speed targets the CPython floor rules out (docs/benchmarks.md, "Why the
#: pythonfmu targets are out of reach": one Dormand-Prince step alone costs about 1.6x the
#: empty slave's whole doStep; the native FMUs are the fast path): reported as measurements
#: against the floor, not as missed targets. name -> (section, measured value, its words)
AGAINST_FLOOR: dict[str, tuple[str, Callable[[dict], float], str]] = {
    "doStep_1ms_at_most_1.5x_empty":
        ("floor", lambda f: f["ratio_1ms_to_empty"], "{:.2f}x the empty slave"),
    "doStep_1ms_changing_inputs_at_most_2x_empty":
        ("floor", lambda f: f["ratio_1ms_changing_to_empty"], "{:.2f}x the empty slave"),
    "cost_per_sim_s_100ms_at_most_1/20_of_1ms":
        ("floor", lambda f: 1.0 / f["cost_per_sim_s_100ms_over_1ms"], "1/{:.1f} of 1 ms"),
    "controller_doStep_1ms_at_most_1.5x_empty_twin":
        ("controller", lambda c: c["ratio_to_empty_twin"], "{:.2f}x its empty twin"),
    "coupled_at_least_20x_real_time":
        ("coupled", lambda c: c["faster_than_real_time"], "{:.1f}x real time"),
    "coupled_step_at_most_2.5x_empty_twins":
        ("coupled", lambda c: c["ratio_to_empty_twins"], "{:.2f}x the empty twins"),
}


def target_lines(results: dict) -> list[str]:
    """The verdict lines of a full run: ``met``/``MISSED`` for the targets a change can
    meet; the pythonfmu rows the CPython floor rules out as what they measure, with the
    target beside it (``above``: the floor's side of the target; ``met``: within it)."""
    judged = results["targets"]
    lines = [f"targets (size {results['size']}):"]
    lines += [f"  {'met   ' if ok else 'MISSED'} {name}" for name, ok in judged.items()
              if name not in AGAINST_FLOOR]
    floor = [(name, ok) for name, ok in judged.items() if name in AGAINST_FLOOR]
    if floor:
        lines.append("measured against the CPython floor (pythonfmu FMUs: no change to them "
                     "can meet these targets, see docs/benchmarks.md; the native FMUs are "
                     "the fast path):")
        for name, ok in floor:
            section, value, words = AGAINST_FLOOR[name]
            lines.append(f"  {'met   ' if ok else 'above '} {words.format(value(results[section]))}"
                         f" (target {name})")
    return lines


def run_benchmarks(size_name: str = "full", fmu_dir: Path = Path("dist"),
                   report: Callable[[str], None] = print,
                   only: Sequence[str] | None = None) -> dict:
    """Run the sections (every one, or those in ``only``, in :data:`SECTIONS` order) and
    return the results as a JSON-able dict with the targets they judge."""
    unknown = sorted(set(only or ()) - set(SECTIONS))
    if unknown:
        raise ValueError(f"unknown section(s) {', '.join(unknown)}; the sections: "
                         + ", ".join(SECTIONS))
    torus = fmu_dir / "RollingTorus.fmu"
    if not torus.exists():
        raise FileNotFoundError(f"{torus} missing: run 'torus-fmu build' first")
    ctx = {"size": SIZES[size_name], "size_name": size_name, "dist": fmu_dir, "torus": torus,
           "report": report}
    results: dict = {"size": size_name, "python": sys.version.split()[0]}
    for name, (title, run) in SECTIONS.items():
        if only and name not in only:
            continue
        report(f"[{name}] {title}")
        results[name] = run(ctx)
    results["targets"] = targets(results, size_name)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog="torus-fmu bench", description=__doc__.split("\n")[0])
    parser.add_argument("--size", choices=sorted(SIZES), default="full")
    parser.add_argument("--dist", default="dist", help="folder of the built FMUs")
    parser.add_argument("--out", default="bench/results", help="folder for results.json")
    parser.add_argument("--only", action="append", choices=list(SECTIONS), metavar="SECTION",
                        help="run only this section (repeatable): " + ", ".join(SECTIONS))
    args = parser.parse_args(argv)
    results = run_benchmarks(args.size, Path(args.dist), only=args.only)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / (f"bench_{args.size}.json" if not args.only
                  else f"bench_{args.size}_{'_'.join(args.only)}.json")
    path.write_text(json.dumps(results, indent=2))
    if args.size == "full":
        print()
        for line in target_lines(results):
            print(line)
    else:  # a smoke run: too short to judge a target by
        print(f"\nsize {args.size} is a smoke run (every section runs once, briefly); its "
              "numbers are not measurements, so the targets are judged only with --size full")
    print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
