"""One thin FMI 2.0 co-simulation driver over fmpy's ``FMU2Slave``.

The tests, the benchmarks (``torus-fmu bench``) and the stress run (``bench/stress.py``)
drive the built FMUs through this module, as a user of fmpy's low-level API would:

* :class:`Slave` -- one instance: variable names resolved to value references once
  (:meth:`Slave.get` / :meth:`Slave.set` by name, :meth:`Slave.run` for timed loops with
  pre-resolved references), :meth:`Slave.initialize` (setupExperiment, start values,
  enter/exit initialization), :meth:`Slave.call` returning the FMI status instead of
  raising, and the FMU's log messages of this instance in :attr:`Slave.messages`.
* :func:`extracted` -- each FMU file is unzipped once per process (instances share the
  folder, so they share the loaded binary); :func:`cleanup_extracted` removes the folders
  (also registered with :mod:`atexit`).

Logging: fmpy's native logger proxy (``fmpy.logging.addLoggerProxy``) formats the
variadic FMI message and calls *one* Python callback per process -- the last one
registered. Every instance therefore registers the same router, which dispatches on
the instance name (made unique per instance), so each :class:`Slave` sees exactly its
own messages however many instances live in the process.
"""

from __future__ import annotations

import atexit
import itertools
import shutil
import tempfile
from collections.abc import Callable, Iterable, Sequence
from ctypes import byref
from pathlib import Path
from typing import Any

from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

__all__ = [
    "DISCARD",
    "ERROR",
    "FATAL",
    "OK",
    "PENDING",
    "STATE_NAMES",
    "STATUS_NAMES",
    "WARNING",
    "Slave",
    "cleanup_extracted",
    "extracted",
]

#: fmi2Status values
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = 0, 1, 2, 3, 4, 5
STATUS_NAMES = {OK: "OK", WARNING: "Warning", DISCARD: "Discard", ERROR: "Error",
                FATAL: "Fatal", PENDING: "Pending"}
#: RollingTorus's state outputs in the integrator's order (:meth:`Slave.state`)
STATE_NAMES = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")

Message = tuple[int, "str | None", str]

_ROUTES: dict[str, list[Message]] = {}
_UNROUTED: list[Message] = []
_COUNTER = itertools.count()
_EXTRACTED: dict[str, tuple[str, Any]] = {}


def _route(env, name, status, category, message) -> None:
    key = name.decode() if name else ""
    _ROUTES.get(key, _UNROUTED).append(
        (status, category.decode() if category else None, message.decode() if message else ""))


_LOGGER = fmi2CallbackLoggerTYPE(_route)  # one ctypes callback for the whole process


def extracted(fmu: str | Path) -> tuple[str, Any]:
    """(unzip directory, fmpy model description) of an FMU, extracted once per process."""
    key = str(Path(fmu).resolve())
    if key not in _EXTRACTED:
        d = tempfile.mkdtemp(prefix="torus_fmu_")
        shutil.unpack_archive(key, d, "zip")
        _EXTRACTED[key] = (d, read_model_description(key))
    return _EXTRACTED[key]


def cleanup_extracted() -> None:
    """Remove the folders :func:`extracted` made (end of a session or script; at exit)."""
    for d, _ in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()


atexit.register(cleanup_extracted)


