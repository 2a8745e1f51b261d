"""A small fixed-step co-simulation master over fmpy's ``FMU2Slave`` and ``FMU3Slave``.

:class:`Master` runs a system of FMI 2.0 and 3.0 Co-Simulation FMUs (:class:`Unit`,
either version or both in one system) coupled output -> input. :meth:`Master.simulate`
is four phases:

1. **instantiate** every unit, ``setupExperiment`` (FMI 3.0: the start and stop time go
   to ``enterInitializationMode``), set the start values (parameters, initial-state
   parameters, input start values) *before* ``enterInitializationMode``;
2. **initialize** so that no connected input starts at a wrong zero: in initialization
   mode read every output and propagate outputs -> inputs ``len(units)`` times (enough
   for any chain); then, unit by unit in the given order, set the unit's inputs from the
   newest outputs, ``exitInitializationMode`` and read its outputs (the controller leaves
   initialization seeing the outputs the torus computed when it left it); finally set
   every input once more from the outputs at the start time. The first recorded row
   (t = start) holds these values;
3. **step**: ``ordering="gauss-seidel"`` (default) steps the units one after the other
   in the given order, each unit's inputs set from the newest outputs (the controller
   sees the torus state at the *end* of the step, its torques act without delay in the
   next step: zero-order hold); ``ordering="jacobi"`` sets every input from the outputs
   at the start of the step, then steps all units: the torques lag one communication
   step. Jacobi is what OSP libcosim's ``fixed_step_algorithm`` and
   ``fmpy.ssp.simulation.simulate_ssp`` do, so it is the mode to compare engines with;
4. **record** every ``record_interval`` steps into a pre-allocated table (:class:`_Recorder`).

Inputs given as signals (``inputs={"controller.phi_ref": f}``) are sampled at each
communication point and held over the step (zero-order hold).

**Connections by name.** ``connections="by_name"`` (or :func:`connect_by_name`) wires
every input whose name matches an output of another unit, in every direction. An input
neither connected, nor given a start value, nor driven by a signal keeps the FMU's
default: :meth:`Master.simulate` warns (:class:`UnconnectedInputWarning`) or, with
``strict=True``, refuses to run.

**Discard / errors.** When a ``doStep`` returns Discard (e.g. the wheel fell) or Error,
the run stops: the result keeps every row recorded up to the last completed
communication point, ``status`` is ``"discard"`` / ``"error"`` and ``message`` says which
unit, at what time, with the FMU's own log messages. Every instance is terminated and
freed in all cases.

**Messages.** The FMUs are instantiated with logging on and their messages go to a
:class:`torus_fmu.cosim.messages.MessageLog` (``CoSimResult.messages``; pass
``messages=MessageLog(echo=print)`` to see warnings and terminal events as they come).
``CoSimResult.end`` says how the run ended in words (completed / ended early by an
event, with its cause and time / failed), and :meth:`CoSimResult.write` writes the
trajectory with its sidecar (:mod:`torus_fmu.cosim.results`: units, each unit's parameters and
start values, how the run ended).

**Hot path.** Value references and the source buffer of every connected input are
resolved once per run; each unit costs one ``fmi2SetReal``, one ``fmi2DoStep`` and one
``fmi2GetReal`` per step on pre-allocated ctypes buffers, called on the shared library's
functions directly (fmpy's wrappers check and log every call in Python).
The master keeps this thin instance wrapper of its own rather than a general FMI driver:
the step loop must not pay for per-call checks, names or dict look-ups.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import time as _time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from . import results
from .messages import MessageLog, RunEnd, run_end

__all__ = ["CoSimResult", "ClosedOnExit", "FMUNotFoundError", "Master", "ORDERINGS", "Unit",
           "UnconnectedInputWarning", "UnknownVariableError", "connect_by_name",
           "describe_inputs", "find_fmu", "run_metadata", "run_steps", "split_name"]

#: the supported step orderings of :class:`Master`
ORDERINGS = ("gauss-seidel", "jacobi")
#: the variable types the master connects and records: FMI 2.0's Real, FMI 3.0's Float64
REAL_TYPES = ("Real", "Float64")

_OK, _WARNING, _DISCARD, _ERROR = 0, 1, 2, 3
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FMUNotFoundError(FileNotFoundError):
    """An FMU the co-simulation needs has not been built."""


class UnknownVariableError(KeyError, ValueError):
    """A name that is no variable of the unit's FMU (a ``KeyError`` and a ``ValueError``;
    its text is the plain message)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class UnconnectedInputWarning(UserWarning):
    """An input of a unit is neither connected, nor given a value, nor driven by a signal."""


