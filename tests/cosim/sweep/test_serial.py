"""Sweeps run serially in this process: failures recorded, FMUs reused, built-ins, CLI."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from torus_fmu.cosim.sweep import Sweep, grid, run_sweep
from torus_fmu.cosim.sweep.runtime import FMUSet, env_for
from torus_fmu.cosim.sweep.studies import make_sweep, turn_recovery


def flaky(case, env):
    """Raises for odd cases, else runs a short closed loop."""
    if case["i"] % 2:
        raise ZeroDivisionError(f"case {case['i']} is odd")
    return turn_recovery({"roll_kick_deg": float(case["i"])}, env, duration=0.5)


def test_an_exception_is_a_recorded_failure_and_the_sweep_goes_on(fmu_dir, tmp_path):
    run = run_sweep(Sweep("flaky", grid(i=[0, 1, 2, 3]), flaky), tmp_path, serial=True,
                    fmu_dir=fmu_dir, progress=False)
    t = run.table
    assert run.complete and run.n_failed == 2
    assert list(t["status"]) == ["ok", "failed", "ok", "failed"]
    assert t["message"].iloc[1].startswith("ZeroDivisionError: case 1 is odd (at test_serial.py")
    assert math.isnan(t["settling_time_s"].iloc[1]) and t["t_end_s"].iloc[0] == 0.5


def test_a_fall_is_a_result(fmu_dir, tmp_path):
    run = run_sweep(Sweep("fall", [{"roll_kick_deg": 60.0}],
                          lambda c, e: turn_recovery(c, e, duration=3.0)),
                    tmp_path, serial=True, fmu_dir=fmu_dir, progress=False, plot=False)
    row = run.table.iloc[0]
    assert row["status"] == "ok" and bool(row["fell"]) and row["t_end_s"] < 3.0
    assert row["settling_time_s"] == math.inf and not row["recovered"]


def test_each_process_loads_the_fmus_once_and_resets_the_instances(fmu_dir):
    fmus = FMUSet.from_dir(fmu_dir, ("RollingTorus", "SteeringController"))
    env = env_for(fmus)
    assert env_for(fmus) is env
    first = turn_recovery({"roll_kick_deg": 2.0}, env, duration=0.5)
    master = next(iter(env._masters.values()))
    kept = dict(master._kept)
    assert set(kept) == {"torus", "controller"}
    turn_recovery({"roll_kick_deg": -3.0}, env, duration=0.5)
    again = turn_recovery({"roll_kick_deg": 2.0}, env, duration=0.5)
    assert len(env._masters) == 1 and all(master._kept[k] is v for k, v in kept.items())
    assert again == first                      # reset leaves nothing of the previous case


def test_unknown_inputs_fail_loudly(fmu_dir):
    env = env_for(FMUSet.from_dir(fmu_dir, ("RollingTorus", "SteeringController")))
    with pytest.raises(KeyError, match="roll_kik_deg"):
        turn_recovery({"roll_kik_deg": 1.0}, env)


def test_fig3_tiny_measures_the_linearized_frequencies(fmu_dir, tmp_path):
    run = run_sweep(make_sweep("fig3-by-simulation", "tiny"), tmp_path, serial=True,
                    fmu_dir=fmu_dir, progress=False)
    t = run.table
    assert run.complete and (t["status"] == "ok").all() and len(t) >= 3
    green = t[t["branch"] == "green"].set_index("speed_deg_s")
    # 112 and 200 deg/s stable, 135 deg/s unstable (paper, Fig. 3) -- to 1e-4 relative
    assert green.loc[112.0, "measured_signed_frequency"] > 0
    assert green.loc[135.0, "measured_signed_frequency"] < 0
    assert (t["rel_difference"] < 1e-4).all(), t[["speed_deg_s", "branch", "rel_difference"]]
    assert (tmp_path / "fig3-by-simulation.png").is_file()


def test_cli_native_without_native_fmus_is_a_clear_error(fmu_dir, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", "sweep", "basin",
                           "--size",
                           "tiny", "--native", "--dist", str(tmp_path), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "native" in proc.stderr and "Traceback" not in proc.stderr
