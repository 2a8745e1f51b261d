"""torus_fmu.apps.bench.suite's reference slaves (the floors the speed ratios are measured
against)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from torus_fmu.apps.bench.suite import build_empty_slave
from torus_fmu.cosim.fmi_driver import Slave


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
    from torus_fmu.apps.bench import suite as bench

    dist = Path(built_fmus["RollingTorus"].fmu).parent
    lines: list[str] = []
    res = bench.run_benchmarks("tiny", dist, report=lines.append, only=["stability_chart"])
    assert set(res) == {"size", "python", "stability_chart", "targets"}
    assert set(res["targets"]) == {"stability_chart_under_5s"}
    assert lines[0] == "[stability_chart] the stability chart of Fig. 3"
    with pytest.raises(ValueError, match="unknown section"):
        bench.run_benchmarks("tiny", dist, only=["warp"])


def test_the_cpython_floor_rows_are_measurements_not_missed_targets():
    """`bench --size full`'s verdicts: MISSED only for what a change can fix; the pythonfmu
    rows the CPython floor rules out as what they measure, beside their target."""
    from torus_fmu.apps.bench.suite import AGAINST_FLOOR, target_lines, targets

    results = {"size": "full",
               "floor": {"ratio_1ms_to_empty": 2.14, "ratio_1ms_changing_to_empty": 4.34,
                         "cost_per_sim_s_100ms_over_1ms": 1 / 13.2},
               "controller": {"ratio_to_empty_twin": 1.49},
               "coupled": {"faster_than_real_time": 12.8, "ratio_to_empty_twins": 3.78},
               "stability_chart": {"wall_s": 9.0}}
    results["targets"] = targets(results, "full")
    lines = target_lines(results)
    assert set(AGAINST_FLOOR) <= set(results["targets"])
    missed = [ln for ln in lines if "MISSED" in ln]
    assert missed == ["  MISSED stability_chart_under_5s"]
    text = "\n".join(lines)
    assert "measured against the CPython floor" in text
    assert "  above  2.14x the empty slave (target doStep_1ms_at_most_1.5x_empty)" in lines
    assert "  above  1/13.2 of 1 ms (target cost_per_sim_s_100ms_at_most_1/20_of_1ms)" in lines
    assert "  met    1.49x its empty twin (target controller_doStep_1ms_at_most_1.5x_" \
        "empty_twin)" in lines
    assert "  above  12.8x real time (target coupled_at_least_20x_real_time)" in lines


def test_the_browser_skip_says_how_to_get_chromium_driver(monkeypatch, tmp_path):
    import sys

    from torus_fmu.apps.viewer import browser

    monkeypatch.setenv("TORUS_CHROMIUM", sys.executable)  # a file: chromium "is there"
    monkeypatch.setenv("TORUS_CHROMEDRIVER", str(tmp_path / "nothing"))
    why = browser.missing()
    assert why is not None and "apt-get install chromium-driver" in why
    assert "TORUS_CHROMEDRIVER" in why


def test_the_plan_section_times_both_models_on_the_same_nlp(built_fmus):
    """`torus-fmu bench --only plan` (tiny: N = 20, one turn): both solves converge to the
    same cost (the same NLP through the FMU and the symbolic model), the times and where
    they go are reported, no target is judged at this size."""
    pytest.importorskip("casadi", reason="the 'plan' extra: pip install -e '.[plan]'")
    from torus_fmu.apps.bench import suite as bench
    from torus_fmu.native.make import compiler

    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    dist = Path(built_fmus["RollingTorus"].fmu).parent
    lines: list[str] = []
    res = bench.run_benchmarks("tiny", dist, report=lines.append, only=["plan"])
    p = res["plan"]
    assert p["intervals"] == 20 and p["hessian"] == "limited-memory"
    for side in ("fmu", "symbolic"):
        assert p[side]["status"] == "Solve_Succeeded"
        assert p[side]["cpu_s"] > 0.0 and p[side]["parts_s"]["nlp_jac_g"] > 0.0
    assert p["cost_relative_difference"] < 1e-9
    assert p["ratio_fmu_to_symbolic"] == p["fmu"]["wall_s"] / p["symbolic"]["wall_s"]
    assert res["targets"] == {}
    assert any("FMU / symbolic" in line for line in lines)
