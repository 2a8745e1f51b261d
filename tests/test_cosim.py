"""The co-simulation master, the SSP writer and the engines (fmpy.ssp, libcosim).

Two kinds of systems:

* a two-FMU loop built here with pythonfmu (``Integrator``: ``x' = u`` exact for a held
  ``u``; ``Gain``: ``y = -g x``), whose sampled trajectories are known in closed form
  for each step ordering -- so the ordering, the initialization exchange, input signals,
  Discard handling and the engines' agreement are checked against exact numbers;
* the project's RollingTorus + SteeringController FMUs (session fixture ``built_fmus``),
  written as an SSP and run by the master and by OSP libcosim.
"""

from __future__ import annotations

import math
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.cosim import (
    FMUNotFoundError,
    Master,
    Unit,
    compare_engines,
    compare_results,
    find_fmu,
    run_ssp_fmpy,
    run_ssp_libcosim,
    run_ssp_master,
    write_csv,
    write_ssp,
)

INTEGRATOR = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class Integrator(Fmi2Slave):
    """x' = u, exact for a held u; Discard when |x| > x_max."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 1.0
        self.x_max = 1e300
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("x_max", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def do_step(self, current_time, step_size):
        self.x += step_size * self.u
        return abs(self.x) <= self.x_max
'''

GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Gain(Fmi2Slave):
    """y = -g x, computed when initialization ends and at the end of each step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.g = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("g", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.y = -self.g * self.x

    def do_step(self, current_time, step_size):
        self.y = -self.g * self.x
        return True
'''

H = 0.1
X0 = 1.0
G = 2.0


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory) -> dict[str, Path]:
    """Integrator.fmu and Gain.fmu built with pythonfmu."""
    from pythonfmu.builder import FmuBuilder

    d = tmp_path_factory.mktemp("loop")
    out = {}
    for name, src in (("Integrator", INTEGRATOR), ("Gain", GAIN)):
        script = d / f"{name}.py"
        script.write_text(textwrap.dedent(src))
        out[name] = Path(FmuBuilder.build_FMU(script, dest=d))
    return out


def loop(fmus: dict[str, Path], x0: float = X0, g: float = G, **plant: float
         ) -> tuple[list[Unit], list[tuple[str, str]]]:
    units = [Unit("plant", fmus["Integrator"], {"x": x0, **plant}),
             Unit("ctrl", fmus["Gain"], {"g": g})]
    return units, [("plant.x", "ctrl.x"), ("ctrl.y", "plant.u")]


def jacobi_reference(n: int, x0: float = X0, g: float = G, h: float = H) -> np.ndarray:
    """x_{k+1} = x_k - g h x_{k-1} (the controller's output lags one step), x_{-1} = x_0."""
    x = [x0, x0 - g * h * x0]
    while len(x) < n + 1:
        x.append(x[-1] - g * h * x[-2])
    return np.array(x[: n + 1])


# ------------------------------------------------------------------ the master
def test_gauss_seidel_ordering_has_no_delay(loop_fmus):
    units, conns = loop(loop_fmus)
    with Master(units, conns, H, ordering="gauss-seidel") as m:
        res = m.simulate(2.0)
    assert res.ok and res.steps == 20
    k = np.arange(21)
    np.testing.assert_allclose(res.time, k * H, atol=1e-12)
    np.testing.assert_allclose(res["plant.x"], X0 * (1.0 - G * H) ** k, rtol=1e-12)
    np.testing.assert_allclose(res["ctrl.y"], -G * res["plant.x"], rtol=1e-12)


def test_jacobi_ordering_lags_one_step(loop_fmus):
    units, conns = loop(loop_fmus)
    with Master(units, conns, H, ordering="jacobi") as m:
        res = m.simulate(2.0)
    assert res.ok
    np.testing.assert_allclose(res["plant.x"], jacobi_reference(20), rtol=1e-12)


def test_outputs_are_exchanged_at_initialization(loop_fmus):
    """The controller leaves initialization seeing the plant's start value, so neither
    ctrl.x nor plant.u starts at a wrong zero."""
    units, conns = loop(loop_fmus, x0=0.7)
    with Master(units, conns, H) as m:
        res = m.simulate(0.3)
    assert res["ctrl.x"][0] == pytest.approx(0.7, abs=0)
    assert res["ctrl.y"][0] == pytest.approx(-G * 0.7, rel=1e-15)
    assert res["plant.u"][0] == pytest.approx(-G * 0.7, rel=1e-15)
    # the first step already uses u = -g x0
    assert res["plant.x"][1] == pytest.approx(0.7 * (1.0 - G * H), rel=1e-14)


def test_input_signals_are_sampled_and_held(loop_fmus):
    units = [Unit("plant", loop_fmus["Integrator"], {"x": 0.0})]
    with Master(units, [], 0.01) as m:
        res = m.simulate(1.0, inputs={"plant.u": lambda t: 1.0 if t >= 0.5 - 1e-12 else 0.0})
    assert res.ok
    assert res["plant.x"][-1] == pytest.approx(0.5, abs=1e-12)
    assert res["plant.u"][0] == 0.0 and res["plant.u"][-1] == 1.0


def test_start_values_override_per_run(loop_fmus):
    units, conns = loop(loop_fmus)
    with Master(units, conns, H) as m:
        a = m.simulate(0.5)
        b = m.simulate(0.5, start_values={"plant": {"x": 3.0}})
    assert a["plant.x"][0] == X0 and b["plant.x"][0] == 3.0
    np.testing.assert_allclose(b["plant.x"], 3.0 * a["plant.x"], rtol=1e-12)


def test_discard_ends_the_run_cleanly_with_what_was_recorded(loop_fmus):
    # positive feedback: x_k = 0.2 * 1.2^k passes x_max = 0.3 in the 3rd step
    units, conns = loop(loop_fmus, x0=0.2, g=-2.0, x_max=0.3)
    with Master(units, conns, H) as m:
        res = m.simulate(1.0)
        assert res.status == "discard" and not res.ok
        assert "plant" in res.message and "Discard" in res.message
        assert res.steps == 2
        np.testing.assert_allclose(res.time, [0.0, 0.1, 0.2], atol=1e-12)
        np.testing.assert_allclose(res["plant.x"], [0.2, 0.24, 0.288], rtol=1e-12)
        # the instances were freed: the same master runs again
        again = m.simulate(0.2)
        assert again.ok and again.steps == 2


def test_bad_configurations_are_refused(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus)
    with pytest.raises(ValueError, match="ordering"):
        Master(units, conns, H, ordering="random")
    with pytest.raises(ValueError, match="not an input"):
        Master(units, [("plant.x", "ctrl.y")], H)
    with pytest.raises(ValueError, match="two connections"):
        Master(units, conns + [("plant.x", "plant.u")], H)
    with Master(units, conns, H) as m, pytest.raises(ValueError, match="whole"):
        m.simulate(0.25)
    with pytest.raises(FMUNotFoundError, match="build_fmu.py"):
        Master([Unit("torus", tmp_path / "RollingTorus.fmu")], [], H)
    with pytest.raises(FMUNotFoundError, match="torus-fmu build"):
        find_fmu(tmp_path, "SteeringController")


def test_csv_is_in_fmpy_format(loop_fmus, tmp_path):
    from fmpy.util import read_csv

    units, conns = loop(loop_fmus)
    with Master(units, conns, H) as m:
        res = m.simulate(1.0)
    path = res.write_csv(tmp_path / "loop.csv")
    header = path.read_text().splitlines()[0]
    assert header.startswith('"time",') and '"plant.x"' in header
    back = read_csv(path)
    assert back.dtype.names == res.names
    for n in res.names:
        np.testing.assert_array_equal(back[n], res[n])
    # the same writer for any structured array
    write_csv(tmp_path / "raw.csv", res.data)
    assert (tmp_path / "raw.csv").read_text() == path.read_text()


# ------------------------------------------------------------------- SSP engines
def test_ssp_archive_layout_and_schema(loop_fmus, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    names = zipfile.ZipFile(ssp).namelist()
    assert "SystemStructure.ssd" in names
    assert {"resources/Integrator.fmu", "resources/Gain.fmu", "resources/plant.ssv",
            "resources/ctrl.ssv"} <= set(names)
    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema
    assert [e.name for e in ssd.system.elements] == ["plant", "ctrl"]
    assert len(ssd.system.connections) == 2


def test_ssp_runs_identically_in_master_and_libcosim(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0)
    master = run_ssp_master(ssp, ordering="jacobi")
    cosim = run_ssp_libcosim(ssp)
    assert master.ok and cosim.ok and cosim.steps == 20
    np.testing.assert_allclose(master["plant.x"], jacobi_reference(20), rtol=1e-12)
    diff = compare_results(master, cosim)
    assert diff["_rows"] == 20
    assert max(v for k, v in diff.items() if not k.startswith("_")) < 1e-12


def test_compare_engines_on_one_ssp(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    out = compare_engines(ssp)
    assert out["reference"] == "master"
    assert set(out["results"]) == {"master", "libcosim", "fmpy.ssp"}
    assert out["max_diff"]["libcosim"] < 1e-12
    assert out["max_diff"]["fmpy.ssp"] > 0.1  # its zero-started connectors (see below)


def test_fmpy_ssp_starts_connectors_at_zero(loop_fmus, tmp_path):
    """fmpy.ssp.simulate_ssp's documented start transient: every connector starts at 0, so
    in the first step the plant sees u = 0 and the gain x = 0 (its y = 0 then reaches the
    plant in the second step): the trajectory is the master's, delayed by two steps."""
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0)
    fm = run_ssp_fmpy(ssp)
    assert fm.steps == 20
    np.testing.assert_allclose(fm.time, H * np.arange(1, 21), atol=1e-12)
    assert fm["plant.x"][0] == X0
    np.testing.assert_allclose(fm["plant.x"][1:], jacobi_reference(20)[:19], rtol=1e-12)


def test_a_discard_stops_both_engines_at_the_same_step(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus, x0=0.2, g=-2.0, x_max=0.3)
    ssp = write_ssp(tmp_path / "discard.ssp", units, conns, H, stop_time=1.0)
    master = run_ssp_master(ssp, ordering="jacobi")
    cosim = run_ssp_libcosim(ssp)
    # Jacobi: x = 0.2, 0.24, 0.28, 0.328 > 0.3 -> the 3rd step is discarded
    assert master.status == "discard" and master.steps == 2
    assert cosim.status == "error" and cosim.steps == 2 and "plant" in cosim.message
    np.testing.assert_allclose(cosim["plant.x"], master["plant.x"][1:], rtol=1e-14)


# --------------------------------------------------------- the project's FMUs
def _torus_controller_ssp(built_fmus, path: Path, stop_time: float) -> Path:
    from torus_fmu import paper_wheel, steady
    from torus_fmu.cosim import connect_by_name

    model = paper_wheel()
    phi = math.radians(18.0)
    thd = -math.radians(135.0)
    psid, _ = steady.steady_yaw_rates(model, phi, thd)
    v = model.speed(phi, thd, psid)
    torus = Unit("torus", built_fmus["RollingTorus"].fmu,
                 {"phi": phi + math.radians(1.0), "theta_dot": thd, "psi_dot": psid})
    ctrl = Unit("controller", built_fmus["SteeringController"].fmu,
                {"phi_ref": phi, "speed_ref": v})
    conns = connect_by_name(torus, ctrl) + connect_by_name(ctrl, torus)
    return write_ssp(path, [torus, ctrl], conns, 0.005, stop_time=stop_time)


def test_closed_loop_ssp_agrees_in_master_and_libcosim(built_fmus, tmp_path):
    if "SteeringController" not in built_fmus:
        pytest.skip("the SteeringController FMU is not built")
    ssp = _torus_controller_ssp(built_fmus, tmp_path / "closed_loop.ssp", 3.0)
    master = run_ssp_master(ssp, ordering="jacobi")
    cosim = run_ssp_libcosim(ssp)
    assert master.ok, master.message
    assert cosim.ok, cosim.message
    diff = compare_results(master, cosim)
    assert diff["_rows"] == 600
    assert diff["torus.phi"] < 1e-9
    assert diff["controller.tau_steer"] < 1e-7
    # no connector starts at a wrong zero: at t = 0 the controller sees the torus outputs
    # (speed is computed by the torus when it leaves initialization) and its torques act
    row0 = {n: master[n][0] for n in master.names}
    assert row0["time"] == 0.0
    for n in ("phi", "phi_dot", "theta_dot", "psi_dot", "speed"):
        assert row0[f"controller.{n}"] == row0[f"torus.{n}"]
    assert row0["torus.speed"] > 0.5
    assert row0["torus.tau_steer"] == row0["controller.tau_steer"] != 0.0
    # and the loop did something: the 1 deg disturbance is being corrected
    phi = master["torus.phi"]
    assert abs(phi[-1] - math.radians(18.0)) < abs(phi[0] - math.radians(18.0))


def test_command_line_compares_engines(loop_fmus, tmp_path, capsys):
    from torus_fmu.cosim import main

    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    assert main([str(ssp), "--engines", "master,libcosim"]) == 0
    out = capsys.readouterr().out
    assert "libcosim: ok 10 steps" in out and "libcosim vs master: max |diff|" in out


def test_torus_fall_ends_the_run_with_the_fmu_reason(built_fmus):
    torus = Unit("torus", built_fmus["RollingTorus"].fmu,
                 {"phi": math.radians(30.0), "theta_dot": -1.0})  # slow: it falls over
    with Master([torus], [], 0.01) as m:
        res = m.simulate(10.0)
        bad = m.simulate(1.0, start_values={"torus": {"phi_max": 2.0}})
    assert res.status == "discard" and "fell" in res.message
    assert 0 < res.steps < 1000 and len(res.data) == res.steps + 1
    assert np.all(np.diff(res.time) > 0) and np.all(np.isfinite(res["torus.phi"]))
    assert abs(res["torus.phi"][-1]) < 1.2 < abs(res["torus.phi"][-1]) + 0.2
    # an invalid parameter: refused at initialization, quoted when the first step is refused
    assert bad.status == "discard" and bad.steps == 0 and "phi_max" in bad.message
