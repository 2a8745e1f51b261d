"""``python -m torus_fmu.cosim FILE.ssp`` (torus_fmu.cosim.__main__)."""

from __future__ import annotations

from fmpy.util import read_csv

from torus_fmu.cosim import write_ssp
from torus_fmu.cosim.__main__ import main
from torus_fmu.cosim.results import read_result

from .loop import H, loop


def test_command_line_writes_each_engine_and_explains_the_differences(loop_fmus, tmp_path,
                                                                     capsys):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0)
    assert main([str(ssp), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    for engine in ("master", "libcosim", "fmpy_ssp"):
        csv = tmp_path / "out" / f"loop_{engine}.csv"
        assert len(read_csv(csv)) >= 20, engine
    # not loop_engines.png: the stabilized_turn scenario writes its own figure by that name
    assert (tmp_path / "out" / "loop_engines_compared.png").stat().st_size > 10_000
    assert not (tmp_path / "out" / "loop_engines.png").exists()
    lines = {ln.split(" vs ")[0]: ln for ln in out.splitlines() if " vs master:" in ln}
    # libcosim: the same algorithm, so round-off, and the reason is given
    assert "agree to round-off" in lines["libcosim"] and "integer nanoseconds" in lines["libcosim"]
    # fmpy.ssp: the zero-started connectors, named as the cause, with where and when
    assert "starts every connector at 0.0" in lines["fmpy.ssp"]
    assert "largest difference" in lines["fmpy.ssp"] and "at t = " in lines["fmpy.ssp"]
    assert "round-off" not in lines["fmpy.ssp"]


def test_command_line_with_chosen_engines(loop_fmus, tmp_path, capsys):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    assert main([str(ssp), "--engines", "master,master-gs"]) == 0
    out = capsys.readouterr().out
    assert "master: completed: reached the stop time 1 s; 10 steps" in out
    assert "Gauss-Seidel steps the units in order" in out
    assert (tmp_path / "loop_master_gs.csv").is_file()
    _, meta = read_result(tmp_path / "loop_master_gs.csv")
    assert meta["status"] == "completed" and meta["parameters"]["ctrl"]["g"] == 2.0


def test_a_run_that_ends_early_says_why_and_exits_3(loop_fmus, tmp_path, capsys):
    # a positive feedback: x grows until the plant's limit discards the step
    units, conns = loop(loop_fmus, g=-5.0, x_max=3.0)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=5.0)
    assert main([str(ssp), "--engines", "master"]) == 3
    out = capsys.readouterr().out
    assert "master: ended early at t = 0.3 s" in out and "returned Discard" in out
    _, meta = read_result(tmp_path / "loop_master.csv")
    assert meta["status"] == "ended_early" and meta["end_time"] < 5.0


def test_bad_arguments_are_one_line_and_exit_2(loop_fmus, tmp_path, capsys):
    assert main([str(tmp_path / "missing.ssp")]) == 2
    assert "no such file" in capsys.readouterr().err
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    assert main([str(ssp), "--engines", "master,warp"]) == 2
    assert "unknown engine(s) warp" in capsys.readouterr().err
