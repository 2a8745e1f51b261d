"""The pythonfmu FMUs in C hosts with an empty environment (torus_fmu.fmu.loader).

The FMU's Linux binary is our loader: it opens the libpython the FMU was built with
(RTLD_GLOBAL), starts the interpreter with that installation's home and forwards every
call to pythonfmu's binary. The FMU Compliance Checker and fmusim run both FMUs under
``env -i`` with no LD_PRELOAD and no PYTHONHOME; where that Python is missing the host
gets a message naming it, not a crash.
"""

from __future__ import annotations

import dataclasses
import zipfile

import pytest

from torus_fmu.fmu.loader import REAL_BINARY, install_loader, python_install
from torus_fmu.native.make import compiler

from .hosts import TURN, core_error, fmu_check, fmusim, tool, why_no_tool

pytestmark = pytest.mark.skipif(python_install() is None or compiler() is None,
                                reason="this Python has no shared libpython, or no C "
                                "compiler: the build keeps pythonfmu's binary")


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
def test_the_binary_is_the_loader_beside_pythonfmus(built_fmus, name):
    with zipfile.ZipFile(built_fmus[name].fmu) as z:
        names = set(z.namelist())
        loader = z.read(f"binaries/linux64/{name}.so")
    assert f"binaries/linux64/{REAL_BINARY}" in names
    assert python_install().libpython.encode() in loader


@pytest.mark.skipif(tool("fmuCheck.linux64") is None, reason=why_no_tool("fmuCheck.linux64"))
@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
def test_compliance_checker_with_an_empty_environment(built_fmus, name, tmp_path):
    run = fmu_check(built_fmus[name].fmu, "cs", 1.0, tmp_path, step=0.01)
    assert run.returncode == 0, run.log[-2000:]
    assert "0 Warning(s)" in run.log and "0 Error(s)" in run.log, run.log[-2000:]
    assert run.data["time"][-1] == pytest.approx(1.0)


@pytest.mark.skipif(tool("fmusim") is None, reason=why_no_tool("fmusim"))
def test_fmusim_with_an_empty_environment_agrees_with_the_core(built_fmus, tmp_path):
    run = fmusim(built_fmus["RollingTorus"].fmu, "cs", TURN, 1.0, tmp_path)
    assert run.returncode == 0, run.log[-2000:]
    assert core_error(run, TURN, 1.0) <= 1e-6


@pytest.mark.skipif(tool("fmusim") is None, reason=why_no_tool("fmusim"))
def test_a_missing_python_is_a_message_not_a_crash(built_fmus, tmp_path):
    """The same FMU with the loader built for a Python that is not there."""
    fmu = built_fmus["RollingTorus"].fmu
    with zipfile.ZipFile(fmu) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    entries["binaries/linux64/RollingTorus.so"] = entries.pop(f"binaries/linux64/{REAL_BINARY}")
    gone = dataclasses.replace(python_install(), libpython="/nonexistent/libpython3.11.so.1.0")
    assert install_loader(entries, "RollingTorus", compiler(), gone) is None
    broken = tmp_path / "RollingTorus.fmu"
    with zipfile.ZipFile(broken, "w") as z:
        for n, data in entries.items():
            z.writestr(n, data)
    run = fmusim(broken, "cs", {}, 0.1, tmp_path)
    assert run.returncode > 0, run.log       # an exit status, not a signal
    assert "cannot load /nonexistent/libpython3.11.so.1.0" in run.log
    assert "use the model's native FMU" in run.log
