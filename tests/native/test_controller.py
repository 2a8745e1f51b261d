"""Native SteeringController: the C law equals the pythonfmu controller's (same schedule,
same filters and integrators), refuses a wheel it was not designed for with a how-to
message; the native closed loop equals the pythonfmu one. (The compliance checker runs
it in test_rolling_torus.py.)"""

from __future__ import annotations

import math

import fmpy
import numpy as np
from by_name import assert_close_by_name

from .helpers import ERROR, OK, WARNING, Native

OUTS = ("tau_steer", "tau_drive", "phi_ref_filtered", "speed_ref_filtered")
INS = ("phi", "phi_dot", "theta_dot", "psi_dot", "speed", "phi_ref", "speed_ref")


def _drive(fmu, seq, start):
    """Run an FMI 2.0 CS controller through ``seq`` of (step, inputs); outputs per step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    d = extract(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="SteeringController",
                  instanceName="c")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.setReal([vr[k] for k in start], list(start.values()))
    s.enterInitializationMode()
    s.exitInitializationMode()
    out, t = [s.getReal([vr[n] for n in OUTS])], 0.0
    for h, inputs in seq:
        s.setReal([vr[k] for k in INS], [inputs[k] for k in INS])
        out.append(s.getReal([vr[n] for n in OUTS]))
        s.doStep(t, h)
        t += h
        out.append(s.getReal([vr[n] for n in OUTS]))
    s.terminate()
    s.freeInstance()
    return np.array(out)


def test_law_matches_pythonfmu(native_fmu, built_fmus, rng, seed):
    seq = []
    for k in range(600):
        seq.append((float(rng.choice([0.001, 0.005, 0.02, 0.3])), {
            "phi": rng.normal(0.2, 0.1), "phi_dot": rng.normal(0, 0.5),
            "theta_dot": rng.normal(-12, 3), "psi_dot": rng.normal(1, 1),
            "speed": rng.normal(3, 0.5),
            # references inside and outside the scheduled region (clamping), steps
            "phi_ref": [0.1, 0.3, -0.2, 0.9][k // 150], "speed_ref": [3.0, 2.0, 5.0, 0.1][k // 150]
        }))
    start = {"phi_ref": 0.1, "speed_ref": 3.0, "tau_steer_max": 5.0}
    nat = _drive(native_fmu("SteeringController", 2), seq, start)
    py = _drive(built_fmus["SteeringController"].fmu, seq, start)
    assert_close_by_name(nat, py, OUTS, rtol=1e-12, atol=1e-12, seed=seed, what="outputs",
                         case=lambda k: "at the start" if k == 0 else
                         f"after step {k - 1}: h = {seq[k - 1][0]!r}, inputs {seq[k - 1][1]}")
    assert (np.abs(nat[:, 0]) == 5.0).any()  # the sample saturates the steer torque


def test_wheel_mismatch_error_says_how_to_build(native_fmu):
    with Native(native_fmu("SteeringController", 2)) as f:
        assert f.initialize(m=10.0) == ERROR
        msg = f.texts(ERROR)[-1]
        assert "m = 10 (schedule designed for 14.699999999999999)" in msg
        assert "build_native('dist', wheel=" in msg
        assert f.call("doStep", 0.0, 0.01)[0] == ERROR


def test_schedule_for_another_wheel(tmp_path):
    """build_native(wheel=...) designs the schedule for that wheel at build time."""
    from torus_fmu.native.make import build_native_fmu

    fmu = build_native_fmu("SteeringController", 2, tmp_path, wheel={"m": 12.0})
    with Native(fmu) as f:
        assert f.initialize(m=12.0) == OK
    with Native(fmu) as f:
        assert f.initialize() == ERROR  # the paper's wheel is now the mismatch


def test_bad_inputs_and_clamping(native_fmu):
    with Native(native_fmu("SteeringController", 2)) as f:
        assert f.set(tau_steer_max=0.0) == ERROR
        assert f.set(castor_angle=2.0) == ERROR
        assert f.initialize(phi_ref=0.2) == ERROR  # refused values pending (pythonfmu's rule)
        assert "tau_steer_max (its last value was refused)" in f.texts(ERROR)[-1]
        assert f.call("reset")[0] == OK
        assert f.initialize(phi_ref=0.2) == OK
        assert f.set(phi=math.nan) == ERROR
        assert f.set(speed_ref=-math.inf) == ERROR
        assert f.set(tau_steer=1.0) == ERROR
        assert f.set(phi_ref=1.5) == OK
        assert f.step_status(0.0, 0.01) == ERROR  # the measurement phi is still refused
        assert "invalid input(s): phi (its last value was refused); speed_ref" in \
            f.texts(ERROR)[-1]
        assert f.set(phi=0.0, speed_ref=2.0) == OK
        assert f.step_status(0.0, 0.01) == WARNING  # clamped: said once
        assert f.step_status(0.01, 0.01) == OK
        assert any("clamped" in m for m in f.texts(WARNING))


def test_model_exchange_close_to_co_simulation(native_fmu):
    """ME: the law's filters and integrators in continuous time; at 1 ms CS agrees."""
    fmu = str(native_fmu("SteeringController", 2))
    start = {"phi_ref": 0.2, "speed_ref": 2.5, "phi": 0.05, "speed": 2.4}
    cs = fmpy.simulate_fmu(fmu, stop_time=3.0, output_interval=0.001, start_values=start)
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=3.0, output_interval=0.001,
                           start_values=start, relative_tolerance=1e-10)
    assert np.max(np.abs(cs["phi_ref_filtered"] - me["phi_ref_filtered"])) < 1e-8
    assert np.max(np.abs(cs["tau_steer"] - me["tau_steer"])) < 1e-2 * np.max(
        np.abs(cs["tau_steer"]))


