"""The master (torus_fmu.cosim.master): exact loop trajectories and the project's FMUs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torus_fmu.cosim import FMUNotFoundError, Master, Unit, find_fmu

from .loop import X0, G, H, jacobi_reference, loop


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
    units = [Unit("plant", loop_fmus["Integrator"], {"x_start": 0.0})]
    with Master(units, [], 0.01) as m:
        res = m.simulate(1.0, inputs={"plant.u": lambda t: 1.0 if t >= 0.5 - 1e-12 else 0.0})
    assert res.ok
    assert res["plant.x"][-1] == pytest.approx(0.5, abs=1e-12)
    assert res["plant.u"][0] == 0.0 and res["plant.u"][-1] == 1.0


def test_start_values_override_per_run(loop_fmus):
    units, conns = loop(loop_fmus)
    with Master(units, conns, H) as m:
        a = m.simulate(0.5)
        b = m.simulate(0.5, start_values={"plant": {"x_start": 3.0}})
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



def test_torus_fall_ends_the_run_with_the_fmu_reason(built_fmus):
    torus = Unit("torus", built_fmus["RollingTorus"].fmu,
                 {"phi_start": math.radians(30.0), "theta_dot_start": -1.0, "tau_drive": 0.0,
                  "tau_steer": 0.0})  # slow: it falls over
    with Master([torus], [], 0.01) as m:
        res = m.simulate(10.0)
        bad = m.simulate(1.0, start_values={"torus": {"phi_max": 2.0}})
    assert res.status == "discard" and "fell" in res.message
    assert 0 < res.steps < 1000 and len(res.data) == res.steps + 1
    assert np.all(np.diff(res.time) > 0) and np.all(np.isfinite(res["torus.phi"]))
    assert abs(res["torus.phi"][-1]) < 1.2 < abs(res["torus.phi"][-1]) + 0.2
    # an invalid parameter: refused at initialization, quoted when the first step is refused
    assert bad.status == "discard" and bad.steps == 0 and "phi_max" in bad.message
    # how the runs ended, in words, from the FMU's own messages (torus_fmu.cosim.messages)
    t_fall = res.end.end_time
    assert res.end.status == "ended_early" and res.end.exit_status == 3
    assert "the wheel fell over" in res.end.cause and res.end.cause.startswith("torus")
    assert res.time[-1] < t_fall < res.time[-1] + 0.01  # inside the step that was refused
    assert f"ended early at t = {t_fall:.6g} s" in res.end.sentence
    assert bad.end.status == "failed" and "phi_max" in bad.end.cause
    assert bad.end.exit_status == 2


def test_messages_are_captured_echoed_and_written_with_the_result(built_fmus, tmp_path):
    """A MessageLog given to the master sees the FMU's warnings as they come (the validity
    monitor here), the result keeps them, and write() puts how the run ended and each
    unit's parameters into the sidecar that torus_fmu.cosim.results reads back."""
    from torus_fmu.cosim.messages import MessageLog
    from torus_fmu.cosim.results import read_result

    seen: list[str] = []
    torus = Unit("torus", built_fmus["RollingTorus"].fmu,
                 {"phi_start": 0.1, "theta_dot_start": -10.0, "mu_road": 0.05})
    with Master([torus], [], 0.01, messages=MessageLog(echo=seen.append)) as m:
        res = m.simulate(0.5, inputs={"torus.tau_drive": -3.0, "torus.tau_steer": 0.0})
        again = m.simulate(0.2, inputs={"torus.tau_drive": 0.0, "torus.tau_steer": 0.0},
                           start_values={"torus": {"mu_road": 1.0}})
    assert res.ok and res.end.status == "completed"
    warned = [w for w in res.warnings() if "no-slip assumption does not hold" in w]
    assert len(warned) == 1 and any("no-slip" in s for s in seen)
    assert "no-slip" not in " ".join(again.warnings())  # each run starts with an empty log
    data, meta = read_result(res.write(tmp_path / "run.csv", model="Torus"))
    assert meta["status"] == "completed" and meta["end_time"] == pytest.approx(0.5)
    assert meta["parameters"]["torus"]["mu_road"] == 0.05
    assert meta["units"]["torus.phi"] == "rad" and meta["model"] == "Torus"
    assert meta["inputs"] == {"torus.tau_drive": -3.0, "torus.tau_steer": 0.0}
    np.testing.assert_array_equal(data["torus.phi"], res["torus.phi"])


def test_connect_by_name_wires_both_directions(loop_fmus):
    """Every input whose name is an output of another unit, whichever unit comes first."""
    from torus_fmu.cosim import connect_by_name

    a = Unit("a", loop_fmus["Integrator"])   # input u, output x
    b = Unit("b", loop_fmus["Gain"])         # input x, output y
    assert connect_by_name(a, b) == [("a.x", "b.x")]
    assert connect_by_name(b, a) == [("a.x", "b.x")]
    c = Unit("c", loop_fmus["Integrator"])
    with pytest.raises(ValueError, match="b.x: the outputs a, c"):
        connect_by_name(a, b, c)


