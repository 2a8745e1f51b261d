"""Where the tests find the tools that pip does not install -- the FMU Compliance Checker
(``$TORUS_FMUCHECK``, a path to ``fmuCheck.linux64``) and the Reference-FMUs' ``fmusim``
(``$TORUS_FMUSIM``) -- else in ``shared/tools/`` beside the repository or above it (this
machine's layout); and the skip reasons that say how to get them."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FMU_CHECK_MISSING = (
    "the FMU Compliance Checker is not here: set TORUS_FMUCHECK to its fmuCheck.linux64 "
    "(a release of github.com/modelica-tools/FMUComplianceChecker) to run this test")


FMUSIM_MISSING = (
    "fmusim is not here: set TORUS_FMUSIM to the fmusim of a Reference-FMUs release "
    "(github.com/modelica/Reference-FMUs, v0.0.39) to run this test")

#: the tool's file name -> the environment variable that names its path
VARIABLES = {"fmuCheck.linux64": "TORUS_FMUCHECK", "fmusim": "TORUS_FMUSIM"}


def tool(name: str) -> Path | None:
    """``fmuCheck.linux64`` or ``fmusim``: its environment variable, else shared/tools."""
    if os.environ.get(VARIABLES[name]):
        p = Path(os.environ[VARIABLES[name]])
        return p if p.is_file() else None
    for d in (ROOT, *ROOT.parents):
        p = d / "shared" / "tools" / name
        if p.is_file():
            return p
    return None


def missing(name: str) -> str:
    """The skip reason of a test that needs the tool ``name``."""
    return FMU_CHECK_MISSING if name == "fmuCheck.linux64" else FMUSIM_MISSING


def fmu_check() -> Path | None:
    """The FMU Compliance Checker's binary, or None."""
    return tool("fmuCheck.linux64")
