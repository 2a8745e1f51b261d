"""Reliability stress run of the project's FMUs, through fmpy's FMI 2.0 API.

    python bench/stress.py --steps 1000000 --cycles 200

The measuring functions (:func:`long_run`, :func:`lifecycles`) are also what the
reliability tests call (a reduced run by default, the full one under ``-m slow``).

1. Long run: ``--steps`` doSteps of RollingTorus in one instance (leaned, rolling at
   3 m/s, h = 1 ms, inputs set every step as a master does), measuring the resident set
   size (``/proc/self/statm``) after a warm-up and the time per step in the first and
   the last 10 %; then ``--trace-steps`` more steps of the same instance under
   tracemalloc (``--no-tracemalloc`` to skip; it makes a step ~30x slower), measuring
   the Python heap growth. Each tenth is timed in 10 chunks; the bound applies to the
   ratio of the fastest chunks of the last and the first tenth (other load on the
   machine slows some chunks down; a real slow-down slows them all).
2. Lifecycles: ``--cycles`` cycles of instantiate -> initialize -> step -> terminate ->
   free in this process, alternating RollingTorus and SteeringController and cycling
   through normal runs, a fallen wheel, a NaN input, a bad step size, invalid parameters
   and a state round trip + reset. Counts the outcomes and every Fatal status; measures
   the RSS growth over the cycles after a warm-up of 10 %, then the Python heap growth
   (tracemalloc) over as many cycles again.

Prints the numbers; ``main(argv)`` returns 0 when every bound holds (long-run growth
<= ``--max-growth-mb``, late/early time per step <= ``--max-drift``, no Fatal, every
cycle ended as expected, Python heap growth per cycle <= ``--max-cycle-kb``), else 1.
The FMUs are built into a temporary folder unless ``--fmu-dir`` names a folder with
RollingTorus.fmu and SteeringController.fmu.
"""

from __future__ import annotations

import gc
import math
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

from torus_fmu.cosim.fmi_driver import DISCARD, FATAL, OK, Slave, cleanup_extracted

