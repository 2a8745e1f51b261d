"""Drive a native FMU's functions directly through fmpy's ctypes wrappers.

:class:`Native` instantiates one FMU (FMI 2.0 or 3.0, Model Exchange or Co-Simulation)
with a logger that collects ``(status, category, message)``; :meth:`Native.call` returns
the FMI status instead of raising, so tests can assert on it.
"""

from __future__ import annotations

import itertools
from ctypes import byref
from pathlib import Path

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmpy.logging import addLoggerProxy

from torus_fmu.cosim.fmi_driver import extracted  # once per process, removed at the end

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

_ROUTES: dict[str, list] = {}
_COUNTER = itertools.count()


def _route2(env, name, status, category, message):
    key = name.decode() if name else ""
    _ROUTES.setdefault(key, []).append(
        (status, category.decode() if category else None, message.decode() if message else ""))


def _route3(env, status, category, message):
    # FMI 3 passes the instance environment: fmpy sets it to NULL, so route to the
    # instance that is currently being called (set in Native.call)
    _ROUTES.setdefault(_CURRENT[0], []).append(
        (status, category.decode() if category else None, message.decode() if message else ""))


_LOGGER2 = fmi2CallbackLoggerTYPE(_route2)
_LOGGER3 = fmi3LogMessageCallback(_route3)
_CURRENT = [""]


class Native:
    """One instance of a native FMU; ``messages`` holds (status, category, text)."""

    def __init__(self, fmu: str | Path, kind: str = "CoSimulation", logging: bool = True,
                 early_return: bool = False) -> None:
        unzip, md = extracted(fmu)
        self.md = md
        self.version = 3 if md.fmiVersion.startswith("3") else 2
        self.me = kind == "ModelExchange"
        self.name = f"inst{next(_COUNTER)}"
        self.messages = _ROUTES.setdefault(self.name, [])
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        ident = (md.modelExchange if self.me else md.coSimulation).modelIdentifier
        _CURRENT[0] = self.name
        if self.version == 2:
            cls = FMU2Model if self.me else FMU2Slave
            cb = fmi2CallbackFunctions()
            cb.logger = _LOGGER2
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(cb))
            self._cb = cb
            self.f = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                         instanceName=self.name)
            self.f.instantiate(callbacks=cb, loggingOn=logging)
        else:
            cls = FMU3Model if self.me else FMU3Slave
            self.f = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                         instanceName=self.name)
            if self.me:
                self.f.instantiate(loggingOn=logging, logMessage=_LOGGER3)
            else:
                self.f.instantiate(loggingOn=logging, logMessage=_LOGGER3,
                                   earlyReturnAllowed=early_return)
        if logging:
            self.f.setDebugLogging(True, []) if self.version == 2 else \
                self.f.setDebugLogging(True, [])
        self.freed = False

    def call(self, fname: str, *args):
        """(status, result) of ``f.<fname>(*args)``; FMI failures give their status."""
        _CURRENT[0] = self.name
        try:
            return OK, getattr(self.f, fname)(*args)
        except FMICallException as exc:
            return exc.status, None

    def get(self, *names: str) -> list[float]:
        _CURRENT[0] = self.name
        vrs = [self.vr[n] for n in names]
        return list(self.f.getReal(vrs) if self.version == 2 else self.f.getFloat64(vrs))

    def set(self, **values: float) -> int:
        names = list(values)
        vrs = [self.vr[n] for n in names]
        vals = [float(values[n]) for n in names]
        return self.call("setReal" if self.version == 2 else "setFloat64", vrs, vals)[0]

    def initialize(self, start_time: float = 0.0, tolerance: float | None = None,
                   **start_values: float) -> int:
        _CURRENT[0] = self.name
        if self.version == 2:
            self.f.setupExperiment(tolerance=tolerance, startTime=start_time)
            if start_values:
                assert self.set(**start_values) == OK
            self.f.enterInitializationMode()
            st, _ = self.call("exitInitializationMode")
        else:
            if start_values:
                assert self.set(**start_values) == OK
            self.f.enterInitializationMode(tolerance=tolerance, startTime=start_time)
            st, _ = self.call("exitInitializationMode")
        if st == OK and self.me:
            if self.version == 2:
                self.f.enterContinuousTimeMode()
            else:
                self.f.enterContinuousTimeMode()
        return st

    def step_status(self, t: float, h: float) -> int:
        """FMI 2.0 fmi2DoStep's status (fmpy's wrapper drops Warning)."""
        from ctypes import c_double, c_int

        _CURRENT[0] = self.name
        return self.f.dll.fmi2DoStep(self.f.component, c_double(t), c_double(h), c_int(1))

    def do_step(self, t: float, h: float):
        """FMI 2: status; FMI 3: (status, (eventHandlingNeeded, terminateSimulation,
        earlyReturn, lastSuccessfulTime))."""
        return self.call("doStep", t, h)

    def texts(self, status: int | None = None, category: str | None = None) -> list[str]:
        return [m for s, c, m in self.messages
                if (status is None or s == status) and (category is None or c == category)]

    def close(self) -> None:
        if not self.freed:
            _CURRENT[0] = self.name
            self.call("terminate")
            self.f.freeInstance()
            self.freed = True

    def __enter__(self) -> Native:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def model_structure(path):
    """The FMI 2.0 model description's root and its ModelStructure: the name of each
    output and derivative -> the names of what it depends on."""
    import xml.etree.ElementTree as ET
    import zipfile

    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    names = [sv.get("name") for sv in root.find("ModelVariables")]
    out = {}
    for group in ("Outputs", "Derivatives"):
        for u in root.find(f"ModelStructure/{group}"):
            deps = u.get("dependencies")
            out[names[int(u.get("index")) - 1]] = {names[int(i) - 1] for i in deps.split()} \
                if deps else set()
    return root, out
