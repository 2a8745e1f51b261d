"""Every scenario runs through the FMUs (short durations), writes its CSV (fmpy's format)
and PNG plots, and shows what it is meant to show.

The FMUs come from the session fixture ``built_fmus`` (tests/conftest.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

import scenarios
from torus_fmu.cosim import FMUNotFoundError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def fmu_dir(built_fmus) -> Path:
    if "SteeringController" not in built_fmus:
        pytest.skip("the SteeringController FMU is not built")
    d = built_fmus["RollingTorus"].fmu.parent
    assert (d / "SteeringController.fmu").is_file()
    return d


def check_outputs(summary: dict, out: Path, names: list[str]) -> dict[str, np.ndarray]:
    """The CSVs read back with fmpy and hold ``names``; the PNGs are PNG files."""
    csvs = summary["csv"] if isinstance(summary["csv"], list) else [summary["csv"]]
    data = {}
    for c in csvs:
        p = Path(c)
        assert p.parent == out and p.stat().st_size > 0
        r = read_csv(p)
        assert r.dtype.names[0] == "time" and len(r) > 10
        data[p.stem] = r
    first = data[Path(csvs[0]).stem]
    for n in names:
        assert n in first.dtype.names, n
    for png in summary["png"]:
        p = Path(png)
        assert p.parent == out and p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 10_000
    return data


def test_registry():
    assert tuple(scenarios.SCENARIOS) == scenarios.NAMES
    assert scenarios.FLAGSHIP == "stabilized_turn" and scenarios.FLAGSHIP in scenarios.SCENARIOS
    for name in scenarios.NAMES:
        mod = scenarios.module(name)
        assert callable(mod.run) and callable(mod.main)
    with pytest.raises(KeyError):
        scenarios.module("nonsense")


def test_the_registry_lists_every_scenario_with_a_description():
    """What ``torus-fmu scenario`` sees: the entry point registers the package's scenarios."""
    from torus_fmu.apps import scenario_registry

    reg = scenario_registry.registered()
    assert tuple(reg) == scenarios.NAMES
    assert scenario_registry.flagship().name == scenarios.FLAGSHIP
    for name, sc in reg.items():
        assert sc.module == f"scenarios.{name}" and sc.description and "\n" not in sc.description
    with pytest.raises(scenario_registry.UnknownScenario, match="choose one of"):
        scenario_registry.get("nonsense")


