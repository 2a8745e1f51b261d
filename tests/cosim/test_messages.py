"""FMU log messages captured and filtered; how a run ended, in words (fmpy as users drive it)."""

from __future__ import annotations

import pytest
from fmpy import simulate_fmu

from torus_fmu.cosim.messages import EXIT_STATUS, MessageLog, run_end


def test_filter_keeps_errors_warnings_events_once_and_echoes_them():
    seen = []
    log = MessageLog(echo=seen.append)
    log.add("T", 0, "logEvents", "initialized at t = 0.0 s")        # chatter
    log.add("T", 1, "logStatusWarning", "reference clamped")
    log.add("T", 2, "logEvents", "the wheel fell over at t = 0.5 s")
    log.add("T", 2, "logStatusDiscard", "the wheel fell over at t = 0.5 s")  # same, 2nd category
    assert [m.text for m in log.important()] == ["reference clamped",
                                                 "the wheel fell over at t = 0.5 s"]
    assert seen == ["T: [WARNING] reference clamped",
                    "T: [DISCARD] the wheel fell over at t = 0.5 s"]
    assert log.events()[0].time == 0.5 and log.errors() == []
    verbose = MessageLog(echo=seen.append, verbose=True)
    verbose.add("T", 0, "logEvents", "initialized")
    assert seen[-1] == "T: [OK] initialized"


def test_run_end_words():
    log = MessageLog()
    assert run_end(log, 5.0, 5.0).sentence == "completed: reached the stop time 5 s"
    log.add("T", 2, "logEvents", "the wheel leaves the road at t = 1.25 s")
    end = run_end(log, 1.2, 5.0)
    assert end.status == "ended_early" and end.end_time == 1.25 and end.exit_status == 3
    assert end.sentence.startswith("ended early at t = 1.25 s (stop time 5 s): T: the wheel")
    silent = run_end(MessageLog(), 1.0, 5.0)
    assert silent.status == "ended_early" and "without a message" in silent.cause
    bad = MessageLog().add_lines(["torus: [ERROR] fmi2SetReal: m = -1.0 refused",
                                  "torus: [ERROR] fmi2ExitInitializationMode: invalid "
                                  "configuration, the FMU will not step: m: value -1.0 "
                                  "must be > 0"])
    end = run_end(bad, 0.0, 5.0)
    assert end.status == "failed" and end.exit_status == EXIT_STATUS["failed"] == 2
    assert end.cause.endswith("m: value -1.0 must be > 0")


@pytest.fixture(scope="module")
def torus_fmu_path(built_fmus):
    return str(built_fmus["RollingTorus"].fmu)


@pytest.mark.parametrize("start, reason", [
    ({"m": -14.7}, "m: value -14.7 must be > 0"),
    ({"phi_start": 1.5}, "initial roll angle |phi_start| = 1.5 rad is at or beyond phi_max"),
    ({"tolerance": -1.0}, "tolerance: value -1.0 must be in [1e-14, 1)"),
    ({"r": -0.2}, "r: value -0.2 must be >= 0"),
])
def test_plain_fmpy_script_sees_why_the_set_up_was_refused(torus_fmu_path, start, reason):
    """The recipe of docs/behaviour.md: logging on plus a logger; the reason comes out."""
    log = MessageLog()
    res = simulate_fmu(torus_fmu_path, stop_time=1.0, output_interval=0.01,
                       start_values=start, debug_logging=True, logger=log.logger)
    end = run_end(log, float(res["time"][-1]), 1.0)
    assert end.status == "failed" and reason in end.cause


def test_plain_fmpy_script_sees_a_nan_input(torus_fmu_path):
    import numpy as np

    u = np.array([(0.0, np.nan, 0.0), (1.0, np.nan, 0.0)],
                 dtype=[("time", float), ("tau_drive", float), ("tau_steer", float)])
    log = MessageLog()
    res = simulate_fmu(torus_fmu_path, stop_time=1.0, output_interval=0.01, input=u,
                       debug_logging=True, logger=log.logger)
    end = run_end(log, float(res["time"][-1]), 1.0)
    assert end.status == "failed" and "tau_drive" in end.cause and "not finite" in end.cause


def test_plain_fmpy_script_sees_the_fall_and_its_time(torus_fmu_path):
    from torus_fmu.cosim.results import end_row_at

    log = MessageLog()
    res = simulate_fmu(torus_fmu_path, stop_time=3.0, output_interval=0.01,
                       start_values={"theta_dot_start": -1.0, "phi_start": 0.05},
                       debug_logging=True, logger=log.logger)
    assert res["time"][-1] == res["time"][-2]  # fmpy's relabelled last row
    end = run_end(log, float(res["time"][-1]), 3.0)
    assert end.status == "ended_early" and "fell over" in end.cause
    assert end.end_time == pytest.approx(0.97944, abs=1e-5)
    fixed = end_row_at(res, end.end_time)
    assert fixed["time"][-1] == end.end_time and abs(fixed["phi"][-1]) == pytest.approx(1.2)
