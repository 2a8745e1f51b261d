"""Where the tests find the tools that pip does not install (the FMU Compliance Checker):
``$TORUS_FMUCHECK`` (a path to ``fmuCheck.linux64``), else ``shared/tools/`` beside the
repository or above it (this machine's layout); and the skip reason that says how to get it."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FMU_CHECK_MISSING = (
    "the FMU Compliance Checker is not here: set TORUS_FMUCHECK to its fmuCheck.linux64 "
    "(a release of github.com/modelica-tools/FMUComplianceChecker) to run this test")


def fmu_check() -> Path | None:
    """The FMU Compliance Checker's binary, or None."""
    if os.environ.get("TORUS_FMUCHECK"):
        p = Path(os.environ["TORUS_FMUCHECK"])
        return p if p.is_file() else None
    for d in (ROOT, *ROOT.parents):
        p = d / "shared" / "tools" / "fmuCheck.linux64"
        if p.is_file():
            return p
    return None
