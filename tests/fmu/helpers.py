"""Helpers for driving built FMUs through fmpy's low-level FMI 2.0 API, as a user would."""

from __future__ import annotations

import shutil
import tempfile
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

STATE_NAMES = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")


@dataclass
class Instance:
    """An instantiated FMU2Slave with a message log and name -> value reference map."""

    slave: FMU2Slave
    vr: dict[str, int]
    messages: list[tuple[int, str | None, str]] = field(default_factory=list)
    _keep: list = field(default_factory=list)
    _dir: str | None = None

    def get(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def set(self, **values: float) -> None:
        names = list(values)
        self.slave.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def state(self) -> list[float]:
        return self.get(*STATE_NAMES)

    def texts(self, status: int | None = None, category: str | None = None) -> list[str]:
        return [m for s, c, m in self.messages
                if (status is None or s == status) and (category is None or c == category)]

    def initialize(self, start_time: float = 0.0, experiment_tolerance: float | None = None,
                   **start_values: float) -> None:
        """setupExperiment, set start values/parameters, enter and exit initialization."""
        self.slave.setupExperiment(tolerance=experiment_tolerance, startTime=start_time)
        if start_values:
            self.set(**start_values)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def close(self, terminate: bool = True) -> None:
        if terminate:
            self.slave.terminate()
        self.slave.freeInstance()
        if self._dir:
            shutil.rmtree(self._dir, ignore_errors=True)


def open_fmu(fmu: str | Path, instance_name: str = "instance", logging: bool = True,
             unzip_dir: str | None = None) -> Instance:
    """Extract and instantiate a co-simulation FMU; messages are collected in ``.messages``."""
    fmu = str(fmu)
    md = read_model_description(fmu)
    own = unzip_dir is None
    if own:
        unzip_dir = tempfile.mkdtemp(prefix="fmu_test_")
        shutil.unpack_archive(fmu, unzip_dir, "zip")
    messages: list = []

    def logger(env, name, status, category, message):
        messages.append((status, category.decode() if category else None,
                         message.decode() if message else ""))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                      modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=instance_name)
    slave.instantiate(callbacks=cb, loggingOn=logging)
    if logging:
        slave.setDebugLogging(True, [])
    inst = Instance(slave, {v.name: v.valueReference for v in md.modelVariables}, messages,
                    [cb, logger], unzip_dir if own else None)
    return inst
