"""Ending a host process that has loaded pythonfmu FMUs.

pythonfmu 0.7.0's binary registers ``finalizePythonInterpreter`` as a library
destructor. It runs in ``_dl_fini`` at process exit, after the Python interpreter has
been finalized, and reads and frees memory that is no longer valid (valgrind:
"Invalid read ... finalizePythonInterpreter ... _dl_fini"; upstream
NTNU-IHB/PythonFMU issue 229). Most of the time nothing shows; sometimes glibc aborts
the process at exit ("corrupted double-linked list"), turning a finished, successful
run into exit status -6.

Our own entry points (the ``torus-fmu`` command, ``python -m scenarios.NAME``,
``python -m torus_fmu.cosim``, the benchmark, the test session) therefore end with
:func:`exit_process`: flush the standard streams, then ``os._exit``, which skips the
C library's exit handlers and so the faulty destructor. Files are closed by then; the
status is the one the program chose.
"""

from __future__ import annotations

import os
import sys
from typing import NoReturn

__all__ = ["exit_process"]


def exit_process(status: int | None) -> NoReturn:
    """Flush stdout/stderr and end the process with ``status`` (None means 0)."""
    code = 0 if status is None else int(status)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed stream must not change the status
            pass
    os._exit(code)