def test_the_library_does_not_import_scenarios():
    """The dependency points one way: scenarios use the library, never the reverse."""
    import ast

    import torus_fmu

    offenders = []
    for py in Path(torus_fmu.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(py.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                    else [])
            offenders += [f"{py.name}: {m}" for m in mods if m.split(".")[0] == "scenarios"]
    assert offenders == []


def test_missing_fmus_give_a_build_hint(tmp_path):
    with pytest.raises(FMUNotFoundError, match="build_fmu.py"):
        scenarios.SCENARIOS["free_rolling"](out_dir=str(tmp_path), fmu_dir=str(tmp_path),
                                            quiet=True)


def test_free_rolling(fmu_dir, tmp_path, capsys):
    s = scenarios.SCENARIOS["free_rolling"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=3.0)
    assert "[free_rolling]" in capsys.readouterr().out
    data = check_outputs(s, tmp_path, ["torus.phi", "torus.psi_dot", "torus.x_contact",
                                       "torus.y_contact", "torus.energy"])
    assert s["status"] == "completed" and s["duration_s"] == pytest.approx(3.0)
    # roll oscillates: several maxima, period as the energy integral predicts
    assert s["n_roll_maxima"] >= 3
    assert s["roll_period_s"] == pytest.approx(s["roll_period_energy_integral_s"], rel=1e-3)
    assert s["roll_max_deg"] - s["roll_min_deg"] > 5.0
    # undriven: energy flat
    assert s["energy_rel_drift"] < 1e-8
    e = data["free_rolling"]["torus.energy"]
    assert np.ptp(e) / e[0] < 1e-8


def test_steady_turns(fmu_dir, tmp_path):
    s = scenarios.SCENARIOS["steady_turns"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=9.0,
                                            quiet=True)
    check_outputs(s, tmp_path, ["torus112.phi_dot", "torus135.phi_dot", "torus200.phi_dot"])
    t112, t135, t200 = s["turn_112"], s["turn_135"], s["turn_200"]
    assert [t112["prediction"], t135["prediction"], t200["prediction"]] == \
        ["stable", "unstable", "stable"]
    # measured from the FMU trajectory, beside the linearization
    assert t112["omega_meas"] == pytest.approx(t112["omega_pred"], rel=2e-3)
    assert t200["omega_meas"] == pytest.approx(t200["omega_pred"], rel=2e-3)
    assert t135["growth_rate_meas"] == pytest.approx(t135["growth_rate_pred"], rel=2e-3)
    assert t135["growth_rate_pred"] > 0.5
    # stable turns stay put
    assert t112["max_roll_dev_deg"] < 1e-3 and t200["max_roll_dev_deg"] < 1e-3


def test_stabilized_turn_open_loop_diverges_closed_loop_holds(fmu_dir, tmp_path):
    s = scenarios.SCENARIOS["stabilized_turn"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=35.0,
                                               engine_duration=1.0, quiet=True)
    check_outputs(s, tmp_path, ["torus.phi", "controller.tau_steer", "controller.tau_drive"])
    assert Path(s["engines"]["ssp"]).is_file()
    for key in ("plus", "minus"):
        ol, cl = s[f"open_loop_{key}"], s[f"closed_loop_{key}"]
        assert ol["max_roll_deviation_deg"] > 5.0
        assert cl["status"] == "completed"
        # issue 5: within 0.2 deg in 5 s and staying there for 30 s
        assert cl["t_end_s"] == pytest.approx(35.0)
        assert cl["settling_time_s"] < 5.0
        assert cl["max_roll_error_after_5s_deg"] <= 0.2
    assert s["open_loop_minus"]["fell"]
    # the same SSP in OSP libcosim and in the master with libcosim's (Jacobi) ordering
    e = s["engines"]
    assert e["libcosim_status"] == "ok" and e["libcosim_rows"] == 200
    assert e["max_abs_diff_libcosim_vs_master_jacobi"]["torus.phi"] < 1e-9


def test_lean_manoeuvre_steps(fmu_dir, tmp_path):
    s = scenarios.SCENARIOS["lean_manoeuvre"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=9.0,
                                              quiet=True)
    check_outputs(s, tmp_path, ["torus.phi", "torus.x", "torus.y", "controller.phi_ref"])
    assert s["status"] == "completed"
    steps = [(st["from_deg"], st["to_deg"]) for st in s["steps"]]
    assert np.allclose(steps, [(0.0, 15.0), (15.0, -15.0)], atol=1e-9)
    for st in s["steps"]:
        assert st["settling_time_2pct_s"] < 2.0
        assert st["overshoot_pct"] < 20.0
    assert s["max_speed_error_rel"] < 0.01


def test_lean_manoeuvre_beyond_the_schedule_is_judged_against_the_clamped_steps(fmu_dir,
                                                                               tmp_path):
    """--amplitude 80: the controller clamps the reference to its scheduled region (30 deg);
    the steps are measured against what it tracks, and say what was asked."""
    s = scenarios.SCENARIOS["lean_manoeuvre"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=6.0,
                                              amplitude=math.radians(80.0), quiet=True)
    (st,) = s["steps"]
    assert st["asked_to_deg"] == pytest.approx(80.0)
    assert st["to_deg"] == pytest.approx(30.0, abs=0.01)
    assert math.isfinite(st["settling_time_2pct_s"]) and st["settling_time_2pct_s"] < 2.0


def test_lean_manoeuvre_slalom(fmu_dir, tmp_path):
    s = scenarios.SCENARIOS["lean_manoeuvre"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=4.0,
                                              pattern="slalom", period=2.0, quiet=True)
    check_outputs(s, tmp_path, ["torus.phi"])
    assert s["status"] == "completed" and math.isfinite(s["max_roll_error_deg"])


def test_acceleration_through_the_unstable_window(fmu_dir, tmp_path):
    s = scenarios.SCENARIOS["acceleration"](out_dir=tmp_path, fmu_dir=fmu_dir, duration=9.0,
                                            ramp_time=5.0, quiet=True)
    check_outputs(s, tmp_path, ["torus.theta_dot", "torus.speed", "controller.speed_ref"])
    lo, hi = s["unstable_window_deg_s"]
    assert lo == pytest.approx(118.0, abs=1.0) and hi == pytest.approx(152.0, abs=1.0)
    pmin, pmax = s["pitch_rate_range_deg_s"]
    assert pmin < lo and pmax > hi  # it went through the window
    assert s["time_in_window_s"] > 1.0
    assert s["max_roll_error_deg"] < 0.5
    assert s["open_loop"]["max_roll_error_deg"] > 2.0


def test_command_line_main(fmu_dir, tmp_path, capsys):
    mod = scenarios.module("free_rolling")
    assert mod.main(["--out", str(tmp_path), "--dist", str(fmu_dir), "--duration", "1"]) == 0
    assert (tmp_path / "free_rolling.csv").is_file()
    assert "energy" in capsys.readouterr().out
