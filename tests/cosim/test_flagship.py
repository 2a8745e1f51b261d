"""The flagship SSP (the stabilized unstable turn) run unchanged in every engine.

The system the flagship scenario writes -- RollingTorus + SteeringController at the
unstable turn of 18 deg and 135 deg/s with a 1 deg roll kick -- must hold the turn within
0.2 deg after 5 s, without a fall, with nothing set by hand: in OSP libcosim's own SSP
loader (libcosimpy ``CosimExecution.from_ssp_file``), in the project's master, in
``fmpy.ssp.simulation.simulate_ssp`` called as docs/cosim.md shows, and in libcosim's C
library driven from a C program (``ssp_host.c``, no Python in the process).

Each test also reproduces what used to go wrong (initial conditions that SSP tools
cannot set, fmpy's defaults, a silent comparison, a one-way connection).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.cosim import (
    Master,
    Unit,
    compare_results,
    read_ssp,
    run_ssp_master,
    validate_ssp,
    write_ssp,
)
from torus_fmu.cosim.results import read_result

pytest.importorskip("libcosimpy")

ROOT = Path(__file__).resolve().parents[2]
PHI = math.radians(18.0)
BAND_DEG = 0.2
STOP = 6.0


@pytest.fixture(scope="module")
def flagship(built_fmus, tmp_path_factory) -> Path:
    """The flagship SSP as the scenario writes it (6 s instead of 35 s)."""
    if "SteeringController" not in built_fmus:
        pytest.skip("the SteeringController FMU is not built")
    from scenarios.stabilized_turn import write_flagship_ssp

    fmu_dir = built_fmus["RollingTorus"].fmu.parent
    return write_flagship_ssp(tmp_path_factory.mktemp("flagship") / "stabilized_turn.ssp",
                              fmu_dir, stop_time=STOP)


def roll_error_after_5s_deg(t: np.ndarray, phi: np.ndarray) -> float:
    """Largest |phi - 18 deg| from 5 s on (deg)."""
    sel = t >= 5.0 - 1e-9
    assert sel.sum() >= 100 and t[-1] >= STOP - 1e-6
    return float(np.degrees(np.max(np.abs(phi[sel] - PHI))))


def test_the_flagship_ssp_is_standard_and_self_contained(flagship):
    assert validate_ssp(flagship) == []
    names = set(zipfile.ZipFile(flagship).namelist())
    assert {"SystemStructure.ssd", "resources/RollingTorus.fmu",
            "resources/SteeringController.fmu", "resources/torus.ssv",
            "resources/controller.ssv", "resources/StabilizedTurn.ssv"} <= names
    c = read_ssp(flagship, flagship.parent / "x")
    assert (c.start_time, c.stop_time, c.step_size) == (0.0, STOP, 0.005)
    torus = next(u for u in c.units if u.name == "torus").start_values
    # the initial state as parameters (the only kind SSP tools set), the kick included
    assert torus["phi_start"] == pytest.approx(PHI + math.radians(1.0), abs=1e-15)
    assert {"theta_dot_start", "psi_dot_start"} <= set(torus)
    assert not {"phi", "theta_dot", "psi_dot"} & set(torus)


def test_one_scenario_one_parameter_set_name(flagship):
    """Every .ssv of the scenario's SSP is a ParameterSet named after the scenario, so an
    engine that applies component sets by one name per run (and ignores system-level
    bindings, the OSP convention) applies all of them when given that name: the component
    sets alone hold the run (the master reading the SSP that way holds the turn, step for
    step as with every binding). Under another name (the old per-component ones) nothing
    applies and the wheel, at the defaults, never reaches the turn."""
    from torus_fmu.cosim.ssp import parameter_set_names

    assert set(parameter_set_names(flagship).values()) == {"StabilizedTurn"}
    assert len(parameter_set_names(flagship)) == 3
    full = run_ssp_master(flagship, record=["torus.phi"])
    named = run_ssp_master(flagship, record=["torus.phi"], parameter_set="StabilizedTurn")
    assert named.ok and roll_error_after_5s_deg(named.time, named["torus.phi"]) < BAND_DEG
    np.testing.assert_array_equal(named["torus.phi"], full["torus.phi"])
    from torus_fmu.cosim.master import UnconnectedInputWarning

    with pytest.warns(UnconnectedInputWarning, match="controller.phi_ref"):
        other = run_ssp_master(flagship, stop_time=0.5, record=["torus.phi"],
                               parameter_set="torus")
    assert abs(other["torus.phi"][0]) < 1e-12


def test_libcosim_own_loader_holds_the_turn(flagship, capfd):
    """libcosimpy's ``from_ssp_file`` with nothing but the path: the step from the SSP's
    algorithm annotation, the parameter sets applied by libcosim itself. It used to warn
    'Non-input causality for variable torus:phi', drop the initial state and let the
    wheel fall at about 0.75 s."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(flagship))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    phi_ref = next(v.reference for v in execution.slave_variables(index["torus"])
                   if v.name.decode() == "phi")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    t, phi = [], []
    for k in range(int(round(STOP / 0.005))):
        assert execution.step(1), f"libcosim step {k + 1} failed"
        t.append(execution.status().current_time * 1e-9)
        phi.append(observer.last_real_values(index["torus"], [phi_ref])[0])
    log_output_level(CosimLogLevel.ERROR)
    err = capfd.readouterr()
    assert "Non-input causality" not in err.out + err.err
    assert phi[0] == pytest.approx(PHI + math.radians(1.0), abs=math.radians(0.1))
    assert roll_error_after_5s_deg(np.array(t), np.array(phi)) < BAND_DEG


