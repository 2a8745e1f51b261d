"""The ``torus-fmu`` command as a user runs it: help, errors, build/validate/simulate/...

Runs the console entry point in a subprocess (``python -m torus_fmu.apps.cli.main``, the same
function the installed ``torus-fmu`` script calls) from a scratch working directory.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.core.defaults import PHI_MAX

SUBCOMMANDS = ("build", "validate", "simulate", "scenario", "stability", "demo", "bench",
               "sweep", "plan")


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torus_fmu.apps.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A scratch folder with both FMUs built by ``torus-fmu build``."""
    d = tmp_path_factory.mktemp("cli")
    res = cli("build", "--dist", "dist", cwd=d)
    assert res.returncode == 0, res.stderr
    return d


def test_help_lists_every_subcommand(tmp_path):
    res = cli("--help", cwd=tmp_path)
    assert res.returncode == 0
    for name in SUBCOMMANDS:
        assert name in res.stdout


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_each_subcommand_has_help(tmp_path, name):
    res = cli(name, "--help", cwd=tmp_path)
    assert res.returncode == 0
    assert f"torus-fmu {name}" in res.stdout


def test_build_writes_both_fmus_and_validate_finds_no_problems(work):
    assert (work / "dist" / "RollingTorus.fmu").is_file()
    assert (work / "dist" / "SteeringController.fmu").is_file()
    res = cli("validate", "--dist", "dist", cwd=work)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.count("No problems found") == 2


@pytest.mark.parametrize("args, message", [
    (("simulate", "--start", "phi_start=abc"), "is not a number"),
    (("simulate", "--start", "phi"), "NAME=VALUE"),
    (("simulate", "--start", "nosuch=1"), "no such variable"),
    (("simulate", "--start", "tau_drive=1"), "is an input"),
    (("simulate", "--input", "phi=1"), "not an input"),
    (("simulate", "--input", "tau_drive=nan"), "must be finite"),
    (("simulate", "--input-csv", "missing.csv"), "does not exist"),
    (("scenario", "nosuch"), "unknown scenario"),
    (("validate", "missing.fmu"), "does not exist"),
    # the failure cases of the "failures speak" requirement: one line, exit status 2
    (("simulate", "--start", "speed=5"), "speed is a calculated output"),
    (("simulate", "--start", "m=5deg"), "m is in kg, so 'deg' does not apply"),
    (("simulate", "--start", "phi_start=5deg/s"),
     "phi_start is in rad, so 'deg/s' does not apply"),
    (("simulate", "--input", "tau_drive=1deg"), "tau_drive is in N.m"),
    (("simulate", "--output", "foo"), "--output foo: no such variable"),
    (("stability", "--n-speeds", "0"), "must be at least 2"),
    (("stability", "--n-speeds", "-3"), "must be at least 2"),
    # what a newcomer tripped on (issue 26): old-style state names are refused as fmpy
    # refuses them, with the parameter to use; a name given twice; a Real given a Boolean
    (("simulate", "--start", "phi=0.1"),
     "--start phi: phi is a calculated output; its initial value is the parameter "
     "phi_start: write --start phi_start=0.1"),
    (("simulate", "--start", "theta_dot=-12"), "write --start theta_dot_start=-12"),
    (("simulate", "--start", "phi=0.1", "--start", "phi_start=0.2"), "write --start phi_start"),
    (("simulate", "--start", "phi_start=0.1", "--start", "phi_start=0.2"),
     "--start phi_start is given twice ('phi_start=0.1' and 'phi_start=0.2')"),
    (("simulate", "--start", "=1"), "--start '=1' has no name before '='"),
    (("simulate", "--start", "phi_start=true"), "phi_start is a Real: give a number"),
    (("simulate", "--start", "slip_ends_run=maybe"),
     "slip_ends_run is a Boolean: give true or false"),
    (("simulate", "--input", "tau_drive=true"), "tau_drive is a Real"),
    # argparse's own errors: one line, not the usage block
    (("simulate", "--stop-time", "-1"), "argument --stop-time: -1 must be a positive number"),
    (("simulate", "--step", "0"), "argument --step: 0 must be a positive number"),
    (("simulate", "--start", "phi_start", "0.1"),
     "argument --start: 'phi_start' is not NAME=VALUE: write it as one word, "
     "--start phi_start=VALUE"),
    (("scenario", "lean_manoeuvre", "--bogus", "1"), "unrecognized arguments: --bogus 1"),
    (("sweep", "nosuch"), "argument NAME: invalid choice: 'nosuch'"),
    (("animate", "x.csv", "--param", "r", "0.3"), "write it as one word, --param r=VALUE"),
])
def test_bad_arguments_give_a_clear_error(work, args, message):
    res = cli(*args, cwd=work)
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1  # one line, no usage block


