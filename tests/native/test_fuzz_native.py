"""libFuzzer over the native FMUs (torus_fmu.native.fuzz; docs/robustness.md).

Each target is built with clang ``-fsanitize=fuzzer,address,undefined`` and run on its
committed seed corpus (``tests/native/fuzz_corpus/<target>``: small programs, among them
one per finding of issue 23): the default run gives each target a few seconds, ``-m slow``
five minutes. A run passes when libFuzzer ends without a finding -- no sanitizer report,
no leak, no DoStep over 2 s of CPU (instrumented code; the harness aborts), no input
slower than 30 s (``-timeout``: a hang), no allocation above 256 MB -- and it
executed inputs and reached code (its statistics are printed). Skipped with the reason
when clang is not installed (``.ci/run`` installs it).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from torus_fmu.native.fuzz import TARGETS, build_targets, clang, run_target
from torus_fmu.native.make import compiler

CORPUS = Path(__file__).resolve().parent / "fuzz_corpus"
#: seconds per target: default run (7 targets: about a minute with the builds) and -m slow
SHORT, LONG = 6, 300

pytestmark = pytest.mark.skipif(
    clang() is None or compiler() is None,
    reason="clang not found: apt-get install clang (libFuzzer, ASan, UBSan) to run the "
           "native FMUs' fuzz targets")


@pytest.fixture(scope="module")
def binaries(tmp_path_factory):
    """Every target, built once (two compilers at a time)."""
    return build_targets(TARGETS, tmp_path_factory.mktemp("fuzz"))


def _fuzz(binaries, name, seconds, tmp_path):
    run = run_target(binaries[name], CORPUS / name, seconds, tmp_path)
    print(f"{name}: {run.executions} executions in {run.seconds:.0f} s, cov {run.coverage}, "
          f"ft {run.features}")
    assert run.returncode == 0, f"libFuzzer found a problem in {name}:\n{run.output}"
    assert run.executions > len(list((CORPUS / name).iterdir()))  # more than the seeds
    assert run.coverage > 50
    return run


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_target_short(binaries, name, tmp_path):
    _fuzz(binaries, name, SHORT, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_target_long(binaries, name, tmp_path):
    _fuzz(binaries, name, LONG, tmp_path)


def test_every_target_has_a_seed_corpus():
    for name in TARGETS:
        assert any((CORPUS / name).iterdir()), name
