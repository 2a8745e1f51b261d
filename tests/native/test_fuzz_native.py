"""libFuzzer over the native FMUs (torus_fmu.native.fuzz; docs/robustness.md).

Each target is built with clang ``-fsanitize=fuzzer,address,undefined`` and run on its
committed seed corpus (``tests/native/fuzz_corpus/<target>``: small programs, among them
one per finding of issues 23 and 32): the default run gives each target a few seconds,
``-m slow`` five minutes. A run passes when libFuzzer ends without a finding -- no sanitizer report,
no leak, no DoStep over 2 s of CPU (instrumented code; the harness aborts), no input
slower than 30 s (``-timeout``: a hang), no allocation above 256 MB -- and it
executed inputs and reached code (its statistics are printed). The forged-state checks
(``CHECKS``: the same harness as a deterministic program with ASan and UBSan) set every
counter, flag and time field of a state, one at a time, to its type's extremes with a
valid checksum, then set and step it (issue 32). Skipped with the reason when clang is
not installed (``.ci/run`` installs it).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from torus_fmu.native.fuzz import CHECKS, TARGETS, build_targets, clang, run_check, run_target
from torus_fmu.native.make import compiler

CORPUS = Path(__file__).resolve().parent / "fuzz_corpus"
#: seconds per target: default run (7 targets: the committed seeds replayed, then a short
#: search; about 40 s with the builds) and -m slow (the campaign)
SHORT, LONG = 3, 300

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


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    return build_targets(CHECKS, tmp_path_factory.mktemp("forge"))


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_forged_fields_with_a_valid_checksum(checks, name):
    """Each forged field is refused with a message, or accepted and stepped (a short and
    a long step) without a sanitizer report, and then the instance's own state is still
    accepted (the rollback holds) and no counter went negative. Before (issue 32, at
    81f8422): a RollingTorus counter forged to LONG_MAX overflowed at the next step
    (UBSan: signed integer overflow)."""
    res = run_check(checks[name])
    print(res.stdout[-3000:])
    assert res.returncode == 0, f"{name}:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    lines = res.stdout.splitlines()
    cases = int(lines[-1].split()[0])
    assert lines[-1] == f"{cases} cases, 0 failed"
    assert cases == len(lines) - 1 > 40
    refused = [x for x in lines if ": refused: " in x]
    assert refused and all("NO MESSAGE" not in x for x in refused)
    assert any(x.startswith("phase = -1: refused") for x in lines)
    if "RollingTorus" in name:  # the counters at LONG_MAX are accepted and saturate
        limit = "9223372036854775807"
        for counter in ("sv.n_steps", "sv.n_evals", "ex.n_steps", "ex.n_evals"):
            assert f"m.st.{counter} = {limit}: accepted: DoStep answered 0 and 0, rollback " \
                f"ok, after the steps {limit}" in lines
        assert any(x.startswith(f"m.st.work = {limit}: refused") for x in lines)
