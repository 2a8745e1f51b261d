"""Fixtures of the native-FMU tests: the native FMUs the session's build wrote.

``native_fmu(name, version)`` returns ``dest/native/fmi<version>/<name>.fmu`` of the
session build (``built_fmus``: :func:`torus_fmu.fmu.build.build_all` builds the native
FMUs beside the pythonfmu ones); the tests skip with the reason when no C compiler is
found (on this project's machines and in CI one is).
"""

from __future__ import annotations

import pytest

from torus_fmu.native.make import compiler


@pytest.fixture(scope="session")
def native_fmu(built_fmus):
    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    dest = next(iter(built_fmus.values())).fmu.parent

    def get(name: str, version: int = 2):
        path = dest / "native" / f"fmi{version}" / f"{name}.fmu"
        assert path.exists(), f"the build did not write {path}"
        return path

    return get  # (tests/conftest.py removes the extracted FMUs at the end)
