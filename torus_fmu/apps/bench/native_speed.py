"""Benchmark rows of the native FMUs (the ``native`` section of ``torus-fmu bench``).

Measured in one run, as ratios (this machine is small and shared):

* one ``fmi2DoStep`` of the native RollingTorus at 1 ms through fmpy (set the inputs,
  step, get every output, as a master does), inputs constant and changing every step,
  against a trivial native FMU built the same way (one input, one state that is the one
  output: the floor of the shared FMI layer) driven with the same calls moving the same
  numbers of values (its input set twice, its output read 18 times, one fmi2GetBoolean:
  fmpy's cost per value is the host's, the same for both, so the ratio is the FMU's own
  work; the ratio to the trivial FMU's own 1-in-1-out loop is reported beside it), and
  against the pythonfmu RollingTorus with inputs changing every step;
* the C host (``c_loop/closed_loop.c``, no Python) running the closed loop of the native
  RollingTorus and SteeringController, 10 s at 1 ms: wall and CPU time as fractions of
  the simulated (real) time.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from .timing import START, interleaved_medians

__all__ = ["bench_native"]


class _Loop:
    """An initialized FMU2Slave; ``run`` does set inputs, doStep, get outputs per step.

    By default it sets every input and reads every output, Reals with fmi2GetReal and
    Booleans with fmi2GetBoolean, as a master does. ``like``: another loop whose call
    pattern this one copies -- the same calls with the same numbers of values (its own
    input and output repeated): the host side of both loops is then identical and the
    difference is the FMU's own work."""

    def __init__(self, path: Path, start: dict[str, float] | None = None,
                 like: _Loop | None = None) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzip = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if start:
            self.fmu.setReal([vr[k] for k in start], list(start.values()))
        self.fmu.exitInitializationMode()
        variables = md.modelVariables
        self.in_vr = [v.valueReference for v in variables if v.causality == "input"]
        self.out_vr = [v.valueReference for v in variables
                       if v.causality == "output" and v.type == "Real"]
        self.bool_vr = [v.valueReference for v in variables
                        if v.causality == "output" and v.type == "Boolean"]
        self.n_in = len(self.in_vr)
        #: read the Boolean outputs (one fmi2GetBoolean a step)
        self.get_bool = bool(self.bool_vr)
        if like is not None:
            self.in_vr = (self.in_vr * like.n_in)[:like.n_in]
            self.out_vr = (self.out_vr * len(like.out_vr))[:len(like.out_vr)]
            # the same call; without Boolean variables of its own it reads none
            self.bool_vr = (self.bool_vr * len(like.bool_vr))[:len(like.bool_vr)]
            self.get_bool = like.get_bool
        self.t = 0.0

    def inputs_for(self, n: int, inputs: Callable[[int], Sequence[float]]) -> list[list]:
        """The input vectors of ``n`` steps (made before the timed loop, the same for both
        loops of a comparison)."""
        m, width = self.n_in, len(self.in_vr)
        return [list((tuple(inputs(k)[:m]) * width)[:width]) for k in range(n)]

    def run(self, us: list[list], dt: float) -> None:
        fmu, in_vr, out_vr, bool_vr, t = self.fmu, self.in_vr, self.out_vr, self.bool_vr, self.t
        get_bool = self.get_bool
        for u in us:
            fmu.setReal(in_vr, u)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            fmu.getReal(out_vr)
            if get_bool:
                fmu.getBoolean(bool_vr)
            t += dt
        self.t = t

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


def _per_step(cases: dict[str, tuple[_Loop, Callable]], n: int, repeats: int
              ) -> dict[str, float]:
    """Median seconds per step of each case (loop, inputs), the repeats interleaved so
    that a change of the machine's load hits every case alike."""
    inputs = [(loop, loop.inputs_for(n, fn)) for loop, fn in cases.values()]  # (untimed)
    runs = [lambda loop=loop, us=us: loop.run(us, 1e-3) for loop, us in inputs]
    return {k: w / n for k, w in zip(cases, interleaved_medians(runs, repeats))}


def _const(k: int) -> tuple[float, float]:
    return (0.0, 0.0)


def _varying(k: int) -> tuple[float, float]:
    # a closed loop's torques: new values every step (small, smooth)
    return (0.05 * math.sin(0.01 * k), 0.02 * math.cos(0.013 * k))