class Slave:
    """One instantiated co-simulation FMU.

    ``fmu``: path of the ``.fmu``; ``name``: instance name (a unique suffix is added);
    ``logging``: fmi2Instantiate's loggingOn and debug logging in all categories, the
    messages collected in :attr:`messages` as ``(status, category, text)``;
    ``unzip_dir``: an extracted folder of the FMU to use instead of the shared one.
    """

    def __init__(self, fmu: str | Path, name: str = "instance", *, logging: bool = True,
                 unzip_dir: str | Path | None = None) -> None:
        if unzip_dir is None:
            unzip_dir, md = extracted(fmu)
        else:
            md = read_model_description(str(fmu))
        self.md = md
        self.name = f"{name}#{next(_COUNTER)}"
        self.messages: list[Message] = []
        _ROUTES[self.name] = self.messages
        self.vr: dict[str, int] = {v.name: v.valueReference for v in md.modelVariables}
        self.variables = {v.name: v for v in md.modelVariables}
        self._vrs: dict[tuple[str, ...], list[int]] = {}
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._cb = cb  # the FMU keeps a pointer to this struct: keep it alive
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip_dir),
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=self.name)
        self.slave.instantiate(callbacks=cb, loggingOn=logging)
        if logging:
            self.slave.setDebugLogging(True, [])
        #: the next communication point of :meth:`step` / :meth:`run`
        self.time = 0.0
        self.freed = False

    # ------------------------------------------------------------------ calls
    def call(self, fname: str, *args: Any) -> tuple[int, Any]:
        """(status, result) of ``slave.<fname>(*args)``; an FMI failure gives its status."""
        try:
            return OK, getattr(self.slave, fname)(*args)
        except FMICallException as exc:
            return exc.status, None

    def vrs(self, names: Sequence[str]) -> list[int]:
        """The value references of ``names`` (resolved once per tuple of names)."""
        key = tuple(names)
        out = self._vrs.get(key)
        if out is None:
            out = self._vrs[key] = [self.vr[n] for n in key]
        return out

    def get(self, *names: str) -> list[float]:
        """Real values by name."""
        return self.slave.getReal(self.vrs(names))

    def set(self, **values: float) -> None:
        """Set Real values by name."""
        self.slave.setReal(self.vrs(tuple(values)), [float(v) for v in values.values()])

    def state(self) -> list[float]:
        """RollingTorus's state outputs (:data:`STATE_NAMES`)."""
        return self.get(*STATE_NAMES)

    def outputs(self) -> dict[str, float]:
        """Every Real output by name."""
        names = [n for n, v in self.variables.items()
                 if v.causality == "output" and v.type == "Real"]
        return dict(zip(names, self.get(*names)))

    def initialize(self, start_time: float = 0.0, experiment_tolerance: float | None = None,
                   stop_time: float | None = None, **start_values: float) -> None:
        """setupExperiment, set start values and parameters, enter and exit initialization
        (raises fmpy's FMICallException on a failing call)."""
        self.slave.setupExperiment(tolerance=experiment_tolerance, startTime=start_time,
                                   stopTime=stop_time)
        if start_values:
            self.set(**start_values)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.time = float(start_time)

    def step(self, h: float) -> int:
        """One doStep of ``h`` from :attr:`time`; the status (time advances on OK)."""
        status, _ = self.call("doStep", self.time, h)
        if status == OK:
            self.time += h
        return status

    def run(self, n: int, h: float, inputs: Callable[[int], Sequence[float]],
            input_names: Iterable[str], output_names: Iterable[str] = ()) -> list[float]:
        """``n`` steps of ``h`` from :attr:`time` as a master does them: set the inputs
        ``inputs(k)``, doStep, get the outputs (value references resolved before the loop;
        raises on a non-OK step). Returns the last outputs read."""
        slave = self.slave
        in_vr, out_vr = self.vrs(tuple(input_names)), self.vrs(tuple(output_names))
        set_real, do_step, get_real = slave.setReal, slave.doStep, slave.getReal
        t, out = self.time, []
        for k in range(n):
            set_real(in_vr, inputs(k))
            do_step(t, h)
            out = get_real(out_vr)
            t += h
        self.time = t
        return out

    # ------------------------------------------------------------------ messages
    def texts(self, status: int | None = None, category: str | None = None) -> list[str]:
        """The texts of the messages of ``status`` and ``category`` (None: any)."""
        return [m for s, c, m in self.messages
                if (status is None or s == status) and (category is None or c == category)]

    def errors(self) -> list[str]:
        """The texts of the fmi2Error messages."""
        return self.texts(status=ERROR)

    # ------------------------------------------------------------------ end
    def close(self, terminate: bool = True) -> None:
        """terminate (unless ``terminate=False``) and free the instance; idempotent."""
        if self.freed:
            return
        if terminate:
            self.call("terminate")
        self.slave.freeInstance()
        self.freed = True
        _ROUTES.pop(self.name, None)

    def __enter__(self) -> Slave:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
