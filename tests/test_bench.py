"""torus_fmu.bench's reference slaves (the floors the speed ratios are measured against)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from torus_fmu.bench import build_empty_slave
from torus_fmu.fmi_driver import Slave


@pytest.fixture(scope="module")
def empty_fmu(tmp_path_factory) -> Path:
    return build_empty_slave(tmp_path_factory.mktemp("empty"))


def test_the_empty_slave_is_a_floor_with_the_exit_time_fix(empty_fmu):
    """The empty slave steps (a doStep that does nothing) and its binary got the exit-time
    fix of torus_fmu.fmu.pythonfmu_compat when it was instantiated."""
    s = Slave(empty_fmu, "floor", logging=False)
    try:
        s.initialize()
        s.run(10, 1e-3, lambda k: (1.0, 2.0), ("tau_drive", "tau_steer"), ("phi",))
        assert s.time == pytest.approx(1e-2)
        compat = sys.modules["pythonfmu_compat"]
        binary = next((Path(s.slave.unzipDirectory) / "binaries" / "linux64").glob("*.so"))
        st = binary.stat()
        assert (st.st_dev, st.st_ino) in compat._EXIT_FIXED
    finally:
        s.close()


def test_one_section_runs_alone_and_judges_only_its_targets(built_fmus, tmp_path):
    """`torus-fmu bench --only SECTION`: that section, and the targets it can judge."""
    from torus_fmu import bench

    dist = Path(built_fmus["RollingTorus"].fmu).parent
    lines: list[str] = []
    res = bench.run_benchmarks("tiny", dist, report=lines.append, only=["stability_chart"])
    assert set(res) == {"size", "python", "stability_chart", "targets"}
    assert set(res["targets"]) == {"stability_chart_under_5s"}
    assert lines[0] == "[stability_chart] the stability chart of Fig. 3"
    with pytest.raises(ValueError, match="unknown section"):
        bench.run_benchmarks("tiny", dist, only=["warp"])