def test_master_holds_the_turn_and_agrees_with_libcosim(flagship):
    from torus_fmu.cosim import run_ssp_libcosim

    master = run_ssp_master(flagship)           # Jacobi, the SSP's own experiment
    cosim = run_ssp_libcosim(flagship)
    assert master.ok and cosim.ok
    assert roll_error_after_5s_deg(master.time, master["torus.phi"]) < BAND_DEG
    d = compare_results(master, cosim)
    assert d["_rows"] == round(STOP / 0.005)
    assert d["torus.phi"] < 1e-9 and d["controller.tau_steer"] < 1e-6
    # no connector starts at a wrong zero: at t = 0 the controller sees the torus outputs
    # (speed is computed by the torus in initialization mode) and its torques act
    row0 = {n: master[n][0] for n in master.names}
    assert row0["time"] == 0.0
    for n in ("phi", "phi_dot", "theta_dot", "psi_dot", "speed"):
        assert row0[f"controller.{n}"] == row0[f"torus.{n}"]
    assert row0["torus.speed"] > 0.5
    assert row0["torus.tau_steer"] == row0["controller.tau_steer"] != 0.0


def test_fmpy_simulate_ssp_called_as_the_docs_show(flagship, monkeypatch, docs_block):
    """The co-simulation page's fmpy recipe, run verbatim on the flagship SSP: the
    experiment and the system's parameter set come from the SSP. Called as a user first
    would (no arguments), simulate_ssp runs 1 s at 10 ms with the FMUs' defaults: no turn
    at all."""
    import fmpy.ssp

    assert not hasattr(fmpy.ssp, "simulate_ssp")   # the function lives in .simulation
    from fmpy.ssp.simulation import simulate_ssp

    bare = simulate_ssp(str(flagship))
    assert len(bare) == 100 and abs(bare["torus.phi"][-1]) < math.radians(1.0)

    monkeypatch.chdir(flagship.parent.parent)
    (flagship.parent.parent / "results").mkdir(exist_ok=True)
    shutil.copy(flagship, flagship.parent.parent / "results" / "stabilized_turn.ssp")
    scope: dict = {}
    exec(docs_block("cosim.md", "fmpy-ssp"), scope)
    res = scope["res"]
    t = 0.005 * np.arange(1, len(res) + 1)   # simulate_ssp labels rows with the step start
    assert roll_error_after_5s_deg(t, res["torus.phi"]) < BAND_DEG
    # its zero-started connectors: the controller's first step saw phi = speed = 0
    assert abs(res["controller.tau_steer"][0]) > 10 * abs(res["controller.tau_steer"][-1])