def test_validate_refuses_a_file_that_is_not_an_fmu(work):
    (work / "bad.fmu").write_text("not a zip archive")
    res = cli("validate", "bad.fmu", cwd=work)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == "torus-fmu validate: error: bad.fmu is not an FMU " \
        "(an FMU is a zip archive)"


def test_scenario_before_any_build_says_how_to_build(tmp_path):
    res = cli("scenario", "free_rolling", cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "torus-fmu build" in res.stderr and "RollingTorus.fmu" in res.stderr


def test_version(tmp_path):
    from torus_fmu import __version__

    res = cli("--version", cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.strip() == f"torus-fmu {__version__}"


@pytest.mark.parametrize("start, reason", [
    ("m=-1", "m: value -1.0 must be > 0"),
    ("phi_start=1.5", "initial roll angle |phi_start| = 1.5 rad is at or beyond phi_max = "
     f"{PHI_MAX!r} rad"),
    ("tolerance=-1", "tolerance: value -1.0 must be in [1e-14, 1)"),
    ("r=-0.2", "r: value -0.2 must be >= 0"),
])
def test_invalid_set_up_is_said_and_exits_2(work, start, reason):
    """The FMU refuses the set-up (it logs why at initialization): nothing is simulated."""
    res = cli("simulate", "--start", start, "--stop-time", "1", "--out", "bad", cwd=work)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("torus-fmu simulate: error: invalid set-up, nothing was simulated")
    assert reason in last
    assert not (work / "bad" / "RollingTorus_simulate.csv").exists()


def test_a_fall_is_said_with_cause_and_time_and_exits_3(work):
    from torus_fmu.cosim.results import read_result

    res = cli("simulate", "--start", "theta_dot_start=-1", "--start", "phi_start=0.05",
              "--stop-time", "3", "--out", "fall", cwd=work)
    assert res.returncode == 3, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert "ended early at t = 0.979437 s (stop time 3 s)" in last
    assert "the wheel fell over" in last
    data, meta = read_result(work / "fall" / "RollingTorus_simulate.csv")
    t = data["time"]
    # the last row carries the time its values belong to, once: the fall at phi_max
    assert t[-1] == pytest.approx(0.97944, abs=1e-5) and t[-2] == pytest.approx(0.97)
    assert np.all(np.diff(t) > 0.0)
    assert abs(data["phi"][-1]) == pytest.approx(1.2, abs=1e-9)
    assert meta["status"] == "ended_early" and meta["end_time"] == t[-1]
    assert "fell over" in meta["message"] and meta["units"]["phi"] == "rad"


def test_deg_per_s_converts_on_an_angular_rate(work):
    res = cli("simulate", "--start", "theta_dot_start=-600deg/s", "--stop-time", "0.1",
              "--out", "degs", cwd=work)
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(work / "degs" / "RollingTorus_simulate.csv", delimiter=",",
                         names=True)
    assert data["theta_dot"][0] == pytest.approx(-600.0 * math.pi / 180.0, rel=1e-15)


def test_argparse_rejects_non_positive_step(work):
    res = cli("simulate", "--step", "-1", cwd=work)
    assert res.returncode == 2
    assert "must be a positive number" in res.stderr


def test_missing_fmus_point_to_build(tmp_path):
    res = cli("simulate", cwd=tmp_path)
    assert res.returncode == 2
    assert "torus-fmu build" in res.stderr


def test_simulate_with_start_values_and_constant_input(work):
    res = cli("simulate", "--dist", "dist", "--stop-time", "1", "--step", "0.01",
              "--start", "phi_start=5deg", "--start", "theta_dot_start=-12",
              "--input", "tau_drive=-0.5",
              "--out", "sim1", cwd=work)
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(work / "sim1" / "RollingTorus_simulate.csv", delimiter=",",
                         names=True)
    assert data["time"][-1] == pytest.approx(1.0)
    assert data["phi"][0] == pytest.approx(math.radians(5.0), rel=1e-12)
    assert data["theta_dot"][0] == -12.0
    # a negative drive torque (about the axle) accelerates forward rolling: power > 0
    assert np.all(data["power"] > 0.0)
    assert data["speed"][-1] > data["speed"][0]
    assert (work / "sim1" / "RollingTorus_simulate.png").stat().st_size > 10_000


def test_simulate_with_tabulated_input(work):
    table = work / "inputs.csv"
    table.write_text("time,tau_steer\n0,0\n0.5,0\n0.5,0.2\n1,0.2\n")
    res = cli("simulate", "--dist", "dist", "--stop-time", "1", "--step", "0.01",
              "--input-csv", str(table), "--out", "sim2", cwd=work)
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(work / "sim2" / "RollingTorus_simulate.csv", delimiter=",",
                         names=True)
    # the steer torque acts only after 0.5 s: no yaw before, yaw after
    before = data["time"] < 0.5
    assert np.max(np.abs(data["psi_dot"][before])) < 1e-12
    assert np.max(np.abs(data["psi_dot"][~before])) > 1e-3


def test_scenario_list(tmp_path):
    res = cli("scenario", "--list", cwd=tmp_path)
    assert res.returncode == 0
    lines = res.stdout.splitlines()
    assert [ln.split()[0] for ln in lines] == ["free_rolling", "steady_turns",
                                                "stabilized_turn", "lean_manoeuvre",
                                                "acceleration"]
    assert all(len(ln.split()) > 4 for ln in lines)  # each with a one-line description


def test_stability_writes_csv_and_png(tmp_path):
    res = cli("stability", "--out", "chart", "--n-speeds", "40", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    csv = tmp_path / "chart" / "stability_chart.csv"
    assert csv.is_file() and (tmp_path / "chart" / "stability_chart.png").is_file()
    header = csv.read_text().splitlines()[0]
    assert header.split(",")[:3] == ["phi_deg", "branch", "theta_dot_deg_s"]


def test_bench_smoke_tiny(work):
    """The benchmark runs end to end at its tiny size (smoke test: nothing timed here)."""
    res = cli("bench", "--size", "tiny", "--dist", "dist", "--out", "bench", cwd=work,
              timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "MISSED" not in res.stdout and "smoke run" in res.stdout
    out = json.loads((work / "bench" / "bench_tiny.json").read_text())
    for section in ("floor", "controller", "physics", "accuracy", "coupled", "scaling",
                    "stability_chart", "sweep"):
        assert section in out
    assert out["floor"]["empty_us_per_step"] > 0.0
    assert out["coupled"]["empty_twins_us_per_step"] > 0.0
    assert set(out["targets"]) == {
        "doStep_1ms_at_most_1.5x_empty", "doStep_1ms_changing_inputs_at_most_2x_empty",
        "controller_doStep_1ms_at_most_1.5x_empty_twin",
        "cost_per_sim_s_100ms_at_most_1/20_of_1ms", "coupled_at_least_20x_real_time",
        "coupled_step_at_most_2.5x_empty_twins", "stability_chart_under_5s",
        "sweep_2_workers_at_least_1.7x_1_worker", "sweep_overhead_per_case_under_5%",
        "fig3_by_simulation_under_10_min",
        # the native FMUs' rows (torus_fmu.apps.bench.native_speed)
        "native_doStep_1ms_at_most_1.5x_trivial_native",
        "native_at_least_5x_cheaper_than_pythonfmu_inputs_changing",
        "c_host_closed_loop_under_1%_of_real_time",
        # --native sweeps (torus_fmu.apps.bench.sweep_rates)
        "sweep_native_case_at_most_3ms_cpu_all_included",
        "sweep_native_overhead_outside_cases_under_5%",
        "sweep_native_2_workers_at_least_1.8x_1_worker", "sweep_native_1e5_cases_under_10_min",
        "sweep_memory_growth_under_5MB_per_1000_cases"}


def test_demo_builds_validates_and_runs_the_flagship(tmp_path):
    """`torus-fmu demo` as the README's first command runs it, in a scratch folder."""
    res = cli("demo", "--dist", "dist", "--out", "results", cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert res.stdout.count("No problems found") == 2
    for name in ("stabilized_turn.csv", "stabilized_turn.png", "stabilized_turn.ssp",
                 "stability_chart.png"):
        assert (tmp_path / "results" / name).stat().st_size > 1000, name
    assert "settles into 0.2 deg" in res.stdout + res.stderr


def test_scenario_options_reach_the_scenario(work):
    """Start values, step and duration through ``torus-fmu scenario NAME ...``."""
    from torus_fmu.cosim.results import read_result

    res = cli("scenario", "free_rolling", "--dist", "dist", "--out", "sc", "--duration", "1",
              "--step", "0.02", "--phi0", "10", "--theta-dot0", "-8", cwd=work)
    assert res.returncode == 0, res.stderr
    data, meta = read_result(work / "sc" / "free_rolling.csv")
    assert np.allclose(np.diff(data["time"]), 0.02) and data["time"][-1] == pytest.approx(1.0)
    assert meta["start_values"]["torus"]["phi_start"] == pytest.approx(math.radians(10.0))
    assert meta["start_values"]["torus"]["theta_dot_start"] == -8.0
    assert meta["status"] == "completed" and meta["units"]["torus.phi"] == "rad"
    # the scenario says what it wrote, one path a line
    assert str(Path("sc") / "free_rolling.csv") in res.stdout.splitlines()
    assert str(Path("sc") / "free_rolling.png") in res.stdout.splitlines()


def test_a_scenario_run_that_falls_is_said_and_exits_3(work):
    res = cli("scenario", "free_rolling", "--dist", "dist", "--out", "scfall", "--duration",
              "3", "--phi0", "40", "--theta-dot0", "-1", cwd=work)
    assert res.returncode == 3, res.stderr
    assert "[free_rolling] the run ended early at t = " in res.stdout
    assert "the wheel fell over" in res.stdout


def test_a_boolean_parameter_takes_true_and_false(work):
    """The FMU's own advice (`slip_ends_run = true ends the run instead`) works as written:
    with it, a start that slips is refused instead of warned about."""
    args = ("simulate", "--stop-time", "1", "--start", "mu_road=0.05",
            "--start", "phi_start=0.3")
    warned = cli(*args, "--start", "slip_ends_run=false", "--out", "slip0", cwd=work)
    assert warned.returncode == 0, warned.stderr
    assert "slip_ends_run = true ends the run instead" in warned.stderr
    ended = cli(*args, "--start", "slip_ends_run=true", "--out", "slip1", cwd=work)
    assert ended.returncode == 2, ended.stderr
    assert ended.stderr.strip().splitlines()[-1].endswith("and slip_ends_run is set")


def test_a_first_step_that_fails_is_not_called_an_invalid_set_up(work):
    res = cli("simulate", "--stop-time", "1", "--input", "tau_drive=1e30", "--out", "huge",
              cwd=work)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("torus-fmu simulate: error: the first step failed (from t = 0 to "
                           "0.01 s), nothing was recorded: fmi2DoStep")
    assert "invalid set-up" not in res.stderr


def test_simulate_help_examples_speed_the_wheel_up(tmp_path):
    """The help's example drive torque is the sign that accelerates forward rolling."""
    res = cli("simulate", "--help", cwd=tmp_path)
    assert "tau_drive=-0.5" in res.stdout and "tau_drive=0.5" not in res.stdout
    for name in ("bench", "sweep"):  # --size says which is the default
        res = cli(name, "--help", cwd=tmp_path)
        assert "full (the default)" in " ".join(res.stdout.split()), name
