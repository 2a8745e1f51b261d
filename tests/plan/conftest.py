"""Fixtures of the planning tests: CasADi (the ``plan`` extra), the symbolic model, one
solved flagship roll-in, and the FMUs of the session build.

Without CasADi the tests skip with the line that installs it.
"""

from __future__ import annotations

import importlib.util

import pytest

from torus_fmu.apps.cli.arguments import install_line
from torus_fmu.native.make import compiler

if importlib.util.find_spec("casadi") is None:  # pragma: no cover
    pytest.skip(f"CasADi is not installed (the 'plan' extra): {install_line('plan')}",
                allow_module_level=True)


@pytest.fixture(scope="session")
def symbolic():
    """The physics core traced with CasADi (the paper's wheel)."""
    from torus_fmu.plan import symbolic_model

    return symbolic_model()


@pytest.fixture(scope="session")
def roll_in_plan(symbolic):
    """The flagship roll-in (18 deg at 135 deg/s in 2 s) at N = 100 on the symbolic model,
    exact Hessian."""
    from torus_fmu.plan import problem, solve

    plan = solve(problem("roll-in", symbolic.core), symbolic, intervals=100, hessian="exact")
    assert plan.success, plan.status
    return plan


@pytest.fixture(scope="session")
def plan_fmu(built_fmus):
    """``plan_fmu(version)``: the native RollingTorus of the session build (FMI 2.0 or
    3.0, ME + CS); ``plan_fmu(None)``: the pythonfmu one (CS only)."""
    dest = built_fmus["RollingTorus"].fmu.parent

    def get(version: int | None = 2):
        if version is None:
            return built_fmus["RollingTorus"].fmu
        if compiler() is None:
            pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
        path = dest / "native" / f"fmi{version}" / "RollingTorus.fmu"
        assert path.is_file(), f"the build did not write {path}"
        return path

    return get


@pytest.fixture(scope="session")
def me_model(plan_fmu):
    """``me_model(version)``: the native ME FMU as the planner's model (CasADi DaeBuilder);
    skips while the FMU refuses the continuous states through the setters (what CasADi
    needs: issue 33 item 1), with that reason."""
    from torus_fmu.plan import fmu_model

    cache = {}

    def get(version: int = 2):
        if version not in cache:
            try:
                cache[version] = fmu_model(plan_fmu(version))
            except ValueError as exc:
                if "accepts them" in str(exc):
                    pytest.skip(f"the native FMI {version}.0 ME FMU refuses the states "
                                f"CasADi sets: {exc}")
                raise
        return cache[version]

    return get