def find_fmu(fmu_dir: str | os.PathLike, name: str) -> Path:
    """Path of ``<fmu_dir>/<name>.fmu``; raises :class:`FMUNotFoundError` saying how to build it."""
    path = Path(fmu_dir) / (name if name.endswith(".fmu") else name + ".fmu")
    if not path.is_file():
        raise FMUNotFoundError(
            f"{path} not found: build the FMUs first with `python build_fmu.py` "
            f"(or `torus-fmu build`), or pass fmu_dir= the folder that holds {path.name}")
    return path


def split_name(qualified: str) -> tuple[str, str]:
    """``"<unit>.<variable>"`` -> ``(unit, variable)``."""
    unit, sep, var = qualified.partition(".")
    if not sep or not unit or not var:
        raise ValueError(f"expected '<unit>.<variable>', got {qualified!r}")
    return unit, var


# ----------------------------------------------------------------------------- result
@dataclass
class CoSimResult:
    """What a co-simulation run produced.

    ``data`` is a numpy structured array in fmpy's layout: a ``time`` column, then one
    float column per recorded variable named ``"<unit>.<variable>"``. ``status`` is
    ``"ok"`` (reached the stop time), ``"discard"`` or ``"error"`` (stopped early; ``data``
    holds the rows up to the last completed communication point). ``messages``: the
    FMUs' log messages (:class:`~torus_fmu.cosim.messages.MessageLog`); ``stop_time`` and
    ``meta`` (:func:`run_metadata`: column units, each unit's parameters and start values):
    what was run, for :attr:`end` and :meth:`write`.
    """

    data: np.ndarray
    status: str = "ok"
    message: str = ""
    steps: int = 0
    step_size: float = 0.0
    ordering: str = ""
    wall_time: float = 0.0
    engine: str = "master"
    messages: MessageLog = field(default_factory=MessageLog)
    stop_time: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def log(self) -> list[str]:
        """The FMUs' messages as ``"<instance>: [STATUS] text"`` lines."""
        return [str(m) for m in self.messages.messages]

    @property
    def end(self) -> RunEnd:
        """How the run ended, in words (:func:`torus_fmu.cosim.messages.run_end`): from the FMUs'
        messages, the last recorded time and the stop time (the last row's time when
        unknown); a stop the master saw without a message counts too."""
        t_last = float(self.time[-1]) if len(self.data) else 0.0
        stop = t_last if self.stop_time is None else float(self.stop_time)
        end = run_end(self.messages, t_last, stop)
        if self.status != "ok" and not (self.messages.errors() or self.messages.events()):
            # no FMU said why: the master's own account (which unit, which step, status)
            end = RunEnd(results.status_of(self.status), t_last, stop, self.message)
        return end

    def warnings(self) -> list[str]:
        """The FMUs' warnings (e.g. the validity monitor's), each text once."""
        return [str(m) for m in self.messages.important() if m.status == _WARNING]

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
        """Write ``data`` alone in fmpy's CSV layout (``fmpy.util.read_csv`` reads it);
        :meth:`write` adds the sidecar."""
        return results.write_csv(path, self.data)

    def write(self, path: str | os.PathLike, model: str = "",
              inputs: Mapping[str, Any] | None = None) -> Path:
        """Write ``data`` as ``path`` (a CSV in fmpy's layout) with its sidecar
        ``NAME.meta.json`` (:func:`torus_fmu.cosim.results.write_result`): the unit of every
        column, each unit's parameters, start values and inputs (:attr:`meta`; ``inputs``
        given here describe them instead), and how the run ended (:attr:`end`)."""
        meta, end = self.meta, self.end
        return results.write_result(
            path, self.data, model=model or "+".join(meta.get("parameters", {})) or "system",
            units=meta.get("units"), parameters=meta.get("parameters"),
            start_values=meta.get("start_values"),
            inputs=meta.get("inputs") if inputs is None else inputs,
            status=end.status, message=end.cause, end_time=end.end_time,
            engine=self.engine)


