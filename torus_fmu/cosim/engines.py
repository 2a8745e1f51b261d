"""One SSP, three co-simulation engines, and their comparison.

* :func:`run_ssp_master` -- the project's :class:`~torus_fmu.cosim.master.Master` on the
  SSP's components, connections, parameter sets and default experiment;
* :func:`run_ssp_libcosim` -- OSP libcosim's own SSP loader (``libcosimpy``
  ``CosimExecution.from_ssp_file``), recording after every step;
* :func:`run_ssp_fmpy` -- ``fmpy.ssp.simulation.simulate_ssp`` called with what the SSP
  holds (:func:`~torus_fmu.cosim.ssp.fmpy_arguments`);
* :func:`compare_results` / :func:`compare_engines`.

How the engines differ (read from their sources: fmpy 0.3.x, libcosim 0.10.x):

* libcosim's ``fixed_step_algorithm`` initializes like the master (start values before
  ``fmi2EnterInitializationMode``, ``n`` exchange iterations in initialization mode, a
  transfer after leaving it) and then steps Jacobi, so it and the Jacobi master agree to
  round-off. Its time is integer nanoseconds (communication points differ by ~1 ulp). The
  row at the start time is not observable (libcosim initializes inside its first step).
* ``fmpy.ssp.simulate_ssp`` applies only the ``parameter_set`` passed to it (not the
  SSD's bindings, not its experiment); every connector value starts at 0.0, so in the
  first step every connected input is zero instead of the connected output (a start
  transient: the controller sees phi = speed = 0 and commands a saturated steer torque in
  its first step, which the torus feels in its second); it is Jacobi; each of its rows is
  labelled with the time at the *start* of the step but holds the values at its *end*
  (:func:`run_ssp_fmpy` relabels the rows with the end time); the initial values are not
  recorded; it loops ``while time < stop_time`` adding the step, so the runner stops it
  half a step early against float round-off.
"""

from __future__ import annotations

import math
import os
import tempfile
import time as _time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .master import CoSimResult, Master, run_metadata, split_name
from .ssp import fmpy_arguments, read_ssp

__all__ = ["ENGINES", "common_rows", "compare_engines", "compare_results", "run_ssp",
           "run_ssp_fmpy", "run_ssp_libcosim", "run_ssp_master"]


def run_ssp_master(ssp_path: str | os.PathLike, stop_time: float | None = None,
                   step_size: float | None = None, ordering: str = "jacobi",
                   record: Sequence[str] | None = None,
                   parameter_set: str | None = None) -> CoSimResult:
    """Run an SSP with :class:`Master` (its components, connections, parameter sets, step);
    with ``parameter_set``, only the component sets of that name (the OSP convention, see
    :func:`~torus_fmu.cosim.ssp.read_ssp`)."""
    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp, parameter_set)
        h, stop = c.run_settings(step_size, stop_time)
        with Master(c.units, c.connections, h, ordering=ordering) as m:
            res = m.simulate(stop, start_time=c.start_time, record=record)
    res.engine = f"master ({ordering})"
    return res


def run_ssp_fmpy(ssp_path: str | os.PathLike, stop_time: float | None = None,
                 step_size: float | None = None) -> CoSimResult:
    """Run an SSP with ``fmpy.ssp.simulation.simulate_ssp`` given the SSP's own experiment
    and system-level parameter set; rows relabelled with the time at the end of their step,
    columns the SSD's connectors (``"<unit>.<connector>"``)."""
    from fmpy.ssp.simulation import simulate_ssp

    kw = fmpy_arguments(ssp_path)
    h = step_size or kw["step_size"]
    stop = stop_time if stop_time is not None else kw["stop_time"]
    if h is None or stop is None:
        raise ValueError("step_size and stop_time are needed (not in the SSP)")
    wall0 = _time.perf_counter()
    raw = simulate_ssp(str(ssp_path), start_time=kw["start_time"], stop_time=stop - 0.5 * h,
                       step_size=h, parameter_set=kw.get("parameter_set"))
    wall = _time.perf_counter() - wall0
    data = raw.copy()
    data["time"] = kw["start_time"] + h * np.arange(1, len(data) + 1)
    return CoSimResult(data=data, steps=len(data), step_size=h, ordering="jacobi",
                       wall_time=wall, engine="fmpy.ssp", stop_time=float(stop),
                       meta=_ssp_metadata(ssp_path))


def _ssp_metadata(ssp_path: str | os.PathLike) -> dict[str, Any]:
    """:func:`run_metadata` of an SSP's components with its parameter bindings."""
    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        return run_metadata(read_ssp(ssp_path, tmp).units)