def test_unconnected_inputs_warn_or_are_refused(loop_fmus):
    from torus_fmu.cosim import UnconnectedInputWarning

    units = [Unit("plant", loop_fmus["Integrator"]), Unit("ctrl", loop_fmus["Gain"], {"g": G})]
    with Master(units, "by_name", H) as m:       # ctrl.y is not named u: plant.u is loose
        assert m.connections == [("plant.x", "ctrl.x")]
        assert m.unconnected_inputs() == ["plant.u"]
        with pytest.warns(UnconnectedInputWarning, match="plant.u"):
            m.simulate(0.2)
        assert m.unconnected_inputs(inputs=["plant.u"]) == []
        assert m.unconnected_inputs(start_values={"plant": {"u": 0.0}}) == []
    with Master(units, "by_name", H, strict=True) as m:
        with pytest.raises(ValueError, match="plant.u"):
            m.simulate(0.2)
        assert m.simulate(0.2, inputs={"plant.u": 0.0}).ok


def test_a_misspelled_start_value_is_named_not_called_a_loose_input(built_fmus):
    """``Master(strict=True)`` with the controller's ``phi_reff`` for ``phi_ref`` (issue 32):
    the unknown name, with the one meant, not "controller.phi_ref is not connected"."""
    from torus_fmu.cosim import UnknownVariableError

    torus = Unit("torus", built_fmus["RollingTorus"].fmu)
    units = [torus, Unit("controller", built_fmus["SteeringController"].fmu,
                         {"phi_reff": 0.3, "speed_ref": 2.0})]
    with pytest.raises(UnknownVariableError) as err:
        Master(units, "by_name", 0.01, strict=True)
    text = str(err.value)
    assert text == ("start value(s) 'phi_reff' (did you mean phi_ref or phi_ref_filtered?) "
                    "of unit 'controller': "
                    "no such variable in SteeringController.fmu"), text
    assert isinstance(err.value, KeyError) and isinstance(err.value, ValueError)
    # the same name given per run
    with Master([torus], [], 0.01, strict=True) as m, \
            pytest.raises(UnknownVariableError, match="'phi_strat' \\(did you mean phi_start"):
        m.simulate(0.05, start_values={"torus": {"phi_strat": 0.1}},
                   inputs={"torus.tau_drive": 0.0, "torus.tau_steer": 0.0})


@pytest.mark.parametrize("phi_deg, theta_dot", [(17.0, -math.radians(135.0)),  # held
                                                (20.0, -1.0)])  # too slow: it falls
def test_fmi3_fmus_run_in_the_master_as_their_fmi2_builds(built_fmus, phi_deg, theta_dot):
    """The flagship loop of the native FMI 3.0 FMUs gives the FMI 2.0 ones' trajectory bit
    for bit, the same ending and messages (issue 32: it raised "the master runs FMI 2.0")."""
    from torus_fmu.native import compiler

    if compiler() is None:
        pytest.skip("no C compiler found (set CC or install gcc): native FMUs not built")
    native = built_fmus["RollingTorus"].fmu.parent / "native"
    runs = {}
    for v in (2, 3):
        torus = Unit("torus", native / f"fmi{v}" / "RollingTorus.fmu",
                     {"phi_start": math.radians(phi_deg), "theta_dot_start": theta_dot})
        ctrl = Unit("controller", native / f"fmi{v}" / "SteeringController.fmu",
                    {"phi_ref": math.radians(18.0), "speed_ref": 2.0})
        if theta_dot == -1.0:  # the wheel alone, no torques: it falls over
            torus.start_values.update(tau_drive=0.0, tau_steer=0.0)
            with Master([torus], [], 0.005, strict=True) as m:
                runs[v] = m.simulate(2.0)
            continue
        with Master([torus, ctrl], "by_name", 0.005, strict=True) as m:
            runs[v] = m.simulate(2.0)
    r2, r3 = runs[2], runs[3]
    assert r3.data.dtype.names == r2.data.dtype.names and len(r3.data) == len(r2.data)
    for name in r2.data.dtype.names:
        np.testing.assert_array_equal(r3[name], r2[name], err_msg=name)
    assert (r3.status, r3.steps) == (r2.status, r2.steps)
    assert r3.end.sentence == r2.end.sentence
    if theta_dot == -1.0:
        assert r3.status == "discard" and "the wheel fell over" in r3.end.cause
        assert r3.end.cause.startswith("torus: ")  # the FMI 3 logger files it by instance
        return
    assert r3.status == "ok"
    # both versions in one system: the FMI 3.0 wheel, the FMI 2.0 controller
    mixed = [Unit("torus", native / "fmi3" / "RollingTorus.fmu",
                  {"phi_start": math.radians(phi_deg), "theta_dot_start": theta_dot}),
             Unit("controller", native / "fmi2" / "SteeringController.fmu",
                  {"phi_ref": math.radians(18.0), "speed_ref": 2.0})]
    with Master(mixed, "by_name", 0.005, strict=True) as m:
        both = m.simulate(2.0)
    for name in r2.data.dtype.names:
        np.testing.assert_array_equal(both[name], r2[name], err_msg=name)


def test_an_fmi1_fmu_is_refused_in_one_line(tmp_path):
    """A version the master does not run (FMI 1.0): one line naming it."""
    import zipfile

    fmu = tmp_path / "Old.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", (
            '<?xml version="1.0"?><fmiModelDescription fmiVersion="1.0" modelName="Old" '
            'modelIdentifier="Old" guid="{x}" numberOfContinuousStates="0" '
            'numberOfEventIndicators="0"><Implementation><CoSimulation_StandAlone>'
            '<Capabilities/></CoSimulation_StandAlone></Implementation>'
            '<ModelVariables/></fmiModelDescription>'))
    with pytest.raises(ValueError) as err:
        Master([Unit("old", fmu)], [], 0.01)
    assert str(err.value) == (f"{fmu} is FMI 1.0: the master runs FMI 2.0 and 3.0 "
                              "Co-Simulation FMUs")