def run_metadata(units: Sequence[Unit], mds: Mapping[str, Any] | None = None,
                 inputs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What a result's sidecar says about a system: ``{"units": column -> unit string,
    "parameters": unit -> its parameters (start values applied), "start_values": unit ->
    the start values given, "inputs": input -> constant, or a word for a signal}``; ``mds``
    maps an FMU path to its model description (read from the file when absent)."""
    from fmpy import read_model_description

    unit_of: dict[str, str] = {}
    params: dict[str, Any] = {}
    for u in units:
        md = (mds or {}).get(str(Path(u.fmu))) or read_model_description(str(u.fmu),
                                                                            validate=False)
        unit_of.update(results.fmu_units(md, prefix=u.name + "."))
        params[u.name] = results.fmu_parameters(md, u.start_values)
    return {"units": unit_of, "parameters": params,
            "start_values": {u.name: dict(u.start_values) for u in units},
            "inputs": describe_inputs(inputs or {})}


def describe_inputs(inputs: Mapping[str, Any], signal: str = "signal (a function of time)"
                    ) -> dict[str, Any]:
    """Inputs as a sidecar records them: a constant as it is, a signal as the word ``signal``."""
    return {k: (v if isinstance(v, (int, float)) else signal) for k, v in inputs.items()}


# ----------------------------------------------------------------------------- units
@dataclass
class Unit:
    """One FMU instance in a co-simulation: instance ``name``, ``.fmu`` path, start values.

    ``start_values`` maps variable names to values set before initialization (parameters,
    initial-state parameters, constant references given as input start values).
    """

    name: str
    fmu: str | os.PathLike
    start_values: dict[str, float | int | bool] = field(default_factory=dict)


def _variables(fmu: str | os.PathLike, causality: str) -> list[str]:
    from fmpy import read_model_description

    return [v.name for v in read_model_description(str(fmu), validate=False).modelVariables
            if v.causality == causality]


def connect_by_name(*units: Unit) -> list[tuple[str, str]]:
    """Connections ``a.v -> b.v`` for every input ``v`` of a unit ``b`` that is an output
    of another unit ``a``, in every direction between the given units.

    An input whose name is an output of two other units is ambiguous: ``ValueError``.
    """
    outputs = {u.name: set(_variables(u.fmu, "output")) for u in units}
    conns = []
    for dst in units:
        for v in _variables(dst.fmu, "input"):
            srcs = [u.name for u in units if u.name != dst.name and v in outputs[u.name]]
            if len(srcs) > 1:
                raise ValueError(f"{dst.name}.{v}: the outputs {', '.join(srcs)} all match by "
                                 "name; connect it explicitly")
            if srcs:
                conns.append((f"{srcs[0]}.{v}", f"{dst.name}.{v}"))
    return conns


def _check_start_names(unit: str, fmu: str | os.PathLike, names: Iterable[str],
                       variables: Mapping[str, Any]) -> None:
    """:class:`UnknownVariableError` naming start values that are no variable of the unit's
    FMU (with the closest names), before anything runs."""
    import difflib

    unknown = [n for n in names if n not in variables]
    if not unknown:
        return
    hints = []
    for n in unknown:
        close = difflib.get_close_matches(n, list(variables), n=3, cutoff=0.6)
        hints.append(f"{n!r}" + (f" (did you mean {' or '.join(close)}?)" if close else ""))
    raise UnknownVariableError(f"start value(s) {', '.join(hints)} of unit {unit!r}: no such "
                               f"variable in {Path(str(fmu)).name}")


def check_system(units: Sequence[Unit], step_size: float, ordering: str) -> None:
    """The checks every master makes of its system before it loads an FMU (the Python
    :class:`Master` and the C loop's :class:`~torus_fmu.cosim.native_loop.LoopMaster`):
    a known ordering, a finite positive step, unique non-empty unit names. Raises
    ValueError."""
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering must be one of {ORDERINGS}, got {ordering!r}")
    if not (math.isfinite(step_size) and step_size > 0.0):
        raise ValueError(f"step_size must be finite and > 0, got {step_size!r}")
    names = [u.name for u in units]
    if len(set(names)) != len(names) or not names:
        raise ValueError(f"unit names must be unique and non-empty: {names}")


class _StepFailed(Exception):
    def __init__(self, unit: str, status: int, t: float, detail: str) -> None:
        super().__init__(detail)
        self.unit, self.status, self.t, self.steps = unit, status, t, 0


class _Instance:
    """One unit's FMU instance during a run: value references, buffers, raw FMI calls."""

    def __init__(self, unit: Unit, md: Any, unzipdir: str) -> None:
        self.unit, self.name, self.md, self.unzipdir = unit, unit.name, md, unzipdir
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu: Any = None
        self.initialized = False
        self.in_names: list[str] = []
        self.out_names: list[str] = []
        self.links: list[tuple[int, Any, int]] = []   # (input pos, source out_buf, pos)
        self.signals: list[tuple[int, Callable[[float], float]]] = []

    def var(self, name: str) -> Any:
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"{self.name} ({Path(str(self.unit.fmu)).name}) has no variable "
                           f"{name!r}") from None

    def out_pos(self, name: str) -> int:
        """Column of ``name`` in the buffer read after every step (added on first use)."""
        if name not in self.out_names:
            v = self.var(name)
            if v.type not in REAL_TYPES:
                raise TypeError(f"{self.name}.{name} is {v.type}; only Real variables "
                                "can be connected or recorded")
            self.out_names.append(name)
        return self.out_names.index(name)

    def in_pos(self, name: str) -> int:
        """Column of input ``name`` in the buffer set before every step."""
        v = self.var(name)
        if v.causality != "input":
            raise ValueError(f"{self.name}.{name} has causality {v.causality!r}, not input")
        if v.type not in REAL_TYPES:
            raise TypeError(f"{self.name}.{name} is {v.type}; only Real inputs are supported")
        if name in self.in_names:
            raise ValueError(f"{self.name}.{name} is driven twice")
        self.in_names.append(name)
        return len(self.in_names) - 1

    def allocate(self) -> None:
        """The ctypes value-reference arrays and buffers of the step loop."""
        def vrs(names: list[str]) -> Any:
            return (ctypes.c_uint * len(names))(*[self.vars[n].valueReference for n in names])

        self.n_in, self.n_out = len(self.in_names), len(self.out_names)
        self.in_vr, self.in_buf = vrs(self.in_names), (ctypes.c_double * self.n_in)()
        self.out_vr, self.out_buf = vrs(self.out_names), (ctypes.c_double * self.n_out)()
        self.out_np = np.ctypeslib.as_array(self.out_buf) if self.n_out else np.empty(0)

    # -------------------------------------------------------------- FMI calls
    def instantiate(self, callbacks: Any, logging_on: bool, t0: float, t1: float,
                    values: Mapping[str, float | int | bool], kept: Any = None,
                    log: MessageLog | None = None) -> None:
        """Instantiate (or ``fmi2Reset``/``fmi3Reset`` the ``kept`` instance of an earlier
        run), set up. FMI 2.0 logs through ``callbacks``, FMI 3.0 into ``log``."""
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.t0, self.t1 = t0, t1
        self.fmu = kept
        if kept is not None:
            kept.reset()
        elif self.fmi3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier,
                                 instanceName=self.name)
            self.fmu.instantiate(loggingOn=logging_on, logMessage=(
                (log or MessageLog()).fmi3_logger(self.name)))
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier,
                                 instanceName=self.name)
            self.fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
        if not self.fmi3:  # (FMI 3.0: start and stop time at initialization)
            self.fmu.setupExperiment(startTime=t0, stopTime=t1)
        f = self.fmu
        setters = ({"Float64": (f.setFloat64, float), "Int32": (f.setInt32, int),
                    "Int64": (f.setInt64, int), "Enumeration": (f.setInt64, int),
                    "Boolean": (f.setBoolean, bool), "String": (f.setString, str)}
                   if self.fmi3 else
                   {"Real": (f.setReal, float), "Integer": (f.setInteger, int),
                    "Enumeration": (f.setInteger, int), "Boolean": (f.setBoolean, bool),
                    "String": (f.setString, str)})
        for name, value in values.items():
            v = self.var(name)
            setter = setters.get(v.type)
            if setter is None:  # pragma: no cover
                raise TypeError(f"{self.name}.{name}: unsupported type {v.type}")
            setter[0]([v.valueReference], [setter[1](value)])
        # the library's own functions (fmpy has set their argtypes): the step loop checks
        # the returned status itself
        dll, self.c = self.fmu.dll, self.fmu.component
        if not self.fmi3:
            self.set_real, self.get_real = dll.fmi2SetReal, dll.fmi2GetReal
            self.do_step = dll.fmi2DoStep
            return
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        set64, get64, step = dll.fmi3SetFloat64, dll.fmi3GetFloat64, dll.fmi3DoStep
        flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
        last = fmi3Float64()
        refs = [ctypes.byref(x) for x in (*flags, last)]

        def set_real(c: Any, vr: Any, n: int, buf: Any) -> int:
            return set64(c, vr, n, buf, n)

        def get_real(c: Any, vr: Any, n: int, buf: Any) -> int:
            return get64(c, vr, n, buf, n)

        def do_step(c: Any, t: float, h: float, no_set: int) -> int:
            # (early return not allowed: a terminal event inside the step is fmi3Discard,
            # as FMI 2.0's)
            return step(c, t, h, no_set, *refs)

        self.set_real, self.get_real, self.do_step = set_real, get_real, do_step

    def enter_initialization(self) -> None:
        """``fmi2EnterInitializationMode``, or FMI 3.0's with the start and stop time."""
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=self.t0, stopTime=self.t1)
        else:
            self.fmu.enterInitializationMode()

    def fill(self, t: float) -> None:
        """Inputs from the connected outputs' buffers and the signals at ``t``; fmi2SetReal."""
        buf = self.in_buf
        for pos, src, sp in self.links:
            buf[pos] = src[sp]
        for pos, fn in self.signals:
            buf[pos] = float(fn(t))
        if self.n_in:
            self.set_real(self.c, self.in_vr, self.n_in, buf)

    def read(self) -> None:
        if self.n_out:
            self.get_real(self.c, self.out_vr, self.n_out, self.out_buf)

    def free(self, log: MessageLog, keep: dict[str, Any] | None = None) -> None:
        """Terminate; then free the instance, or put it in ``keep`` for a later run."""
        if self.fmu is None:
            return
        try:
            if self.initialized:
                self.fmu.terminate()
        except Exception as err:  # terminate may fail after an error
            log.add(self.name, _OK, "master", f"terminate failed: {err}")
            self.initialized = False
        if keep is not None and self.initialized:  # never an instance that ended in Error
            keep[self.name] = self.fmu
            self.fmu = None
            return
        try:
            self.fmu.freeInstance()
        except Exception as err:  # pragma: no cover
            log.add(self.name, _OK, "master", f"freeInstance failed: {err}")
        self.fmu = None