def test_docs_closed_loop_with_master(built_fmus, tmp_path, monkeypatch, docs_block):
    """The co-simulation page's dozen-line closed loop, verbatim: both directions connected by name,
    strict (no input left unconnected), and it holds the turn."""
    if "SteeringController" not in built_fmus:
        pytest.skip("the SteeringController FMU is not built")
    (tmp_path / "dist").mkdir()
    for name in ("RollingTorus", "SteeringController"):
        shutil.copy(built_fmus[name].fmu, tmp_path / "dist" / f"{name}.fmu")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(docs_block("cosim.md", "master-closed-loop"), scope)
    res = scope["res"]
    assert res.ok
    assert {("torus.phi", "controller.phi"), ("controller.tau_steer", "torus.tau_steer"),
            ("controller.tau_drive", "torus.tau_drive")} <= set(scope["m"].connections)
    assert roll_error_after_5s_deg(res.time, res["torus.phi"]) < BAND_DEG
    # the page goes on with the same units: messages printed as they come, the end in
    # words, the result written with its sidecar
    exec(docs_block("cosim.md", "master-messages"), scope)
    res = scope["res"]
    assert res.end.status == "completed" and res.end.sentence.startswith("completed")
    data, meta = read_result(tmp_path / "results" / "my_loop.csv")
    assert meta["status"] == "completed" and meta["units"]["torus.phi"] == "rad"
    assert data["time"][-1] == pytest.approx(6.0)


def test_ssp_tools_set_only_parameters_and_inputs(built_fmus, tmp_path):
    """The old way -- the initial state as start values of the outputs -- is refused
    where an SSP is written (SSP tools ignore such entries) and by the FMU itself."""
    torus = Unit("torus", built_fmus["RollingTorus"].fmu, {"phi": 0.1})
    with pytest.raises(ValueError, match="phi_start"):
        write_ssp(tmp_path / "old.ssp", [torus], [], 0.01, stop_time=1.0)
    with Master([torus], [], 0.01) as m:
        res = m.simulate(0.1, inputs={"torus.tau_drive": 0.0, "torus.tau_steer": 0.0})
    assert res.status == "discard" and res.steps == 0
    assert "phi_start" in res.message


def _c_compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def test_c_program_drives_the_ssp_through_libcosim_c_library(flagship, built_fmus, tmp_path):
    """``ssp_host.c`` links libcosimc from the libcosimpy wheel and runs under ``env -i``:
    no Python in the process except the interpreter the pythonfmu FMUs' loader starts
    (torus_fmu.fmu.loader; no LD_PRELOAD, no PYTHONHOME)."""
    import libcosimpy
    from fmpy import read_model_description

    from torus_fmu.fmu.loader import python_install

    cc = _c_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc/gcc) on this machine")
    if python_install() is None:
        pytest.skip("this Python has no shared libpython: a C host cannot load pythonfmu FMUs")
    libdir = Path(libcosimpy.__file__).parent / "libcosimc"
    exe = tmp_path / "ssp_host"
    subprocess.run([cc, "-O1", "-Wall", "-Werror", "-o", str(exe),
                    str(Path(__file__).with_name("ssp_host.c")), f"-L{libdir}",
                    "-l:libcosimc.so", f"-Wl,-rpath,{libdir}"], check=True)
    vr = {v.name: v.valueReference for v in read_model_description(
        str(built_fmus["RollingTorus"].fmu)).modelVariables}
    args = [str(exe), str(flagship), str(int(round(STOP / 0.005))), "torus", str(vr["phi"])]
    out = subprocess.run(["env", "-i", *args], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = np.array([[float(x) for x in ln.split(",")]
                     for ln in out.stdout.splitlines()[1:]])
    assert len(rows) == int(round(STOP / 0.005))
    assert roll_error_after_5s_deg(rows[:, 0], rows[:, 1]) < BAND_DEG
    master = run_ssp_master(flagship, record=["torus.phi"])
    np.testing.assert_allclose(rows[:, 1], master["torus.phi"][1:], rtol=0, atol=1e-9)
