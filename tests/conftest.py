"""Shared fixtures: the project's FMUs, built once per test session.

``built_fmus`` builds every registered FMU whose slave module exists (see
:data:`torus_fmu.fmu.build.REGISTRY`) into a session temp dir, with the
cross-check sets; it maps model name -> :class:`torus_fmu.fmu.build.BuildResult`.

Randomness is reproducible: a random test takes the ``seed`` (an int) or ``rng`` (a numpy
``Generator`` of that seed) fixture. The seed is a stable hash of the test's id (the same
in every process and on every machine, unlike ``hash(str)``), or the value of the
environment variable ``TORUS_FMU_TEST_SEED`` when set; it is printed, and a failing
test's report says it with the command that reruns that case. Hypothesis tests run
derandomized (the ``torus_fmu`` profile below): the same examples every run
(``TORUS_FMU_HYPOTHESIS=explore``: new ones).
"""

from __future__ import annotations

import hashlib
import os
import re
import textwrap
from pathlib import Path

import pytest
from hypothesis import settings

from torus_fmu.fmu.build import build_all

DOCS = Path(__file__).resolve().parent.parent / "docs"
#: environment variable overriding every random test's seed
SEED_ENV = "TORUS_FMU_TEST_SEED"

# the same examples in every run (a failure can be rerun); database=None: no state kept.
# TORUS_FMU_HYPOTHESIS=explore draws new examples each run (a failure prints the blob that
# reproduces it: @reproduce_failure)
settings.register_profile("torus_fmu", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, print_blob=True)
settings.load_profile(os.environ.get("TORUS_FMU_HYPOTHESIS", "torus_fmu"))


def stable_seed(text: str) -> int:
    """A 32-bit seed from ``text`` that is the same in every process (sha256, not
    ``hash``, which PYTHONHASHSEED changes per process)."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


@pytest.fixture
def seed(request) -> int:
    """The seed of this test: ``$TORUS_FMU_TEST_SEED`` or a stable hash of the test's id
    (printed; a failure's report repeats it)."""
    env = os.environ.get(SEED_ENV)
    value = int(env) if env not in (None, "") else stable_seed(request.node.nodeid)
    request.node.user_properties.append(("seed", value))
    print(f"random seed {value} ({SEED_ENV}={value} reruns it)")
    return value


@pytest.fixture
def rng(seed):
    """A numpy Generator seeded with :func:`seed`."""
    import numpy as np

    return np.random.default_rng(seed)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed random test's report names its seed and how to rerun exactly that case."""
    outcome = yield
    report = outcome.get_result()
    if report.failed:
        seeds = [v for k, v in item.user_properties if k == "seed"]
        if seeds:
            report.sections.append(
                ("random seed", f"seed {seeds[0]} -- rerun this case with "
                 f"{SEED_ENV}={seeds[0]} python -m pytest '{item.nodeid}'"))


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("dist")
    results = build_all(dest)
    return {r.spec.model_name: r for r in results}


@pytest.fixture(scope="session")
def docs_block():
    """``docs_block(page, marker)``: the python block after ``<!-- marker -->`` on
    ``docs/page``, as a user copies it (dedented: it may sit in a list item); exactly one
    such block must be there. Tests execute these blocks verbatim."""
    def block(page: str, marker: str) -> str:
        text = (DOCS / page).read_text()
        found = re.findall(rf"<!-- {marker} -->\s*```python\n(.*?)\n[ \t]*```", text, re.S)
        assert len(found) == 1, f"docs/{page}: {len(found)} python blocks after <!-- {marker} -->"
        return textwrap.dedent(found[0])
    return block


@pytest.fixture(scope="session", autouse=True)
def _remove_extracted_fmus():
    """torus_fmu.cosim.fmi_driver extracts each FMU once per process: remove the folders at the
    end of the session."""
    yield
    from torus_fmu.cosim.fmi_driver import cleanup_extracted

    cleanup_extracted()


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` run only when asked for with ``-m slow`` (pyproject markers)."""
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow reliability run: use -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# fmpy's C logger proxy (fmpy.logging.addLoggerProxy) keeps ONE process-wide pointer to
# the Python logger it forwards to: the logger of the last instantiate_fmu(logger=...) or
# addLoggerProxy call. When that FMU object is collected, the pointer dangles, and the
# next FMU instantiated with fmpy's default callbacks (whose logger is the proxy) crashes
# the process the first time it logs (seen: a C-host test's simulate_fmu(logger=...) then
# a derivative test's error message). After each test the proxy is pointed at a logger
# that lives as long as the process.
def _drop_message(env, instance_name, status, category, message):
    pass


try:
    from ctypes import byref

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    _PROXY_TARGET = fmi2CallbackFunctions()
    _PROXY_TARGET.logger = fmi2CallbackLoggerTYPE(_drop_message)
except Exception:  # an fmpy without its logging library: nothing to re-point
    addLoggerProxy = None


@pytest.fixture(autouse=True)
def _fmpy_logger_proxy_stays_valid():
    yield
    if addLoggerProxy is not None:
        target = fmi2CallbackFunctions()
        target.logger = _PROXY_TARGET.logger
        _KEEP.append(target)  # addLoggerProxy rewrites target.logger; keep both alive
        addLoggerProxy(byref(target))


_KEEP: list = []