class _Recorder:
    """Pre-allocated table of the recorded columns: a row per recorded communication point."""

    def __init__(self, names: Sequence[str], insts: Sequence[_Instance],
                 index: Mapping[str, int], n_rows: int) -> None:
        self.names = list(names)
        cols: list[list[tuple[int, int]]] = [[] for _ in insts]
        for col, q in enumerate(self.names, start=1):
            un, vn = split_name(q)
            if un not in index:
                raise KeyError(f"record {q}: no unit named {un!r}")
            cols[index[un]].append((col, insts[index[un]].out_pos(vn)))
        self.insts = insts
        self.cols = [(np.array([c for c, _ in cs], dtype=int),
                      np.array([p for _, p in cs], dtype=int)) for cs in cols]
        self.table = np.full((n_rows, len(self.names) + 1), np.nan)
        self.rows = 0

    def add(self, t: float) -> None:
        row = self.table[self.rows]
        row[0] = t
        for x, (cols, pos) in zip(self.insts, self.cols):
            if len(cols):
                row[cols] = x.out_np[pos]
        self.rows += 1

    def data(self) -> np.ndarray:
        dtype = [("time", np.float64)] + [(n, np.float64) for n in self.names]
        out = np.empty(self.rows, dtype=dtype)
        for j, (n, _) in enumerate(dtype):
            out[n] = self.table[: self.rows, j]
        return out


