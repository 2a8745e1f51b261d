"""Co-simulation of the RollingTorus and SteeringController FMUs: a master, SSP and engines.

Three ways to run a system of FMI 2.0 Co-Simulation FMUs:

* :class:`Master` -- a small fixed-step master over fmpy's ``FMU2Slave``.

  **Ordering.** ``ordering="gauss-seidel"`` (default) steps the units one after the
  other in the order they were given (torus then controller): each unit's inputs are
  set from the newest outputs, so the controller sees the torus state at the *end* of
  the step and its torques act without delay in the next step (zero-order hold).
  ``ordering="jacobi"`` sets every input from the outputs at the start of the step and
  then steps all units: the controller's torques lag one communication step. Jacobi is
  what OSP libcosim's ``fixed_step_algorithm`` and ``fmpy.ssp.simulate_ssp`` do, so it is
  the mode to compare engines with.

  **Initialization** (both orderings), so that no connected input starts at a wrong zero:
  instantiate, ``setupExperiment``, set the start values (parameters and initial
  conditions) *before* ``enterInitializationMode``; in initialization mode read every
  output and propagate outputs -> inputs ``len(units)`` times (enough for any chain);
  then, unit by unit in the given order, set the unit's inputs from the newest outputs,
  ``exitInitializationMode`` and read its outputs (so the controller leaves
  initialization seeing the torus outputs the torus computed when it left it); finally
  set every input once more from the outputs at the start time before the first
  ``doStep``. The first recorded row (t = start) holds these values.

  **Inputs** given as signals (``inputs={"controller.phi_ref": f}``) are sampled at each
  communication point and held over the step (zero-order hold).

  **Discard / errors.** When a ``doStep`` returns Discard (e.g. the wheel fell) or Error,
  the run stops: the result keeps every row recorded up to the last completed
  communication point, ``status`` is ``"discard"`` / ``"error"`` and ``message`` says which
  unit, at what time, with the FMU's own log messages. Every instance is terminated and
  freed in all cases.

  **Overhead.** Value references are resolved once; each unit costs one ``fmi2SetReal``,
  one ``fmi2DoStep`` and one ``fmi2GetReal`` per step on pre-allocated ctypes buffers.
  Measured with two trivial pythonfmu FMUs: 15 us per communication step for both units
  with every variable recorded (12 us recording every 100th step), against 17 us for a
  bare loop over fmpy's ``setReal``/``doStep``/``getReal``.

* :func:`write_ssp` -- the coupled system as an SSP 1.0 archive (``SystemStructure.ssd``,
  the FMUs under ``resources/``, one ``.ssv`` parameter set per component, an OSP
  ``FixedStepAlgorithm`` annotation for the step size).

* :func:`run_ssp_fmpy` (``fmpy.ssp.simulate_ssp``), :func:`run_ssp_libcosim` (OSP libcosim
  through ``libcosimpy``), :func:`run_ssp_master` (this master on the SSP's contents) and
  :func:`compare_engines`.

Known limitations of ``fmpy.ssp.simulate_ssp`` (fmpy 0.3.x, read from its source):
it ignores the SSD's ``ParameterBindings`` (the runner passes them as its
``parameter_set`` argument instead); every connector value starts at 0.0, so in the
first step the connected inputs are zero and not the connected outputs (a start
transient: the controller sees phi = speed = 0 and commands a saturated steer torque in
the first step); it is Jacobi; each row is labelled with the time at the *start* of the
step but holds the values at its *end* (the runner relabels the rows with the end
time) and the initial values are not recorded.

libcosim's ``fixed_step_algorithm`` initializes like this master (start values before
``fmi2EnterInitializationMode``, ``n`` exchange iterations in initialization mode, a
transfer after leaving it) and then steps Jacobi, so it and the Jacobi master agree to
round-off.

Known limitation of libcosim's SSP loader: a parameter set entry whose causality is
neither parameter nor input is ignored (with a warning). The torus initial conditions
are start values of *outputs*, so :func:`run_ssp_libcosim` applies those entries
itself through ``CosimExecution.real_initial_value`` (libcosim sets them before
``fmi2EnterInitializationMode``).
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
import time as _time
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = [
    "FMUNotFoundError",
    "ORDERINGS",
    "CoSimResult",
    "SSPContents",
    "Master",
    "Unit",
    "compare_engines",
    "compare_results",
    "connect_by_name",
    "find_fmu",
    "main",
    "read_ssp",
    "run_ssp_fmpy",
    "run_ssp_libcosim",
    "run_ssp_master",
    "write_csv",
    "write_ssp",
]

#: the supported step orderings of :class:`Master`
ORDERINGS = ("gauss-seidel", "jacobi")

_FMI2_OK, _FMI2_WARNING, _FMI2_DISCARD = 0, 1, 2


class FMUNotFoundError(FileNotFoundError):
    """An FMU the co-simulation needs has not been built."""


def find_fmu(fmu_dir: str | os.PathLike, name: str) -> Path:
    """Path of ``<fmu_dir>/<name>.fmu``; raises :class:`FMUNotFoundError` saying how to build it."""
    path = Path(fmu_dir) / (name if name.endswith(".fmu") else name + ".fmu")
    if not path.is_file():
        raise FMUNotFoundError(
            f"{path} not found: build the FMUs first with `python build_fmu.py` "
            f"(or `torus-fmu build`), or pass fmu_dir= the folder that holds {path.name}")
    return path


# ----------------------------------------------------------------------------- result
@dataclass
class CoSimResult:
    """What a co-simulation run produced.

    ``data`` is a numpy structured array in fmpy's layout: a ``time`` column, then one
    float column per recorded variable named ``"<unit>.<variable>"``. ``status`` is
    ``"ok"`` (reached the stop time), ``"discard"`` or ``"error"`` (stopped early; ``data``
    holds the rows up to the last completed communication point).
    """

    data: np.ndarray
    status: str = "ok"
    message: str = ""
    steps: int = 0
    step_size: float = 0.0
    ordering: str = ""
    wall_time: float = 0.0
    engine: str = "master"
    log: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the run reached its stop time."""
        return self.status == "ok"

    @property
    def names(self) -> tuple[str, ...]:
        """Column names (``time`` first)."""
        return tuple(self.data.dtype.names or ())

    @property
    def time(self) -> np.ndarray:
        """The ``time`` column (s)."""
        return self.data["time"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def write_csv(self, path: str | os.PathLike) -> Path:
        """Write ``data`` as CSV in fmpy's format (see :func:`write_csv`)."""
        return write_csv(path, self.data)


def write_csv(path: str | os.PathLike, data: np.ndarray) -> Path:
    """Write a structured array as CSV in the layout of ``fmpy.util.write_csv``.

    Header of double-quoted column names (``"time"`` first), then one row per sample
    with the shortest round-trip float literals; ``fmpy.util.read_csv`` reads it back.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = data.dtype.names
    cols = [np.asarray(data[n], dtype=float) for n in names]
    table = np.column_stack(cols) if cols else np.empty((0, 0))
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in table.tolist():
            f.write(",".join(map(repr, row)) + "\n")
    return path


# ----------------------------------------------------------------------------- master
@dataclass
class Unit:
    """One FMU instance in a co-simulation: instance ``name``, ``.fmu`` path, start values.

    ``start_values`` maps variable names to values set before initialization (parameters,
    initial conditions, constant references given as input start values).
    """

    name: str
    fmu: str | os.PathLike
    start_values: dict[str, float | int | bool] = field(default_factory=dict)


def _split(qualified: str) -> tuple[str, str]:
    unit, sep, var = qualified.partition(".")
    if not sep or not unit or not var:
        raise ValueError(f"expected '<unit>.<variable>', got {qualified!r}")
    return unit, var


def connect_by_name(src: Unit, dst: Unit) -> list[tuple[str, str]]:
    """Connections ``src.v -> dst.v`` for each output ``v`` of ``src`` that is a ``dst`` input."""
    from fmpy import read_model_description

    out = {v.name for v in read_model_description(str(src.fmu)).modelVariables
           if v.causality == "output"}
    ins = [v.name for v in read_model_description(str(dst.fmu)).modelVariables
           if v.causality == "input"]
    return [(f"{src.name}.{n}", f"{dst.name}.{n}") for n in ins if n in out]


class _Instance:
    """Per-unit runtime data of :class:`Master` (buffers, value references, FMU)."""

    def __init__(self, unit: Unit, md: Any, unzipdir: str) -> None:
        self.unit = unit
        self.name = unit.name
        self.md = md
        self.unzipdir = unzipdir
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu: Any = None
        self.component: Any = None
        self.initialized = False
        # inputs set every step: (position, source) with source (instance index, position)
        self.in_names: list[str] = []
        self.in_from_conn: list[tuple[int, int, int]] = []   # (pos, src inst, src pos)
        self.in_from_signal: list[tuple[int, Callable[[float], float]]] = []
        # variables read every step
        self.out_names: list[str] = []

    def var(self, name: str) -> Any:
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"{self.name} ({Path(str(self.unit.fmu)).name}) has no variable "
                           f"{name!r}") from None

    def out_pos(self, name: str) -> int:
        if name not in self.out_names:
            v = self.var(name)
            if v.type != "Real":
                raise TypeError(f"{self.name}.{name} is {v.type}; only Real variables "
                                f"can be connected or recorded")
            self.out_names.append(name)
        return self.out_names.index(name)

    def in_pos(self, name: str) -> int:
        v = self.var(name)
        if v.causality != "input":
            raise ValueError(f"{self.name}.{name} has causality {v.causality!r}, not input")
        if v.type != "Real":
            raise TypeError(f"{self.name}.{name} is {v.type}; only Real inputs are supported")
        if name in self.in_names:
            raise ValueError(f"{self.name}.{name} is driven twice")
        self.in_names.append(name)
        return len(self.in_names) - 1

    def freeze(self) -> None:
        n_in, n_out = len(self.in_names), len(self.out_names)
        self.in_vr = (ctypes.c_uint * n_in)(*[self.vars[n].valueReference for n in self.in_names])
        self.in_buf = (ctypes.c_double * n_in)()
        self.out_vr = (ctypes.c_uint * n_out)(
            *[self.vars[n].valueReference for n in self.out_names])
        self.out_buf = (ctypes.c_double * n_out)()
        self.out_np = np.ctypeslib.as_array(self.out_buf) if n_out else np.empty(0)
        self.n_in, self.n_out = n_in, n_out


class _StepFailed(Exception):
    def __init__(self, unit: str, status: int, t: float, detail: str) -> None:
        super().__init__(detail)
        self.unit, self.status, self.t = unit, status, t


class Master:
    """Fixed-step co-simulation master over fmpy's ``FMU2Slave`` (see the module docstring).

    Parameters
    ----------
    units:
        the FMU instances, in stepping order for Gauss-Seidel (torus before controller).
    connections:
        ``(source, target)`` pairs of ``"<unit>.<variable>"`` names, output -> input.
    step_size:
        the communication step (s).
    ordering:
        ``"gauss-seidel"`` or ``"jacobi"``.
    fmu_logging:
        instantiate with ``loggingOn``: the FMUs' log messages are collected in
        ``CoSimResult.log`` (and quoted in the message of a Discard), not printed.
    reuse_instances:
        keep each unit's instance after a run and ``fmi2Reset`` it for the next
        :meth:`simulate` instead of instantiating anew (many runs in one process, e.g.
        a sweep's worker); an instance that ended in Error is freed, never reused.

    The FMUs are extracted once (``close()`` or a ``with`` block removes the copies and
    frees kept instances); without ``reuse_instances`` every :meth:`simulate` call
    creates fresh instances.
    """

    def __init__(self, units: Sequence[Unit], connections: Iterable[tuple[str, str]],
                 step_size: float, ordering: str = "gauss-seidel",
                 fmu_logging: bool = True, reuse_instances: bool = False) -> None:
        from fmpy import extract, read_model_description

        if ordering not in ORDERINGS:
            raise ValueError(f"ordering must be one of {ORDERINGS}, got {ordering!r}")
        if not (math.isfinite(step_size) and step_size > 0.0):
            raise ValueError(f"step_size must be finite and > 0, got {step_size!r}")
        names = [u.name for u in units]
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"unit names must be unique and non-empty: {names}")
        self.units = list(units)
        self.connections = [(str(a), str(b)) for a, b in connections]
        self.step_size = float(step_size)
        self.ordering = ordering
        self.fmu_logging = bool(fmu_logging)
        self.reuse_instances = bool(reuse_instances)
        self._kept: dict[str, Any] = {}          # unit name -> terminated FMU2Slave
        self._kept_log: list[str] = []           # their logger's list (one per Master)
        self._kept_callbacks: Any = None
        self._extracted: dict[str, str] = {}
        self._md: dict[str, Any] = {}
        for u in self.units:
            path = str(Path(u.fmu))
            if not Path(path).is_file():
                raise FMUNotFoundError(
                    f"{path} not found: build the FMUs first with `python build_fmu.py` "
                    f"(or `torus-fmu build`)")
            if path not in self._extracted:
                md = read_model_description(path, validate=False)
                if md.coSimulation is None:
                    raise ValueError(f"{path} does not support co-simulation")
                if md.fmiVersion != "2.0":
                    raise ValueError(f"{path} is FMI {md.fmiVersion}; the master runs FMI 2.0")
                self._md[path] = md
                self._extracted[path] = extract(path)
        # check the connections now, so that errors show before any simulation
        index = {u.name: i for i, u in enumerate(self.units)}
        targets = set()
        for src, dst in self.connections:
            su, sv = _split(src)
            du, dv = _split(dst)
            for un in (su, du):
                if un not in index:
                    raise KeyError(f"connection {src} -> {dst}: no unit named {un!r}")
            smd = {v.name: v for v in self._md[str(Path(self.units[index[su]].fmu))].modelVariables}
            dmd = {v.name: v for v in self._md[str(Path(self.units[index[du]].fmu))].modelVariables}
            if sv not in smd or dv not in dmd:
                raise KeyError(f"connection {src} -> {dst}: unknown variable")
            if dmd[dv].causality != "input":
                raise ValueError(f"connection {src} -> {dst}: target is not an input")
            if dst in targets:
                raise ValueError(f"{dst} is the target of two connections")
            targets.add(dst)

    # -------------------------------------------------------------- housekeeping
    def close(self) -> None:
        """Free kept instances and remove the extracted FMUs."""
        for fmu in self._kept.values():
            try:
                fmu.freeInstance()
            except Exception:  # pragma: no cover - best effort
                pass
        self._kept.clear()
        for d in self._extracted.values():
            shutil.rmtree(d, ignore_errors=True)
        self._extracted.clear()

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def variables(self, unit: str, causality: str | None = None) -> list[str]:
        """Variable names of ``unit`` (optionally only those of a causality)."""
        try:
            u = next(x for x in self.units if x.name == unit)
        except StopIteration:
            raise KeyError(f"no unit named {unit!r}") from None
        md = self._md[str(Path(u.fmu))]
        return [v.name for v in md.modelVariables if causality is None or v.causality == causality]

    def default_record(self) -> list[str]:
        """Every Real output and input of every unit, as ``"<unit>.<variable>"``."""
        out = []
        for u in self.units:
            md = self._md[str(Path(u.fmu))]
            out += [f"{u.name}.{v.name}" for v in md.modelVariables
                    if v.type == "Real" and v.causality in ("output", "input")]
        return out

    # ---------------------------------------------------------------- simulation
    def simulate(self, stop_time: float, start_time: float = 0.0,
                 inputs: Mapping[str, float | Callable[[float], float]] | None = None,
                 record: Sequence[str] | None = None, record_interval: int = 1,
                 start_values: Mapping[str, Mapping[str, float | int | bool]] | None = None,
                 progress: Callable[[float], None] | None = None,
                 ) -> CoSimResult:
        """Run from ``start_time`` to ``stop_time`` (a whole number of steps).

        ``inputs`` maps ``"<unit>.<input>"`` to a constant or a function of time sampled at
        each communication point; ``record`` lists the variables to record (default:
        :meth:`default_record`), every ``record_interval`` steps; ``start_values`` adds
        or overrides per-unit start values for this run.
        """
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave

        exc_init = FMICallException  # raised by a failing set-up call (not by doStep)

        h = self.step_size
        span = float(stop_time) - float(start_time)
        n_steps = int(round(span / h))
        if n_steps < 1 or abs(n_steps * h - span) > 1e-9 * max(1.0, abs(stop_time)):
            raise ValueError(f"stop_time - start_time = {span!r} s must be a positive whole "
                             f"number of steps of {h!r} s")
        if record_interval < 1:
            raise ValueError("record_interval must be >= 1")
        record = list(self.default_record() if record is None else record)
        inputs = dict(inputs or {})
        start_values = {k: dict(v) for k, v in (start_values or {}).items()}
        unknown = set(start_values) - {u.name for u in self.units}
        if unknown:
            raise KeyError(f"start_values for unknown units {sorted(unknown)}")

        insts = [_Instance(u, self._md[str(Path(u.fmu))], self._extracted[str(Path(u.fmu))])
                 for u in self.units]
        index = {x.name: i for i, x in enumerate(insts)}
        for src, dst in self.connections:
            su, sv = _split(src)
            du, dv = _split(dst)
            si, di = index[su], index[du]
            pos = insts[di].in_pos(dv)
            insts[di].in_from_conn.append((pos, si, insts[si].out_pos(sv)))
        for name, sig in inputs.items():
            un, vn = _split(name)
            if un not in index:
                raise KeyError(f"input {name}: no unit named {un!r}")
            fn = sig if callable(sig) else (lambda t, c=float(sig): c)
            pos = insts[index[un]].in_pos(vn)
            insts[index[un]].in_from_signal.append((pos, fn))
        rec_cols: list[list[tuple[int, int]]] = [[] for _ in insts]   # per inst: (col, pos)
        for col, name in enumerate(record, start=1):
            un, vn = _split(name)
            if un not in index:
                raise KeyError(f"record {name}: no unit named {un!r}")
            rec_cols[index[un]].append((col, insts[index[un]].out_pos(vn)))
        for x in insts:
            x.freeze()
        rec_idx = [(np.array([c for c, _ in rc], dtype=int),
                    np.array([p for _, p in rc], dtype=int)) for rc in rec_cols]

        n_rows = n_steps // record_interval + 1
        table = np.full((n_rows, len(record) + 1), np.nan)
        row = 0
        if self.reuse_instances:  # kept instances log through the callbacks they got
            if self._kept_callbacks is None:
                self._kept_callbacks = _make_callbacks(self._kept_log)
            log, callbacks = self._kept_log, self._kept_callbacks
            log.clear()
        else:
            log = []
            callbacks = _make_callbacks(log)
        status, message, steps_done = "ok", "", 0
        t0 = float(start_time)
        wall0 = _time.perf_counter()

        def fill(x: _Instance, t: float) -> None:
            buf = x.in_buf
            for pos, si, sp in x.in_from_conn:
                buf[pos] = insts[si].out_buf[sp]
            for pos, fn in x.in_from_signal:
                buf[pos] = float(fn(t))
            if x.n_in:
                x.fmu.fmi2SetReal(x.component, x.in_vr, x.n_in, buf)

        def read(x: _Instance) -> None:
            if x.n_out:
                x.fmu.fmi2GetReal(x.component, x.out_vr, x.n_out, x.out_buf)

        def put_row(r: int, t: float) -> None:
            table[r, 0] = t
            for x, (cols, pos) in zip(insts, rec_idx):
                if len(cols):
                    table[r, cols] = x.out_np[pos]

        try:
            # -------- instantiate, start values before initialization
            for x in insts:
                x.fmu = self._kept.pop(x.name, None)
                if x.fmu is not None:   # reuse_instances: terminated last run, reset
                    x.fmu.reset()
                else:
                    x.fmu = FMU2Slave(guid=x.md.guid, unzipDirectory=x.unzipdir,
                                      modelIdentifier=x.md.coSimulation.modelIdentifier,
                                      instanceName=x.name)
                    x.fmu.instantiate(callbacks=callbacks, loggingOn=self.fmu_logging)
                x.component = x.fmu.component
                x.fmu.setupExperiment(startTime=t0, stopTime=float(stop_time))
                values = dict(x.unit.start_values)
                values.update(start_values.get(x.name, {}))
                _set_values(x, values)
            # -------- initialization mode: exchange outputs -> inputs
            for x in insts:
                x.fmu.enterInitializationMode()
                x.initialized = True
            for x in insts:
                read(x)
            for _ in range(len(insts)):
                for x in insts:
                    fill(x, t0)
                    read(x)
            for x in insts:          # leave initialization in order, inputs up to date
                fill(x, t0)
                x.fmu.exitInitializationMode()
                read(x)
            for x in insts:          # consistent inputs for the first step
                fill(x, t0)
            for x in insts:
                read(x)
            put_row(0, t0)
            row = 1
            # -------- stepping
            gauss_seidel = self.ordering == "gauss-seidel"
            for k in range(n_steps):
                t = t0 + k * h
                if gauss_seidel:
                    for x in insts:
                        fill(x, t)
                        _do_step(x, t, h, FMICallException, log)
                        read(x)
                else:
                    for x in insts:
                        fill(x, t)
                    for x in insts:
                        _do_step(x, t, h, FMICallException, log)
                    for x in insts:
                        read(x)
                steps_done = k + 1
                if steps_done % record_interval == 0:
                    put_row(row, t0 + steps_done * h)
                    row += 1
                if progress is not None and steps_done % 1000 == 0:
                    progress(t0 + steps_done * h)
        except exc_init as err:
            errors = "; ".join(dict.fromkeys(m for m in log if "[ERROR]" in m or "[FATAL]" in m))
            raise RuntimeError(f"co-simulation set-up failed: {err}"
                               + (f" -- {errors}" if errors else "")) from err
        except _StepFailed as err:
            status = "discard" if err.status == _FMI2_DISCARD else "error"
            if status == "error":  # FMI 2: after fmi2Error only fmi2FreeInstance is allowed
                insts[index[err.unit]].initialized = False
            message = (f"{err.unit}: doStep at t = {err.t:.6g} s returned "
                       f"{'Discard' if status == 'discard' else 'Error'}; run ended with "
                       f"{steps_done} of {n_steps} steps ({t0 + steps_done * h:.6g} s) completed"
                       + (f". {err}" if str(err) else ""))
        finally:
            for x in insts:
                if x.fmu is None:
                    continue
                try:
                    if x.initialized:
                        x.fmu.terminate()
                except Exception as err:  # terminate may fail after an error
                    log.append(f"{x.name}: terminate failed: {err}")
                    x.initialized = False
                if self.reuse_instances and x.initialized:
                    self._kept[x.name] = x.fmu
                    continue
                try:
                    x.fmu.freeInstance()
                except Exception as err:  # pragma: no cover
                    log.append(f"{x.name}: freeInstance failed: {err}")
        wall = _time.perf_counter() - wall0
        dtype = [("time", np.float64)] + [(n, np.float64) for n in record]
        data = np.empty(row, dtype=dtype)
        for j, (n, _) in enumerate(dtype):
            data[n] = table[:row, j]
        return CoSimResult(data=data, status=status, message=message, steps=steps_done,
                           step_size=h, ordering=self.ordering, wall_time=wall,
                           engine="master", log=list(log))


def _set_values(x: _Instance, values: Mapping[str, float | int | bool]) -> None:
    """Set start values by type (before initialization)."""
    for name, value in values.items():
        v = x.var(name)
        vr = [v.valueReference]
        if v.type == "Real":
            x.fmu.setReal(vr, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            x.fmu.setInteger(vr, [int(value)])
        elif v.type == "Boolean":
            x.fmu.setBoolean(vr, [bool(value)])
        elif v.type == "String":
            x.fmu.setString(vr, [str(value)])
        else:  # pragma: no cover
            raise TypeError(f"{x.name}.{name}: unsupported type {v.type}")


def _do_step(x: _Instance, t: float, h: float, exc_type: type, log: list[str]) -> None:
    n_log = len(log)
    try:
        x.fmu.fmi2DoStep(x.component, t, h, 1)
    except exc_type as err:
        status = getattr(err, "status", 3)
        # the reason may have been logged earlier (e.g. an invalid configuration at
        # initialization): the unit's last two earlier errors, then this step's messages
        mine = [m for m in log[:n_log] if m.startswith(x.name + ": [ERROR]")][-2:]
        mine += [m for m in log[n_log:] if m.startswith(x.name + ":")]
        detail = "; ".join(dict.fromkeys(mine))  # a message logged in two categories once
        raise _StepFailed(x.name, status, t, detail) from None


def _make_callbacks(log: list[str]) -> Any:
    """fmpy callback structure whose logger appends ``"<instance>: [STATUS] message"``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    labels = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]

    def logger(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        name = instance.decode("utf-8", "replace") if instance else "?"
        label = labels[status] if 0 <= status < len(labels) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        log.append(f"{name}: [{label}] {text}")

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # pragma: no cover - the proxy only formats varargs
        pass
    cb._keep = logger  # keep the Python callable alive with the structure
    return cb


# ------------------------------------------------------------------------------- SSP
_SSD_NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


def _fmt(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _ssv_text(name: str, values: Mapping[str, float | int | bool], md: Any) -> str:
    types = {v.name: v.type for v in md.modelVariables}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssv="{_SSD_NS["ssv"]}" version="1.0" '
             f'name={quoteattr(name)}>',
             "  <ssv:Parameters>"]
    for n, v in values.items():
        if n not in types:
            raise KeyError(f"parameter set {name}: the FMU has no variable {n!r}")
        t = types[n]
        tag = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer",
               "Boolean": "Boolean", "String": "String"}[t]
        val = _fmt(float(v)) if tag == "Real" else _fmt(v)
        lines.append(f"    <ssv:Parameter name={quoteattr(n)}><ssv:{tag} value={quoteattr(val)}/>"
                     "</ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def write_ssp(path: str | os.PathLike, units: Sequence[Unit],
              connections: Iterable[tuple[str, str]], step_size: float,
              stop_time: float | None = None, start_time: float = 0.0,
              system_name: str = "TorusSystem", description: str = "") -> Path:
    """Write the coupled system as an SSP 1.0 archive and return its path.

    Contents: ``SystemStructure.ssd`` (components with their connected connectors, the
    connections, a ``DefaultExperiment`` with an OSP ``FixedStepAlgorithm`` annotation for
    ``step_size``), the FMUs as ``resources/<file>.fmu`` and one parameter set per
    component with its ``start_values`` as ``resources/<unit>.ssv``.
    """
    from fmpy import read_model_description

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    connections = [(str(a), str(b)) for a, b in connections]
    mds = {u.name: read_model_description(str(u.fmu), validate=False) for u in units}
    used: dict[str, dict[str, str]] = {u.name: {} for u in units}   # unit -> var -> kind
    for src, dst in connections:
        su, sv = _split(src)
        du, dv = _split(dst)
        used[su][sv] = "output"
        used[du][dv] = "input"
    sources: dict[str, str] = {}
    for u in units:
        base = Path(u.fmu).name
        if base in sources.values() and sources.get(str(Path(u.fmu))) != base:
            base = f"{u.name}_{base}"
        sources[str(Path(u.fmu))] = base

    q = quoteattr
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription xmlns:ssc="{_SSD_NS["ssc"]}" '
             f'xmlns:ssd="{_SSD_NS["ssd"]}" xmlns:ssv="{_SSD_NS["ssv"]}" '
             f'xmlns:osp="{_SSD_NS["osp"]}" name={q(system_name)} version="1.0" '
             f'generationTool="torus_fmu.cosim">',
             f"  <ssd:System name={q(system_name)}"
             + (f" description={q(description)}" if description else "") + ">",
             "    <ssd:Elements>"]
    for u in units:
        md = mds[u.name]
        variables = {v.name: v for v in md.modelVariables}
        lines.append(f"      <ssd:Component name={q(u.name)} "
                     f"source={q('resources/' + sources[str(Path(u.fmu))])} "
                     f'type="application/x-fmu-sharedlibrary">')
        if used[u.name]:
            lines.append("        <ssd:Connectors>")
            for vn, kind in used[u.name].items():
                unit_attr = ""
                lines.append(f"          <ssd:Connector name={q(vn)} kind={q(kind)}>"
                             f"<ssc:{variables[vn].type}{unit_attr}/></ssd:Connector>")
            lines.append("        </ssd:Connectors>")
        if u.start_values:
            ssv = q(f"resources/{u.name}.ssv")
            lines += ["        <ssd:ParameterBindings>",
                      f"          <ssd:ParameterBinding source={ssv}/>",
                      "        </ssd:ParameterBindings>"]
        lines.append("      </ssd:Component>")
    lines.append("    </ssd:Elements>")
    if connections:
        lines.append("    <ssd:Connections>")
        for src, dst in connections:
            su, sv = _split(src)
            du, dv = _split(dst)
            lines.append(f"      <ssd:Connection startElement={q(su)} startConnector={q(sv)} "
                         f"endElement={q(du)} endConnector={q(dv)}/>")
        lines.append("    </ssd:Connections>")
    lines.append("  </ssd:System>")
    stop_attr = f' stopTime="{_fmt(float(stop_time))}"' if stop_time is not None else ""
    lines += [f'  <ssd:DefaultExperiment startTime="{_fmt(float(start_time))}"{stop_attr}>',
              "    <ssd:Annotations>",
              '      <ssc:Annotation type="com.opensimulationplatform">',
              "        <osp:Algorithm><osp:FixedStepAlgorithm "
              f'baseStepSize="{_fmt(float(step_size))}"/></osp:Algorithm>',
              "      </ssc:Annotation>",
              "    </ssd:Annotations>",
              "  </ssd:DefaultExperiment>",
              "</ssd:SystemStructureDescription>", ""]
    tmp = path.with_suffix(path.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", "\n".join(lines))
        for fmu_path, base in sources.items():
            z.write(fmu_path, "resources/" + base)
        for u in units:
            if u.start_values:
                z.writestr(f"resources/{u.name}.ssv",
                           _ssv_text(u.name, u.start_values, mds[u.name]))
    os.replace(tmp, path)
    return path


@dataclass
class SSPContents:
    """What :func:`read_ssp` found: components (with start values), connections, step."""

    units: list[Unit]
    connections: list[tuple[str, str]]
    step_size: float | None
    start_time: float
    stop_time: float | None
    root: Path

    def run_settings(self, step_size: float | None = None,
                     stop_time: float | None = None) -> tuple[float, float]:
        """``(step, stop time)``: the arguments where given, else the SSP's own."""
        h = step_size or self.step_size
        stop = stop_time if stop_time is not None else self.stop_time
        if h is None or stop is None:
            raise ValueError("step_size and stop_time are needed (not in the SSP)")
        return h, stop


def read_ssp(ssp_path: str | os.PathLike, extract_to: str | os.PathLike) -> SSPContents:
    """Unpack an SSP into ``extract_to`` and read it with fmpy's SSD parser (validated)."""
    from fmpy.ssp.ssd import Component, read_ssd

    root = Path(extract_to)
    with zipfile.ZipFile(ssp_path) as z:
        z.extractall(root)
    ssd = read_ssd(str(ssp_path))
    units = []
    for el in ssd.system.elements:
        if not isinstance(el, Component):
            continue
        values: dict[str, Any] = {}
        for b in el.parameterBindings:
            for ps in b.parameterValues:
                for p in ps.parameters:
                    if p.type == "Real":
                        values[p.name] = float(p.value)
                    elif p.type == "Integer":
                        values[p.name] = int(p.value)
                    elif p.type == "Boolean":
                        values[p.name] = str(p.value).lower() in ("true", "1")
                    else:
                        values[p.name] = p.value
        units.append(Unit(el.name, root / el.source, values))
    conns = [(f"{c.startElement}.{c.startConnector}", f"{c.endElement}.{c.endConnector}")
             for c in ssd.system.connections]
    step = start = stop = None
    import xml.etree.ElementTree as ET

    tree = ET.parse(root / "SystemStructure.ssd")
    de = tree.getroot().find("ssd:DefaultExperiment", _SSD_NS)
    if de is not None:
        start = float(de.get("startTime", 0.0))
        stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
        fs = de.find(".//osp:FixedStepAlgorithm", _SSD_NS)
        if fs is not None:
            step = float(fs.get("baseStepSize"))
    return SSPContents(units, conns, step, start or 0.0, stop, root)


def run_ssp_master(ssp_path: str | os.PathLike, stop_time: float | None = None,
                   step_size: float | None = None, ordering: str = "jacobi",
                   record: Sequence[str] | None = None) -> CoSimResult:
    """Run an SSP with :class:`Master` (its components, connections, parameter sets, step)."""
    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp)
        h, stop = c.run_settings(step_size, stop_time)
        with Master(c.units, c.connections, h, ordering=ordering) as m:
            res = m.simulate(stop, start_time=c.start_time, record=record)
    res.engine = f"master ({ordering})"
    return res


