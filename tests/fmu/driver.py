"""A thin FMI 2.0 co-simulation driver for the reliability tests (issue 7).

Differences from :mod:`tests.fmu.helpers` that matter when many instances live in one
process:

* fmpy's native logger proxy (``fmpy.logging.addLoggerProxy``) keeps *one* Python
  callback per process -- the last one registered -- so with per-instance callbacks the
  messages of an instance go to whichever instance was created last. Here every
  instance registers the same router, which dispatches on the instance name (made
  unique per instance), so each :class:`Slave` sees exactly its own messages.
* each FMU is extracted once (:func:`extracted`) and instances reuse the directory.
* :meth:`Slave.call` returns the FMI status instead of raising, so a test can assert
  on OK / Warning / Discard / Error / Fatal.
"""

from __future__ import annotations

import atexit
import itertools
import shutil
import tempfile
from ctypes import byref
from pathlib import Path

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

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
STATUS_NAMES = {OK: "OK", WARNING: "Warning", DISCARD: "Discard", ERROR: "Error",
                FATAL: "Fatal"}

_ROUTES: dict[str, list] = {}
_UNROUTED: list = []
_COUNTER = itertools.count()
_EXTRACTED: dict[str, tuple[str, object]] = {}


def _route(env, name, status, category, message):
    key = name.decode() if name else ""
    _ROUTES.get(key, _UNROUTED).append(
        (status, category.decode() if category else None, message.decode() if message else ""))


_LOGGER = fmi2CallbackLoggerTYPE(_route)  # one ctypes callback for the whole process


def extracted(fmu: str | Path) -> tuple[str, object]:
    """(unzip directory, model description) of an FMU, extracted once per process."""
    key = str(Path(fmu).resolve())
    if key not in _EXTRACTED:
        d = tempfile.mkdtemp(prefix="fmu_rel_")
        shutil.unpack_archive(key, d, "zip")
        _EXTRACTED[key] = (d, read_model_description(key))
    return _EXTRACTED[key]


def cleanup_extracted() -> None:
    """Remove the extracted directories (end of a session / script; also at exit)."""
    for d, _ in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()


atexit.register(cleanup_extracted)


class Slave:
    """One instance of an extracted FMU; ``messages`` holds (status, category, text)."""

    def __init__(self, fmu: str | Path, name: str = "inst", logging: bool = True,
                 unzip_dir: str | None = None) -> None:
        if unzip_dir is None:
            unzip_dir, md = extracted(fmu)
        else:
            md = read_model_description(str(fmu))
        self.md = md
        self.name = f"{name}#{next(_COUNTER)}"
        self.messages: list = []
        _ROUTES[self.name] = self.messages
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.variables = {v.name: v for v in md.modelVariables}
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._cb = cb  # the wrapper keeps a pointer to this struct: keep it alive
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=self.name)
        self.slave.instantiate(callbacks=cb, loggingOn=logging)
        if logging:
            self.slave.setDebugLogging(True, [])
        self.freed = False

    # ------------------------------------------------------------------ calls
    def call(self, fname: str, *args):
        """(status, result) of ``slave.<fname>(*args)``; FMI failures give their status."""
        try:
            return OK, getattr(self.slave, fname)(*args)
        except FMICallException as exc:
            return exc.status, None

    def get(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def set(self, **values: float) -> None:
        names = list(values)
        self.slave.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def initialize(self, start_time: float = 0.0, **start_values: float) -> None:
        self.slave.setupExperiment(startTime=start_time)
        if start_values:
            self.set(**start_values)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def outputs(self) -> dict[str, float]:
        names = [n for n, v in self.variables.items() if v.causality == "output"]
        return dict(zip(names, self.get(*names)))

    def texts(self, status: int | None = None, category: str | None = None) -> list[str]:
        return [m for s, c, m in self.messages
                if (status is None or s == status) and (category is None or c == category)]

    def errors(self) -> list[str]:
        return self.texts(status=ERROR)

    def close(self, terminate: bool = True) -> None:
        if self.freed:
            return
        if terminate:
            self.call("terminate")
        self.slave.freeInstance()
        self.freed = True
        _ROUTES.pop(self.name, None)

    def __enter__(self) -> Slave:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