def run_steps(step_size: float, start_time: float, stop_time: float,
              record_interval: int = 1) -> int:
    """The number of communication steps of a run from ``start_time`` to ``stop_time``
    (``ValueError`` unless it is a positive whole number of ``step_size``, and unless
    ``record_interval`` >= 1): the grid check of :meth:`Master.simulate` and of the C loop
    (:class:`torus_fmu.cosim.native_loop.LoopMaster`)."""
    span = float(stop_time) - float(start_time)
    n_steps = int(round(span / step_size))
    if n_steps < 1 or abs(n_steps * step_size - span) > 1e-9 * max(1.0, abs(stop_time)):
        raise ValueError(f"stop_time - start_time = {span!r} s must be a positive whole "
                         f"number of steps of {step_size!r} s")
    if record_interval < 1:
        raise ValueError("record_interval must be >= 1")
    return n_steps


class ClosedOnExit:
    """``with`` closes it, and so does the garbage collector (best effort): the masters'
    (this module's and :class:`torus_fmu.cosim.native_loop.LoopMaster`) instances and
    extracted FMUs are freed by their ``close``."""

    def close(self) -> None:  # pragma: no cover - every subclass has its own
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


class Master(ClosedOnExit):
    """Fixed-step co-simulation master over fmpy's ``FMU2Slave`` and ``FMU3Slave`` (see the
    module docstring; an FMI 3.0 unit steps without early return, so a terminal event
    inside a step is fmi3Discard, as FMI 2.0's).

    Parameters
    ----------
    units:
        the FMU instances, in stepping order for Gauss-Seidel (torus before controller).
    connections:
        ``(source, target)`` pairs of ``"<unit>.<variable>"`` names, output -> input, or
        the string ``"by_name"`` for :func:`connect_by_name` over all units.
    step_size:
        the communication step (s).
    ordering:
        ``"gauss-seidel"`` or ``"jacobi"``.
    fmu_logging:
        instantiate with ``loggingOn``; the FMUs' log messages are collected in
        ``CoSimResult.messages`` (and quoted in the message of a Discard).
    messages:
        the :class:`~torus_fmu.cosim.messages.MessageLog` each run logs into (cleared at the
        start of a run), e.g. ``MessageLog(echo=print)`` to print the FMUs' warnings,
        errors and terminal events as they come; default: a silent one per run.
    strict:
        refuse (``ValueError``) to simulate with an input left unconnected, instead of
        warning.
    reuse_instances:
        keep each unit's instance after a run and ``fmi2Reset`` it for the next
        :meth:`simulate` instead of instantiating anew (many runs in one process, e.g. a
        sweep's worker); an instance that ended in Error is freed, never reused.

    Notes
    -----
    The FMUs are extracted once (``close()`` or a ``with`` block removes the copies and
    frees kept instances); without ``reuse_instances`` every :meth:`simulate` call
    creates fresh instances.
    """

    def __init__(self, units: Sequence[Unit], connections: Iterable[tuple[str, str]] | str,
                 step_size: float, ordering: str = "gauss-seidel",
                 fmu_logging: bool = True, strict: bool = False,
                 reuse_instances: bool = False, messages: MessageLog | None = None) -> None:
        from fmpy import extract, read_model_description

        check_system(units, step_size, ordering)
        self.units = list(units)
        names = [u.name for u in self.units]
        self.step_size = float(step_size)
        self.ordering = ordering
        self.fmu_logging = bool(fmu_logging)
        self.strict = bool(strict)
        self.reuse_instances = bool(reuse_instances)
        self._kept: dict[str, Any] = {}      # unit name -> instance terminated by a run
        self._messages = messages            # the log every run fills (None: a new one)
        self._kept_log: MessageLog | None = None  # the log the kept instances' logger fills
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
                if md.fmiVersion != "2.0" and not md.fmiVersion.startswith("3."):
                    raise ValueError(f"{path} is FMI {md.fmiVersion}: the master runs FMI "
                                     "2.0 and 3.0 Co-Simulation FMUs")
                self._md[path] = md
                self._extracted[path] = extract(path)
        for u in self.units:
            _check_start_names(u.name, u.fmu, u.start_values, self._vars(u.name))
        if isinstance(connections, str):
            if connections != "by_name":
                raise ValueError(f"connections must be pairs or 'by_name', got {connections!r}")
            connections = connect_by_name(*self.units)
        self.connections = [(str(a), str(b)) for a, b in connections]
        # check the connections now, so that errors show before any simulation
        targets = set()
        for src, dst in self.connections:
            (su, sv), (du, dv) = split_name(src), split_name(dst)
            for un in (su, du):
                if un not in names:
                    raise KeyError(f"connection {src} -> {dst}: no unit named {un!r}")
            if sv not in self._vars(su) or dv not in self._vars(du):
                raise KeyError(f"connection {src} -> {dst}: unknown variable")
            if self._vars(du)[dv].causality != "input":
                raise ValueError(f"connection {src} -> {dst}: target is not an input")
            if dst in targets:
                raise ValueError(f"{dst} is the target of two connections")
            targets.add(dst)

    def _vars(self, unit: str) -> dict[str, Any]:
        u = next(x for x in self.units if x.name == unit)
        return {v.name: v for v in self._md[str(Path(u.fmu))].modelVariables}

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

    def default_record(self) -> list[str]:
        """Every Real output and input of every unit, as ``"<unit>.<variable>"``."""
        return [f"{u.name}.{v.name}" for u in self.units for v in self._vars(u.name).values()
                if v.type in REAL_TYPES and v.causality in ("output", "input")]

    def unconnected_inputs(self, inputs: Iterable[str] = (),
                           start_values: Mapping[str, Mapping[str, Any]] | None = None
                           ) -> list[str]:
        """Inputs neither connected, nor driven by one of ``inputs``, nor given a start value."""
        driven = {b for _, b in self.connections} | set(inputs)
        out = []
        for u in self.units:
            given = set(u.start_values) | set((start_values or {}).get(u.name, {}))
            out += [f"{u.name}.{n}" for n, v in self._vars(u.name).items()
                    if v.causality == "input" and n not in given
                    and f"{u.name}.{n}" not in driven]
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

        h, t0 = self.step_size, float(start_time)
        n_steps = run_steps(h, t0, stop_time, record_interval)
        inputs = dict(inputs or {})
        start_values = {k: dict(v) for k, v in (start_values or {}).items()}
        unknown = set(start_values) - {u.name for u in self.units}
        if unknown:
            raise KeyError(f"start_values for unknown units {sorted(unknown)}")
        for u in self.units:  # a misspelled name is named, before it looks like a loose input
            _check_start_names(u.name, u.fmu, start_values.get(u.name, {}), self._vars(u.name))
        self._check_unconnected(inputs, start_values)

        insts, index = self._wire(inputs)
        rec = _Recorder(self.default_record() if record is None else record, insts, index,
                        n_steps // record_interval + 1)
        for x in insts:
            x.allocate()
        log = self._run_log()
        status, message, steps = "ok", "", 0
        wall0 = _time.perf_counter()
        try:
            self._instantiate(insts, t0, float(stop_time), start_values, log)
            self._initialize(insts, t0)
            rec.add(t0)
            steps = self._step(insts, t0, n_steps, rec, record_interval, progress, log)
        except FMICallException as err:  # a failing set-up call (not doStep)
            errors = "; ".join(dict.fromkeys(str(m) for m in log.messages
                                             if m.status >= _ERROR))
            raise RuntimeError(f"co-simulation set-up failed: {err}"
                               + (f" -- {errors}" if errors else "")) from err
        except _StepFailed as err:
            steps = err.steps
            status = "discard" if err.status == _DISCARD else "error"
            if status == "error":  # FMI 2: after fmi2Error only fmi2FreeInstance is allowed
                insts[index[err.unit]].initialized = False
            message = (f"{err.unit}: doStep at t = {err.t:.6g} s returned "
                       f"{_STATUS[min(err.status, 5)]}; run ended with {steps} of {n_steps} "
                       f"steps ({t0 + steps * h:.6g} s) completed"
                       + (f". {err}" if str(err) else ""))
        finally:
            for x in insts:
                x.free(log, self._kept if self.reuse_instances else None)
        log = MessageLog(messages=list(log.messages))  # the next run clears the run's log
        return CoSimResult(data=rec.data(), status=status, message=message, steps=steps,
                           step_size=h, ordering=self.ordering,
                           wall_time=_time.perf_counter() - wall0, engine="master",
                           messages=log, stop_time=float(stop_time),
                           meta=run_metadata(
                               [Unit(u.name, u.fmu, {**u.start_values,
                                                     **start_values.get(u.name, {})})
                                for u in self.units], self._md, inputs))

    def _run_log(self) -> MessageLog:
        """The log of the next run, empty: the caller's, or the kept instances' (their
        logger callbacks hold it), or a new one."""
        if self.reuse_instances:
            if self._kept_log is None:
                self._kept_log = self._messages if self._messages is not None else MessageLog()
            log = self._kept_log
        else:
            log = self._messages if self._messages is not None else MessageLog()
        log.clear()
        return log

    def _check_unconnected(self, inputs: Mapping[str, Any],
                           start_values: Mapping[str, Mapping[str, Any]]) -> None:
        loose = self.unconnected_inputs(inputs, start_values)
        if not loose:
            return
        text = (f"input(s) {', '.join(loose)} are not connected, not given a start value and "
                "not driven by a signal: they keep the FMU's default start value")
        if self.strict:
            raise ValueError(text)
        warnings.warn(text, UnconnectedInputWarning, stacklevel=3)

    def _wire(self, inputs: Mapping[str, Any]) -> tuple[list[_Instance], dict[str, int]]:
        """Fresh instances with their connections and signals resolved to buffer positions."""
        insts = [_Instance(u, self._md[str(Path(u.fmu))], self._extracted[str(Path(u.fmu))])
                 for u in self.units]
        index = {x.name: i for i, x in enumerate(insts)}
        pending = []
        for src, dst in self.connections:
            (su, sv), (du, dv) = split_name(src), split_name(dst)
            pending.append((insts[index[du]], insts[index[du]].in_pos(dv), insts[index[su]],
                            insts[index[su]].out_pos(sv)))
        for name, sig in inputs.items():
            un, vn = split_name(name)
            if un not in index:
                raise KeyError(f"input {name}: no unit named {un!r}")
            fn = sig if callable(sig) else (lambda t, c=float(sig): c)
            insts[index[un]].signals.append((insts[index[un]].in_pos(vn), fn))
        self._pending = pending
        return insts, index

    def _instantiate(self, insts: list[_Instance], t0: float, t1: float,
                     start_values: Mapping[str, Mapping[str, Any]], log: MessageLog) -> None:
        if self.reuse_instances:  # kept instances log through the callbacks they got
            if self._kept_callbacks is None:
                self._kept_callbacks = log.callbacks()
            callbacks = self._kept_callbacks
        else:
            callbacks = log.callbacks()
        self._callbacks = callbacks  # alive as long as the instances
        for dst, pos, src, sp in self._pending:  # buffers exist now (allocate)
            dst.links.append((pos, src.out_buf, sp))
        for x in insts:
            x.instantiate(callbacks, self.fmu_logging, t0, t1,
                          {**x.unit.start_values, **start_values.get(x.name, {})},
                          self._kept.pop(x.name, None), log)
        self._log = log

    @staticmethod
    def _initialize(insts: list[_Instance], t0: float) -> None:
        for x in insts:
            x.enter_initialization()
            x.initialized = True
        for x in insts:
            x.read()
        for _ in range(len(insts)):
            for x in insts:
                x.fill(t0)
                x.read()
        for x in insts:  # leave initialization in order, inputs up to date
            x.fill(t0)
            x.fmu.exitInitializationMode()
            x.read()
        for x in insts:  # consistent inputs for the first step
            x.fill(t0)
        for x in insts:
            x.read()

    def _step(self, insts: list[_Instance], t0: float, n_steps: int, rec: _Recorder,
              interval: int, progress: Callable[[float], None] | None,
              log: MessageLog) -> int:
        """The step loop; returns the number of steps done (all, or raises _StepFailed)."""
        h = self.step_size
        gauss_seidel = self.ordering == "gauss-seidel"
        k, n_log = 0, 0
        try:
            for k in range(n_steps):
                t = t0 + k * h
                n_log = len(log.messages)
                if gauss_seidel:
                    for x in insts:
                        x.fill(t)
                        status = x.do_step(x.c, t, h, 1)
                        if status > _WARNING:
                            raise _StepFailed(x.name, status, t, "")
                        x.read()
                else:
                    for x in insts:
                        x.fill(t)
                    for x in insts:
                        status = x.do_step(x.c, t, h, 1)
                        if status > _WARNING:
                            raise _StepFailed(x.name, status, t, "")
                    for x in insts:
                        x.read()
                done = k + 1
                if done % interval == 0:
                    rec.add(t0 + done * h)
                if progress is not None and done % 1000 == 0:
                    progress(t0 + done * h)
        except _StepFailed as err:
            # the reason may have been logged earlier (an invalid configuration at
            # initialization): the unit's last two earlier errors, then this step's messages
            msgs = log.messages
            mine = [str(m) for m in msgs[:n_log]
                    if m.instance == err.unit and m.status == _ERROR][-2:]
            mine += [str(m) for m in msgs[n_log:] if m.instance == err.unit]
            err.args = ("; ".join(dict.fromkeys(mine)),)  # a message in two categories once
            err.steps = k
            raise
        return n_steps
