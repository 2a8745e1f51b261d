"""Native C FMUs of the project (FMI 2.0 and 3.0, Model Exchange and Co-Simulation).

RollingTorus and SteeringController as C FMUs that need no Python in the host, beside
the pythonfmu FMUs (which stay the default build and the Python-side reference). The C
model is a port of the Python core (:mod:`torus_fmu.core.dynamics`, :mod:`torus_fmu.core.profiles`,
:mod:`torus_fmu.core.integrator`, :mod:`torus_fmu.core.control_law`), tied to it by the tests in
tests/native/; the interface is generated from the slaves' ``VARIABLES``
(:mod:`torus_fmu.native.generate`). :func:`build_native` writes
``dist/native/fmi2/*.fmu`` and ``dist/native/fmi3/*.fmu``.
"""

from __future__ import annotations

from .make import build_native, build_native_fmu, compiler, native_dir

__all__ = ["build_native", "build_native_fmu", "compiler", "native_dir"]
