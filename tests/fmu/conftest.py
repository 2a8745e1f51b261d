"""Fixtures of the FMU tests: the built RollingTorus FMU and reference integrations."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def torus_build(built_fmus):
    """BuildResult of RollingTorus (built once per session by tests/conftest.py)."""
    return built_fmus["RollingTorus"]


@pytest.fixture(scope="session")
def torus_fmu(torus_build):
    """Path of the built RollingTorus.fmu."""
    return torus_build.fmu