from ..cli.arguments import ArgumentParser

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss() -> int:
    """Resident set size of this process in bytes."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def build(dest: Path) -> dict[str, Path]:
    from torus_fmu.fmu.build import build_all

    return {r.spec.model_name: r.fmu for r in build_all(dest, cross_check=False)}


# ---------------------------------------------------------------------- long run
def long_run(fmu: str | Path, steps: int, h: float = 1e-3, trace_steps: int = 0,
             warmup: int | None = None, samples: int = 100) -> dict:
    """``steps`` doSteps in one RollingTorus instance (RSS, time per step), then
    ``trace_steps`` more in the same instance under tracemalloc (Python heap growth)."""
    warmup = max(1000, steps // 100) if warmup is None else warmup
    inst = Slave(fmu, "long", logging=False)
    s = inst.slave
    vr_in = [inst.vr["tau_drive"], inst.vr["tau_steer"]]
    vr_out = [inst.vr[n] for n in ("phi", "speed", "energy")]
    try:
        inst.initialize(phi_start=0.02)
        e0 = inst.get("energy")[0]
        k = 0

        def run(n: int) -> None:
            nonlocal k
            for _ in range(n):
                s.setReal(vr_in, [0.0, 0.0])
                s.doStep(k * h, h)
                k += 1

        run(warmup)
        gc.collect()
        rss0 = rss()
        block = max(1, steps // 10)
        times, best, rss_curve = [], [], []
        done = 0
        sample_every = max(1, steps // samples)
        while done < steps:
            n = min(block, steps - done)
            spent, m, chunk_times = 0.0, 0, []
            while m < n:  # chunks: the RSS is sampled between them, outside the timing
                chunk = min(sample_every, n - m)
                t0 = time.perf_counter()
                run(chunk)
                dt = time.perf_counter() - t0
                spent += dt
                chunk_times.append(dt / chunk)
                m += chunk
                rss_curve.append(rss())
            times.append(spent / n)
            best.append(min(chunk_times))  # robust against other load on the machine
            done += n
        gc.collect()
        rss1 = rss()
        py_growth = py_max = None
        if trace_steps > 0:
            tracemalloc.start()
            try:
                run(min(1000, trace_steps))  # tracemalloc's own first allocations
                gc.collect()
                py0 = tracemalloc.get_traced_memory()[0]
                py_curve = []
                for _ in range(10):
                    run(max(1, trace_steps // 10))
                    py_curve.append(tracemalloc.get_traced_memory()[0])
                gc.collect()
                py_growth = tracemalloc.get_traced_memory()[0] - py0
                py_max = max(py_curve) - py0
            finally:
                tracemalloc.stop()
        phi, speed, energy = s.getReal(vr_out)
    finally:
        inst.close()
    return {
        "steps": steps, "warmup": warmup, "h": h,
        "rss_growth": rss1 - rss0, "rss_max_growth": max(rss_curve) - rss0,
        "trace_steps": trace_steps, "py_growth": py_growth, "py_max_growth": py_max,
        "us_per_step_first": times[0] * 1e6, "us_per_step_last": times[-1] * 1e6,
        "us_per_step_deciles": [t * 1e6 for t in times],
        "drift_mean": times[-1] / times[0],
        "us_per_step_best_deciles": [t * 1e6 for t in best],
        "drift": best[-1] / best[0],
        "final": {"phi": phi, "speed": speed, "energy_rel_change": (energy - e0) / e0},
    }


# ---------------------------------------------------------------------- lifecycles
KINDS = ("normal", "fall", "nan_input", "bad_step", "invalid_parameter", "state_reset")


def one_cycle(fmus: dict[str, Path], i: int, logging: bool = True) -> tuple[str, str, list]:
    """One lifecycle; returns (model, kind, statuses of the calls that were not OK)."""
    model = "RollingTorus" if i % 2 == 0 or "SteeringController" not in fmus \
        else "SteeringController"
    kind = KINDS[(i // 2) % len(KINDS)]
    inst = Slave(fmus[model], f"cycle{i}", logging=logging)
    st = []
    torus = model == "RollingTorus"
    inp = "tau_drive" if torus else "phi"
    h = 0.01
    try:
        if kind == "normal":
            inst.initialize(**({"phi_start": 0.02} if torus else {}))
            for k in range(20):
                st.append(inst.call("doStep", k * h, h)[0])
        elif kind == "fall":
            if torus:
                inst.initialize(phi_start=0.3, theta_dot_start=0.0)
            else:  # the controller has no fall: a roll measurement far outside instead
                inst.initialize()
                inst.set(phi=1.4)
            for k in range(300):
                code = inst.call("doStep", k * h, h)[0]
                st.append(code)
                if code != OK:
                    break
        elif kind == "nan_input":
            inst.initialize()
            inst.set(**{inp: math.nan})
            st.append(inst.call("doStep", 0.0, h)[0])
            inst.set(**{inp: 0.01})
            st.append(inst.call("doStep", 0.0, h)[0])
        elif kind == "bad_step":
            inst.initialize()
            st.append(inst.call("doStep", 0.0, -h)[0])
            st.append(inst.call("doStep", 0.5, h)[0])
            st.append(inst.call("doStep", 0.0, h)[0])
        elif kind == "invalid_parameter":
            inst.initialize(m=-1.0)
            st.append(inst.call("doStep", 0.0, h)[0])
        else:  # state round trip, discarded continuation, reset
            inst.initialize()
            st.append(inst.call("doStep", 0.0, h)[0])
            state = inst.slave.getFMUstate()
            blob = inst.slave.serializeFMUstate(state)
            st.append(inst.call("doStep", h, h)[0])
            inst.slave.setFMUstate(state)
            inst.slave.freeFMUstate(state)
            restored = inst.slave.deSerializeFMUstate(blob)
            inst.slave.setFMUstate(restored)
            inst.slave.freeFMUstate(restored)
            st.append(inst.call("doStep", h, h)[0])
            st.append(inst.call("reset")[0])
            inst.initialize()
            st.append(inst.call("doStep", 0.0, h)[0])
    finally:
        code = inst.call("terminate")[0]
        st.append(code)
        inst.close(terminate=False)
    return model, kind, st


#: the statuses each kind must end with (the others must be OK)
EXPECTED = {
    "normal": lambda st: all(c == OK for c in st),
    "fall": lambda st: DISCARD in st[:-1] or all(c == OK for c in st),
    "nan_input": lambda st: st[:-1] == [DISCARD, OK] and st[-1] == OK,
    "bad_step": lambda st: st == [DISCARD, DISCARD, OK, OK],
    "invalid_parameter": lambda st: st == [DISCARD, OK],
    "state_reset": lambda st: all(c == OK for c in st),
}


def lifecycles(fmus: dict[str, Path], cycles: int, use_tracemalloc: bool = True) -> dict:
    """``cycles`` lifecycles after a warm-up, measuring the RSS; then (``use_tracemalloc``)
    ``cycles`` more under tracemalloc, measuring the Python heap (tracemalloc's own
    bookkeeping would inflate the RSS, hence two passes). Outcome counts of all cycles."""
    warm = max(4, cycles // 10)
    for i in range(warm):
        one_cycle(fmus, i)
    counts: dict[str, int] = {}
    unexpected, fatal = [], 0
    t0 = time.perf_counter()

    def run(first: int) -> None:
        nonlocal fatal
        for i in range(first, first + cycles):
            model, kind, st = one_cycle(fmus, i)
            key = f"{model}/{kind}"
            counts[key] = counts.get(key, 0) + 1
            fatal += st.count(FATAL)
            if not EXPECTED[kind](st):
                unexpected.append((key, st))

    gc.collect()
    rss0 = rss()
    run(warm)
    gc.collect()
    rss_growth = rss() - rss0
    py_growth = None
    if use_tracemalloc:
        tracemalloc.start()
        try:
            one_cycle(fmus, 0)
            gc.collect()
            py0 = tracemalloc.get_traced_memory()[0]
            run(warm + cycles)
            gc.collect()
            py_growth = tracemalloc.get_traced_memory()[0] - py0
        finally:
            tracemalloc.stop()
    return {"cycles": cycles, "warmup": warm, "counts": counts, "fatal": fatal,
            "unexpected": unexpected, "rss_growth": rss_growth, "py_growth": py_growth,
            "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--cycles", type=int, default=200)
    p.add_argument("--fmu-dir", help="folder with the built FMUs (default: build now)")
    p.add_argument("--trace-steps", type=int, default=None,
                   help="steps of the long run's instance continued under tracemalloc "
                        "(default: --steps / 10; tracemalloc makes a step ~30x slower)")
    p.add_argument("--no-tracemalloc", action="store_true")
    p.add_argument("--max-growth-mb", type=float, default=1.0)
    p.add_argument("--max-cycle-kb", type=float, default=4.0,
                   help="largest allowed Python heap growth per lifecycle (kB); pythonfmu "
                        "0.7.0's wrapper keeps about 1.5 kB per instantiation (see base.py)")
    p.add_argument("--max-drift", type=float, default=1.25,
                   help="largest allowed (time per step, last 10 %%) / (first 10 %%)")
    args = p.parse_args(argv)
    tm = not args.no_tracemalloc
    with tempfile.TemporaryDirectory(prefix="torus_stress_") as tmp:
        if args.fmu_dir:
            d = Path(args.fmu_dir)
            fmus = {n: d / f"{n}.fmu" for n in ("RollingTorus", "SteeringController")
                    if (d / f"{n}.fmu").exists()}
        else:
            fmus = build(Path(tmp))
        print(f"FMUs: {', '.join(str(f) for f in fmus.values())}")
        ok = True
        if args.steps > 0:
            print(f"long run: {args.steps} doSteps of RollingTorus (h = 1 ms) ...", flush=True)
            trace = (args.steps // 10 if args.trace_steps is None else args.trace_steps) \
                if tm else 0
            r = long_run(fmus["RollingTorus"], args.steps, trace_steps=trace)
            print(f"  after a warm-up of {r['warmup']} steps:")
            print(f"  RSS growth           {r['rss_growth'] / 1024:10.1f} kB "
                  f"(largest on the way {r['rss_max_growth'] / 1024:.1f} kB)")
            print(f"  time per step (mean) first 10 %: {r['us_per_step_first']:.2f} us, "
                  f"last 10 %: {r['us_per_step_last']:.2f} us, ratio {r['drift_mean']:.3f}")
            print("  deciles, mean (us)   " + " ".join(f"{t:.2f}" for t in
                                                     r["us_per_step_deciles"]))
            print("  deciles, best of 10 chunks (us) " + " ".join(
                f"{t:.2f}" for t in r["us_per_step_best_deciles"])
                + f"; ratio last/first {r['drift']:.3f} (the bound applies to this one)")
            print(f"  final phi {r['final']['phi']:.3e} rad, speed {r['final']['speed']:.4f}"
                  f" m/s, energy change {r['final']['energy_rel_change']:.2e}")
            if trace:
                print(f"  then {trace} more steps of the same instance under tracemalloc: "
                      f"Python heap growth {r['py_growth'] / 1024:.1f} kB (largest on the way "
                      f"{r['py_max_growth'] / 1024:.1f} kB)")
            growth = max(r["rss_growth"], r["py_growth"] or 0)
            if growth > args.max_growth_mb * 2**20:
                print(f"  FAIL: memory growth above {args.max_growth_mb} MB")
                ok = False
            if r["drift"] > args.max_drift:
                print(f"  FAIL: slowed down by more than {args.max_drift}x")
                ok = False
        if args.cycles > 0:
            print(f"lifecycles: {args.cycles} cycles"
                  + (" (and as many again under tracemalloc)" if tm else "") + " ...",
                  flush=True)
            c = lifecycles(fmus, args.cycles, use_tracemalloc=tm)
            for key in sorted(c["counts"]):
                print(f"  {key:40s} {c['counts'][key]:4d}")
            print(f"  Fatal statuses: {c['fatal']}; unexpected outcomes: "
                  f"{len(c['unexpected'])} {c['unexpected'][:5]}")
            per = c["cycles"] or 1
            print(f"  RSS growth {c['rss_growth'] / 1024:.1f} kB "
                  f"({c['rss_growth'] / per / 1024:.2f} kB per cycle)"
                  + (f", Python heap growth {c['py_growth'] / 1024:.1f} kB "
                     f"({c['py_growth'] / per / 1024:.2f} kB per cycle)" if tm else "")
                  + f", {c['seconds']:.1f} s")
            if c["fatal"] or c["unexpected"]:
                ok = False
            if tm and c["py_growth"] > args.max_cycle_kb * 1024 * per:
                print(f"  FAIL: Python heap growth above {args.max_cycle_kb} kB per cycle")
                ok = False
        cleanup_extracted()
    print("OK" if ok else "FAILED")
    return 0 if ok else 1