def run_ssp_libcosim(ssp_path: str | os.PathLike, stop_time: float | None = None,
                     step_size: float | None = None, record: Sequence[str] | None = None,
                     log_level: str = "ERROR") -> CoSimResult:
    """Run an SSP with OSP libcosim's SSP loader (``libcosimpy``), recording after every step.

    ``CosimExecution.from_ssp_file`` loads the archive: components, connections, the
    parameter sets (of parameters and inputs only) and, unless ``step_size`` is given,
    the step of the OSP algorithm annotation. A last-value observer is read after each
    ``step()``; ``record`` defaults to every connector of the SSD. Rows start at
    ``start + step``. ``log_level`` sets libcosim's console log level (``TRACE`` ..
    ``FATAL``; its default prints every FMI call).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel[log_level.upper()])
    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp)
        meta = run_metadata(c.units)
    h, stop = c.run_settings(step_size, stop_time)
    n_steps = int(round((stop - c.start_time) / h))
    h_ns = int(round(h * 1e9))
    if abs(h_ns * 1e-9 - h) > 1e-15 * max(1.0, h):
        raise ValueError(f"step {h!r} s is not a whole number of nanoseconds")
    ssp = str(Path(ssp_path).resolve())
    execution = (CosimExecution.from_ssp_file(ssp) if step_size is None
                 else CosimExecution.from_ssp_file(ssp, step_size=h_ns))
    slaves: dict[str, int] = {}
    refs: dict[str, dict[str, int]] = {}
    for info in execution.slave_infos():
        name = info.name.decode()
        slaves[name] = info.index
        refs[name] = {v.name.decode(): v.reference
                      for v in execution.slave_variables(info.index)}
    missing = {u.name for u in c.units} - set(slaves)
    if missing:
        raise RuntimeError(f"libcosim did not load the components {sorted(missing)}")
    if record is None:
        record = list(dict.fromkeys(q for conn in c.connections for q in conn))
    record = list(record)
    groups: dict[int, tuple[list[int], list[int]]] = {}   # slave -> (refs, columns)
    for col, q in enumerate(record, start=1):
        un, vn = split_name(q)
        g = groups.setdefault(slaves[un], ([], []))
        g[0].append(refs[un][vn])
        g[1].append(col)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    table = np.full((n_steps, len(record) + 1), np.nan)
    status, message, done = "ok", "", 0
    wall0 = _time.perf_counter()
    for k in range(n_steps):
        if not execution.step(1):
            from libcosimpy._internal import get_last_error_message

            why = get_last_error_message().strip()
            # libcosim says "Step not complete" when an FMU's doStep returned fmi2Discard
            # (an event such as a fall); any other failure is an error
            status = "discard" if "Step not complete" in why else "error"
            message = f"libcosim step {k + 1} failed at t = {c.start_time + k * h:.6g} s: {why}"
            break
        done = k + 1
        table[k, 0] = c.start_time + done * h
        for slave, (vrs, cols) in groups.items():
            table[k, cols] = observer.last_real_values(slave, vrs)
    wall = _time.perf_counter() - wall0
    del observer, execution
    dtype = [("time", np.float64)] + [(q, np.float64) for q in record]
    data = np.empty(done, dtype=dtype)
    for j, (n, _) in enumerate(dtype):
        data[n] = table[:done, j]
    return CoSimResult(data=data, status=status, message=message, steps=done, step_size=h,
                       ordering="jacobi", wall_time=wall, engine="libcosim",
                       stop_time=float(stop), meta=meta)


#: engine name -> runner(ssp, stop_time, step_size)
ENGINES = {
    "master": lambda p, t, h: run_ssp_master(p, t, h, ordering="jacobi"),
    "master-gs": lambda p, t, h: run_ssp_master(p, t, h, ordering="gauss-seidel"),
    "libcosim": run_ssp_libcosim,
    "fmpy.ssp": run_ssp_fmpy,
}


def run_ssp(engine: str, ssp_path: str | os.PathLike, stop_time: float | None = None,
            step_size: float | None = None) -> CoSimResult:
    """Run an SSP in one of :data:`ENGINES`."""
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; one of {', '.join(ENGINES)}")
    return ENGINES[engine](ssp_path, stop_time, step_size)


def compare_results(a: CoSimResult, b: CoSimResult, names: Sequence[str] | None = None,
                    t_from: float | None = None) -> dict[str, float]:
    """Largest absolute difference per common column on the common time grid.

    Rows are matched by time (to 1e-9 s); ``t_from`` skips rows before that time;
    ``"_rows"`` is the number of rows compared.
    """
    common = [n for n in a.names if n != "time" and n in b.names]
    if names is not None:
        common = [n for n in names if n in common]
    ia, ib = common_rows(a.time, b.time, t_from)
    out = {n: float(np.max(np.abs(a[n][ia] - b[n][ib]))) for n in common}
    out["_rows"] = float(len(ia))
    return out


def common_rows(ta: np.ndarray, tb: np.ndarray, t_from: float | None
                ) -> tuple[list[int], list[int]]:
    """Row indices of the time points two results share (within 1 ns), from ``t_from``."""
    ia, ib = [], []
    j = 0
    for i, t in enumerate(ta):
        while j < len(tb) and tb[j] < t - 1e-9:
            j += 1
        if j < len(tb) and abs(tb[j] - t) <= 1e-9 and (t_from is None or t >= t_from - 1e-9):
            ia.append(i)
            ib.append(j)
    if not ia:
        raise ValueError("the two results share no time points")
    return ia, ib


def compare_engines(ssp_path: str | os.PathLike, stop_time: float | None = None,
                    step_size: float | None = None, names: Sequence[str] | None = None,
                    engines: Sequence[str] = ("master", "libcosim", "fmpy.ssp"),
                    ) -> dict[str, Any]:
    """Run the same SSP in several engines and compare them with the first.

    Returns ``{"reference": name, "results": {engine: CoSimResult}, "diff": {engine:
    {column: max |diff|}}, "max_diff": {engine: largest over the compared columns}}``.
    """
    results = {e: run_ssp(e, ssp_path, stop_time, step_size) for e in engines}
    ref_name = engines[0]
    diff = {e: compare_results(results[ref_name], r, names)
            for e, r in results.items() if e != ref_name}
    max_diff = {e: max((v for k, v in d.items() if not k.startswith("_")), default=math.nan)
                for e, d in diff.items()}
    return {"reference": ref_name, "results": results, "diff": diff, "max_diff": max_diff}
