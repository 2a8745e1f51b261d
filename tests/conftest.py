"""Shared fixtures: the project's FMUs, built once per test session.

``built_fmus`` builds every registered FMU whose slave module exists (see
:data:`torus_fmu.fmu.build.REGISTRY`) into a session temp dir, with the
cross-check sets; it maps model name -> :class:`torus_fmu.fmu.build.BuildResult`.
"""

from __future__ import annotations

import pytest

from torus_fmu.fmu.build import build_all


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("dist")
    results = build_all(dest)
    return {r.spec.model_name: r for r in results}


@pytest.fixture(scope="session", autouse=True)
def _remove_extracted_fmus():
    """torus_fmu.fmi_driver extracts each FMU once per process: remove the folders at the
    end of the session."""
    yield
    from torus_fmu.fmi_driver import cleanup_extracted

    cleanup_extracted()


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` run only when asked for with ``-m slow`` (pyproject markers)."""
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow reliability run: use -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# ---------------------------------------------------------------------- process exit
# pythonfmu 0.7.0's FMU binary runs a faulty library destructor at process exit
# (finalizePythonInterpreter in _dl_fini, after Python is finalized; upstream
# NTNU-IHB/PythonFMU issue 229) that sometimes aborts the process: a green test session
# would then exit with -6. Like the project's own commands (torus_fmu.process), the test
# session ends with os._exit and the exit status pytest computed, after pytest has written
# its summary; nothing else is skipped.
_EXIT_STATUS: dict[str, int] = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["status"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "status" in _EXIT_STATUS and not hasattr(config, "workerinput"):
        from torus_fmu.process import exit_process

        exit_process(_EXIT_STATUS["status"])