def bench_native(fmu_dir: Path, size: dict, report: Callable[[str], None]) -> dict:
    """The native rows; ``fmu_dir``: the build's dist (pythonfmu FMUs, native/ below)."""
    from torus_fmu.cosim.native_loop import build_host
    from torus_fmu.native.make import build_native_fmu, compiler, native_dir

    native = native_dir(fmu_dir)
    if compiler() is None or not (native / "RollingTorus.fmu").exists():
        report("  native FMUs not built (no C compiler when 'torus-fmu build' ran): skipped")
        return {"skipped": "no native FMUs"}
    repeats, span = size["repeats"], size["span_1ms"]
    n = int(round(span / 1e-3))
    out: dict = {"steps": n}
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        trivial = build_native_fmu("BenchTrivial", 2, tmp, log=None)
        nat = _Loop(native / "RollingTorus.fmu", START)
        loops = {"trivial": _Loop(trivial), "trivial_like": _Loop(trivial, like=nat),
                 "native": nat, "pythonfmu": _Loop(Path(fmu_dir) / "RollingTorus.fmu", START)}
        try:
            t = _per_step({"trivial": (loops["trivial"], _varying),
                           "trivial_like": (loops["trivial_like"], _varying),
                           "native_const": (nat, _const), "native_varying": (nat, _varying),
                           "pythonfmu_varying": (loops["pythonfmu"], _varying)}, n, repeats)
        finally:
            for loop in loops.values():
                loop.close()
        t_triv, t_like = t["trivial"], t["trivial_like"]
        t_nat_c, t_nat_v, t_py_v = t["native_const"], t["native_varying"], t["pythonfmu_varying"]
        out.update(trivial_us=t_triv * 1e6, trivial_same_calls_us=t_like * 1e6,
                   native_const_us=t_nat_c * 1e6, native_varying_us=t_nat_v * 1e6,
                   pythonfmu_varying_us=t_py_v * 1e6,
                   ratio_native_varying_to_trivial=t_nat_v / t_like,
                   ratio_native_const_to_trivial=t_nat_c / t_like,
                   ratio_native_varying_to_trivial_own_calls=t_nat_v / t_triv,
                   pythonfmu_over_native_varying=t_py_v / t_nat_v)
        report(f"  doStep at 1 ms via fmpy (set the inputs, doStep, get every output): trivial "
               f"native FMU {t_like * 1e6:.2f} us with RollingTorus's calls (2 inputs set, 18 "
               f"Reals and 1 Boolean read; {t_triv * 1e6:.2f} us with its own 1 input and 1 "
               f"output), native RollingTorus {t_nat_c * 1e6:.2f} us (constant inputs) / "
               f"{t_nat_v * 1e6:.2f} us (inputs changing) = {t_nat_v / t_like:.2f}x the trivial "
               f"one with the same calls ({t_nat_v / t_triv:.2f}x with its own); pythonfmu "
               f"RollingTorus {t_py_v * 1e6:.2f} us (inputs changing) = "
               f"{t_py_v / t_nat_v:.1f}x the native one")
        # the C host: 10 s (full size) of the closed loop at 1 ms
        host_span = 10.0 if size["repeats"] > 1 else 0.1
        exe = build_host(Path(tmp) / "host")
        dirs = []
        for name in ("RollingTorus", "SteeringController"):
            d = Path(tmp) / name
            shutil.unpack_archive(str(native / f"{name}.fmu"), d, "zip")
            dirs.append(str(d))
        from torus_fmu.cosim.systems import flagship_units

        torus, ctrl = flagship_units(native)  # the host takes their start values
        ts, cs = torus.start_values, ctrl.start_values
        args = [str(exe), *dirs, repr(ts["phi_start"]), repr(ts["theta_dot_start"]),
                repr(ts["psi_dot_start"]), repr(cs["phi_ref"]), repr(cs["speed_ref"]),
                repr(host_span), "0.001", repr(min(5.0, host_span))]
        runs = []
        for _ in range(repeats):
            res = subprocess.run(["env", "-i", *args], capture_output=True, text=True,
                                 timeout=600)
            if res.returncode != 0:
                raise RuntimeError(f"the C host failed: {res.stderr}")
            runs.append({k: float(v) for k, v in (kv.split("=") for kv in res.stdout.split())})
        best = min(runs, key=lambda r: r["cpu_s"])
        wall = sorted(r["wall_s"] for r in runs)[len(runs) // 2]
        out["c_host"] = {"sim_s": host_span, "step_s": 1e-3, "cpu_s": best["cpu_s"],
                         "wall_s_median": wall, "cpu_fraction_of_real_time":
                         best["cpu_s"] / host_span, "wall_fraction_of_real_time":
                         wall / host_span, "max_roll_error_deg_after_5s":
                         best["max_roll_error_deg"]}
        report(f"  C host closed loop {host_span:g} s at 1 ms: CPU {best['cpu_s'] * 1e3:.1f} ms "
               f"= {100 * best['cpu_s'] / host_span:.2f} % of real time (wall, median: "
               f"{100 * wall / host_span:.2f} %)")
    out["targets"] = {
        "native_doStep_1ms_at_most_1.5x_trivial_native": out[
            "ratio_native_varying_to_trivial"] <= 1.5,
        "native_at_least_5x_cheaper_than_pythonfmu_inputs_changing": out[
            "pythonfmu_over_native_varying"] >= 5.0,
        "c_host_closed_loop_under_1%_of_real_time": out["c_host"][
            "cpu_fraction_of_real_time"] < 0.01,
    }
    return out