def run_ssp_fmpy(ssp_path: str | os.PathLike, stop_time: float | None = None,
                 step_size: float | None = None) -> CoSimResult:
    """Run an SSP with ``fmpy.ssp.simulate_ssp`` and return its rows as a :class:`CoSimResult`.

    The SSD's parameter sets are passed as ``parameter_set`` (simulate_ssp does not apply
    the bindings itself). Rows are relabelled with the time at the end of their step
    (simulate_ssp labels them with the start time); the columns are the SSD connectors
    (``"<unit>.<connector>"``). See the module docstring for the start transient.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp)
    h, stop = c.run_settings(step_size, stop_time)
    ps = ParameterSet(name="bindings")
    for u in c.units:
        for n, v in u.start_values.items():
            typ = "Real" if isinstance(v, float) else "Integer"
            ps.parameters.append(Parameter(name=f"{u.name}.{n}", type=typ, value=v))
    wall0 = _time.perf_counter()
    # simulate_ssp loops `while time < stop_time` accumulating time += step; stop half
    # a step early so that float round-off does not add a step
    raw = simulate_ssp(str(ssp_path), start_time=c.start_time, stop_time=stop - 0.5 * h,
                       step_size=h, parameter_set=ps)
    wall = _time.perf_counter() - wall0
    data = raw.copy()
    n = len(data)
    data["time"] = c.start_time + h * np.arange(1, n + 1)
    return CoSimResult(data=data, steps=n, step_size=h, ordering="jacobi", wall_time=wall,
                       engine="fmpy.ssp")


def run_ssp_libcosim(ssp_path: str | os.PathLike, stop_time: float | None = None,
                     step_size: float | None = None, record: Sequence[str] | None = None,
                     log_level: str = "ERROR") -> CoSimResult:
    """Run an SSP with OSP libcosim (``libcosimpy``), recording after every step.

    ``CosimExecution.from_ssp_file`` loads the archive (components, connections, the
    parameter sets of parameters and inputs); the parameter-set entries of other
    causalities (the torus initial conditions) are applied with ``real_initial_value``.
    A last-value observer is read after each ``step()``; ``record`` defaults to every
    connector of the SSD. The row at the start time is not available (libcosim
    initializes inside the first step), so rows start at ``start + step``.
    ``log_level`` sets libcosim's console log level (``TRACE`` .. ``FATAL``; its default
    prints every FMI call at debug level).
    """
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel[log_level.upper()])

    with tempfile.TemporaryDirectory(prefix="torus_ssp_") as tmp:
        c = read_ssp(ssp_path, tmp)
    h, stop = c.run_settings(step_size, stop_time)
    n_steps = int(round((stop - c.start_time) / h))
    h_ns = int(round(h * 1e9))
    if abs(h_ns * 1e-9 - h) > 1e-15 * max(1.0, h):
        raise ValueError(f"step {h!r} s is not a whole number of nanoseconds")
    execution = CosimExecution.from_ssp_file(str(Path(ssp_path).resolve()), step_size=h_ns)
    slaves: dict[str, int] = {}
    refs: dict[str, dict[str, tuple[int, int, int]]] = {}
    for info in execution.slave_infos():
        name = info.name.decode()
        slaves[name] = info.index
        refs[name] = {v.name.decode(): (v.reference, v.type, v.causality)
                      for v in execution.slave_variables(info.index)}
    missing = {u.name for u in c.units} - set(slaves)
    if missing:
        raise RuntimeError(f"libcosim did not load the components {sorted(missing)}")
    real_t = CosimVariableType.REAL.value
    settable = (CosimVariableCausality.PARAMETER.value, CosimVariableCausality.INPUT.value)
    for u in c.units:
        for n, v in u.start_values.items():
            ref, typ, caus = refs[u.name][n]
            if typ == real_t and caus not in settable:
                if not execution.real_initial_value(slaves[u.name], ref, float(v)):
                    raise RuntimeError(f"libcosim refused the initial value {u.name}.{n}")
    if record is None:
        record = []
        for a, b in c.connections:
            for q in (a, b):
                if q not in record:
                    record.append(q)
    record = list(record)
    groups: dict[int, tuple[list[int], list[int]]] = {}   # slave -> (refs, columns)
    for col, q in enumerate(record, start=1):
        un, vn = _split(q)
        g = groups.setdefault(slaves[un], ([], []))
        g[0].append(refs[un][vn][0])
        g[1].append(col)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    table = np.full((n_steps, len(record) + 1), np.nan)
    status, message, done = "ok", "", 0
    wall0 = _time.perf_counter()
    for k in range(n_steps):
        if not execution.step(1):
            from libcosimpy._internal import get_last_error_message

            status = "error"
            message = (f"libcosim step {k + 1} failed at t = {c.start_time + k * h:.6g} s: "
                       f"{get_last_error_message().strip()}")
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
                       ordering="jacobi", wall_time=wall, engine="libcosim")


def compare_results(a: CoSimResult, b: CoSimResult, names: Sequence[str] | None = None,
                    t_from: float | None = None) -> dict[str, float]:
    """Largest absolute difference per common column on the common time grid.

    Rows are matched by time (to 1e-9 s); ``t_from`` skips rows before that time.
    """
    common = [n for n in a.names if n != "time" and n in b.names]
    if names is not None:
        common = [n for n in names if n in common]
    ta, tb = a.time, b.time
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
    out = {n: float(np.max(np.abs(a[n][ia] - b[n][ib]))) for n in common}
    out["_rows"] = float(len(ia))
    return out


def compare_engines(ssp_path: str | os.PathLike, stop_time: float | None = None,
                    step_size: float | None = None, names: Sequence[str] | None = None,
                    engines: Sequence[str] = ("master", "libcosim", "fmpy.ssp"),
                    ) -> dict[str, Any]:
    """Run the same SSP in several engines and compare them with the Jacobi master.

    Returns ``{"results": {engine: CoSimResult}, "diff": {engine: {column: max |diff|}},
    "max_diff": {engine: largest over the compared columns}}``; the reference is
    ``master`` (Jacobi ordering, like libcosim and fmpy.ssp).
    """
    results: dict[str, CoSimResult] = {}
    for e in engines:
        if e == "master":
            results[e] = run_ssp_master(ssp_path, stop_time, step_size, ordering="jacobi")
        elif e == "master-gs":
            results[e] = run_ssp_master(ssp_path, stop_time, step_size, ordering="gauss-seidel")
        elif e == "libcosim":
            results[e] = run_ssp_libcosim(ssp_path, stop_time, step_size)
        elif e == "fmpy.ssp":
            results[e] = run_ssp_fmpy(ssp_path, stop_time, step_size)
        else:
            raise ValueError(f"unknown engine {e!r}")
    ref_name = engines[0]
    ref = results[ref_name]
    diff: dict[str, dict[str, float]] = {}
    for e, r in results.items():
        if e == ref_name:
            continue
        diff[e] = compare_results(ref, r, names)
    max_diff = {e: max((v for k, v in d.items() if not k.startswith("_")), default=math.nan)
                for e, d in diff.items()}
    return {"reference": ref_name, "results": results, "diff": diff, "max_diff": max_diff}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m torus_fmu.cosim SSP [--stop-time S] [--step S] [--engines a,b,c]``:
    run an SSP in several engines and print their largest differences to the first."""
    import argparse

    p = argparse.ArgumentParser(description="Run an SSP in several co-simulation engines "
                                "and compare them")
    p.add_argument("ssp")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step", type=float, default=None, help="communication step (s)")
    p.add_argument("--engines", default="master,libcosim,fmpy.ssp",
                   help="comma-separated: master (Jacobi), master-gs, libcosim, fmpy.ssp")
    a = p.parse_args(argv)
    out = compare_engines(a.ssp, a.stop_time, a.step, engines=a.engines.split(","))
    for name, res in out["results"].items():
        print(f"{name}: {res.status} {res.steps} steps in {res.wall_time:.2f} s"
              + (f" ({res.message})" if res.message else ""))
    for name, d in out["diff"].items():
        worst = max((k for k in d if not k.startswith("_")), key=lambda k: d[k], default=None)
        print(f"{name} vs {out['reference']}: max |diff| {out['max_diff'][name]:.3e}"
              + (f" ({worst})" if worst else "") + f" over {int(d['_rows'])} rows")
    return 0


if __name__ == "__main__":
    from torus_fmu.process import exit_process

    exit_process(main())  # not sys.exit: see torus_fmu.process