def test_closed_loop_matches_pythonfmu(native_fmu, built_fmus):
    """The flagship unstable turn (18 deg, 135 deg/s, +1 deg) closed by the controller,
    master of torus_fmu.cosim at 5 ms: native pair and pythonfmu pair agree to 1e-9 rad."""
    from scenarios import _common as C
    from scenarios.stabilized_turn import PHI, THETA_DOT, operating_point

    op = operating_point()
    res = {}
    for key, d in (("native", native_fmu("RollingTorus", 2).parent),
                   ("python", built_fmus["RollingTorus"].fmu.parent)):
        torus = C.torus_unit(d, phi_start=PHI + math.radians(1.0), theta_dot_start=THETA_DOT,
                             psi_dot_start=op["psi_dot"])
        ctrl = C.controller_unit(d, phi_ref=PHI, speed_ref=op["speed"])
        res[key] = C.run([torus, ctrl], C.closed_loop(torus, ctrl), 6.0, 0.005)
    a, b = res["native"], res["python"]
    for n in ("torus.phi", "torus.theta", "torus.psi"):
        assert np.max(np.abs(a[n] - b[n])) <= 1e-9, n
    assert np.degrees(np.max(np.abs(a["torus.phi"][a.time >= 5.0] - PHI))) < 0.2


def test_the_c_schedule_format_is_the_python_one():
    """The native reader refuses a schedule whose first word is not its SCHEDULE_FORMAT
    (test_hostile.py): that word is the one the Python side writes."""
    from torus_fmu.core.control_law import SCHEDULE_FORMAT
    from torus_fmu.native.make import C_DIR
    from torus_fmu.native.schedule import schedule_resource

    header = (C_DIR / "SteeringController" / "schedule.h").read_text()
    assert f'#define SCHEDULE_FORMAT "{SCHEDULE_FORMAT}"' in header
    assert schedule_resource().split(" ", 1)[0] == SCHEDULE_FORMAT
