"""Fixtures of the host tests: the session build's FMUs by kind."""

from __future__ import annotations

from pathlib import Path

import pytest

from torus_fmu.native.make import compiler


@pytest.fixture(scope="session")
def fmus(built_fmus):
    """``fmus(kind, name)``: the FMU ``name`` of ``kind`` "pythonfmu", "fmi2" or "fmi3"
    (native) from the session build; native kinds skip without a C compiler."""
    dest: Path = next(iter(built_fmus.values())).fmu.parent

    def get(kind: str, name: str = "RollingTorus") -> Path:
        if kind == "pythonfmu":
            return built_fmus[name].fmu
        if compiler() is None:
            pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
        path = dest / "native" / kind / f"{name}.fmu"
        assert path.exists(), f"the build did not write {path}"
        return path

    return get
