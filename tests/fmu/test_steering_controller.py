"""SteeringController.fmu through fmpy, alone and in closed loop with RollingTorus.fmu.

The closed loop here is a small fixed-step master over fmpy's FMU2Slave: at every
communication point t_k read the torus outputs, set them (and the references) as the
controller's inputs, read the torques (direct feedthrough), set them as the torus inputs,
then doStep both over [t_k, t_k + h]. Both FMUs are initialized with consistent values
(the controller's measured inputs are the torus's initial outputs).

The numbers checked are the controller's requirements on the paper's wheel (see
tests/core/test_control.py for the same manoeuvres on the physics core).
"""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2Error
from fmpy.validation import validate_fmu

from torus_fmu import paper_wheel
from torus_fmu.analysis import controller_check as control
from torus_fmu.analysis import stability as analysis
from torus_fmu.core import control_design, steady
from torus_fmu.core.control_law import packaged_schedule
from torus_fmu.cosim.fmi_driver import STATE_NAMES, Slave

DEG = math.pi / 180.0
PHI18 = 18.0 * DEG
THD135 = -135.0 * DEG
MEAS = ("phi", "phi_dot", "theta_dot", "psi_dot", "speed")


@pytest.fixture(scope="module")
def ctrl_fmu(built_fmus):
    return built_fmus["SteeringController"].fmu


@pytest.fixture(scope="module")
def torus_path(built_fmus):
    return built_fmus["RollingTorus"].fmu


@pytest.fixture(scope="module")
def turn():
    wheel = paper_wheel()
    psid = steady.steady_yaw_rates(wheel, PHI18, THD135)[0]
    return psid, wheel.speed(PHI18, THD135, psid)


def closed_loop(torus_path, ctrl_path, y0, t_end, h, refs, closed=True, ctrl_start=None):
    """Run the coupled FMUs; returns arrays of t, the measurements, the controller's torque
    commands (``tau_steer``, ``tau_drive``) and the torques the torus received, read back
    from it (``applied_steer``, ``applied_drive``; zero when ``closed`` is False)."""
    tor = Slave(torus_path, "torus")
    ctl = Slave(ctrl_path, "controller")
    try:
        tor.initialize(**{f"{n}_start": v for n, v in zip(STATE_NAMES, y0)})
        m = tor.get(*MEAS)
        pr, vr = refs(0.0)
        ctl.initialize(phi_ref=pr, speed_ref=vr, **dict(zip(MEAS, m)), **(ctrl_start or {}))
        keys = ("t", *MEAS, "tau_steer", "tau_drive", "applied_steer", "applied_drive")
        out = {k: [] for k in keys}
        n = int(round(t_end / h))
        for k in range(n + 1):
            t = k * h
            m = tor.get(*MEAS)
            pr, vr = refs(t)
            ctl.set(phi_ref=pr, speed_ref=vr, **dict(zip(MEAS, m)))
            cmd = ctl.get("tau_steer", "tau_drive")
            tau = cmd if closed else [0.0, 0.0]
            tor.set(tau_steer=tau[0], tau_drive=tau[1])
            for key, val in zip(keys, (t, *m, *cmd, *tor.get("tau_steer", "tau_drive"))):
                out[key].append(val)
            if k == n:
                break
            try:
                tor.slave.doStep(t, h)
            except FMICallException:  # the wheel fell (open loop): stop there
                break
            ctl.slave.doStep(t, h)
        return {k: np.array(v) for k, v in out.items()}
    finally:
        tor.close()
        ctl.close()


# ---------------------------------------------------------------------- interface
def test_validates_clean(ctrl_fmu):
    assert validate_fmu(str(ctrl_fmu)) == []
    out = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(ctrl_fmu)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "No problems found" in out.stdout


def test_interface_matches_the_rolling_torus(ctrl_fmu, torus_path):
    md = read_model_description(str(ctrl_fmu))
    tmd = read_model_description(str(torus_path))
    v = {x.name: x for x in md.modelVariables}
    tv = {x.name: x for x in tmd.modelVariables}
    for name in MEAS:  # measured inputs carry the names and units of the torus outputs
        assert v[name].causality == "input" and tv[name].causality == "output"
        assert v[name].unit == tv[name].unit
    for name in ("tau_steer", "tau_drive"):
        assert v[name].causality == "output" and tv[name].causality == "input"
        assert v[name].unit == tv[name].unit == "N.m"
    assert v["phi_ref"].causality == "input" and v["phi_ref"].unit == "rad"
    assert v["speed_ref"].causality == "input" and v["speed_ref"].unit == "m/s"
    expected = {"tau_steer_max": "N.m", "tau_drive_max": "N.m", "r": "m", "rho": "m",
                "m": "kg", "Ix": "kg.m2", "Iy": "kg.m2", "g": "m/s2", "castor_angle": "rad"}
    for name, unit in expected.items():
        assert v[name].causality == "parameter" and v[name].unit == unit, name
    wheel = control_design.wheel_parameters(paper_wheel())
    for name, val in wheel.items():
        assert float(v[name].start) == val
    for x in md.modelVariables:  # a unit on every Real
        if x.type == "Real":
            assert x.unit, x.name
    # the torques depend directly on the inputs (model structure)
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert set(MEAS) <= deps["tau_steer"] and {"phi_ref", "speed_ref"} <= deps["tau_drive"]


def test_runtime_is_standard_library_only_and_carries_no_torus_fmu(ctrl_fmu):
    with zipfile.ZipFile(ctrl_fmu) as z:
        names = z.namelist()
        sources = {n: z.read(n).decode() for n in names
                   if n.startswith("resources/") and n.endswith(".py")
                   and "/pythonfmu/" not in n}
        (data,) = [n for n in names if n.endswith("/gain_schedule.json")]
        assert data.startswith("resources/_tfcore_")  # beside the FMU's copy of control_law
        assert json.loads(z.read(data)) == packaged_schedule()
    assert any(n.endswith("/control_law.py") for n in sources)
    assert any(n.endswith("/control_design.py") for n in sources)
    for name, src in sources.items():
        for node in ast.walk(ast.parse(src)):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mods = [node.module]
            for mod in mods:
                top = mod.split(".")[0]
                assert top != "torus_fmu", (name, mod)
                assert (top in sys.stdlib_module_names or top == "pythonfmu"
                        or top.startswith("_tfcore_")), (name, mod)


def test_runs_with_torus_fmu_unimportable_in_the_host(ctrl_fmu, tmp_path):
    code = (
        "import sys; sys.modules['torus_fmu'] = None\n"
        "import fmpy\n"
        f"r = fmpy.simulate_fmu({str(ctrl_fmu)!r}, stop_time=0.1, output_interval=0.01,\n"
        "    start_values={'phi': 0.02, 'speed': 2.9}, output=['tau_steer', 'tau_drive'])\n"
        "print(float(r['tau_steer'][-1]), float(r['tau_drive'][-1]))\n"
        "sys.exit(0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    tau_st, tau_dr = map(float, out.stdout.split())
    assert math.isfinite(tau_st) and math.isfinite(tau_dr) and tau_st != 0.0


# ------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("h", [0.001, 0.005])
def test_unstable_turn_is_held_after_a_roll_disturbance(torus_path, ctrl_fmu, turn, h):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    r = closed_loop(torus_path, ctrl_fmu, y0, 35.0, h, lambda t: (PHI18, v))
    assert r["t"][-1] == pytest.approx(35.0)
    met = control.step_metrics(r["t"], r["phi"], 0.0, 35.0, y0[0], PHI18, 0.2 * DEG)
    after = r["t"] >= 5.0
    print(f"\nh = {h}: |phi - 18 deg| <= 0.2 deg from t = {met['settling_time']:.3f} s on; "
          f"max |phi - 18 deg| over 5..35 s {np.max(np.abs(r['phi'][after] - PHI18)) / DEG:.2e}"
          f" deg; overshoot {100 * met['overshoot']:.1f} % of the 1 deg; max speed error over "
          f"5..35 s {100 * np.max(np.abs(r['speed'][after] - v)) / v:.2e} %; max |tau_steer| "
          f"{np.max(np.abs(r['tau_steer'])):.2f} N m, max |tau_drive| "
          f"{np.max(np.abs(r['tau_drive'])):.2f} N m")
    assert met["settling_time"] <= 5.0
    assert r["t"][-1] - 5.0 >= 30.0
    assert np.max(np.abs(r["phi"][after] - PHI18)) <= 0.2 * DEG
    assert np.max(np.abs(r["speed"][after] - v)) <= 0.01 * v


def test_open_loop_diverges_where_closed_loop_holds(torus_path, ctrl_fmu, turn):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    ol = closed_loop(torus_path, ctrl_fmu, y0, 35.0, 0.005, lambda t: (PHI18, v), closed=False)
    dev = np.abs(ol["phi"] - PHI18)
    doubled = ol["t"][np.argmax(dev > 2.0 * DEG)]
    print(f"\nopen loop: |phi - 18 deg| doubles (2 deg) at t = {doubled:.3f} s, "
          f"max {math.degrees(np.max(dev)):.2f} deg over 35 s; never back within 0.2 deg: "
          f"min over 5..35 s {math.degrees(np.min(dev[ol['t'] >= 5.0])):.2f} deg")
    assert np.max(dev) > 5.0 * DEG
    assert doubled < 1.0
    assert np.min(dev[ol["t"] >= 5.0]) > 0.2 * DEG
    # the torus ran undriven while the (disconnected) controller asked for real torques
    assert np.all(ol["applied_steer"] == 0.0) and np.all(ol["applied_drive"] == 0.0)
    assert np.max(np.abs(ol["tau_steer"])) > 1.0


def test_roll_steps_at_constant_speed(torus_path, ctrl_fmu, turn):
    _, v = turn
    levels = [(0.0, 0.0), (1.0, 15.0), (6.0, -15.0), (11.0, 0.0)]

    def refs(t):
        ref = 0.0
        for ts, lv in levels:
            if t >= ts - 1e-12:
                ref = lv
        return ref * DEG, v

    thd0 = steady.steady_turn_at_speed(paper_wheel(), 0.0, v)[0]
    r = closed_loop(torus_path, ctrl_fmu, [0, 0, 0, 0, 0, 0, thd0, 0.0], 16.0, 0.005, refs)
    assert r["t"][-1] == pytest.approx(16.0)
    lines = []
    for (_, a), (tb, b) in zip(levels[:-1], levels[1:]):
        t_end = tb + 5.0 if tb < 11.0 else 16.0
        met = control.step_metrics(r["t"], r["phi"], tb, t_end, a * DEG, b * DEG,
                                   0.02 * abs(b - a) * DEG)
        lines.append(f"{a:+.0f} -> {b:+.0f} deg: settling (2 %) {met['settling_time']:.3f} s, "
                     f"overshoot {100 * met['overshoot']:.2f} %")
        assert met["settling_time"] < 2.0
        assert met["overshoot"] < 0.20
    err = np.max(np.abs(r["speed"] - v)) / v
    print("\n" + "\n".join(lines) + f"\nmax speed error {100 * err:.3f} % of {v:.4f} m/s, "
          f"max |tau_steer| {np.max(np.abs(r['tau_steer'])):.2f} N m, "
          f"max |tau_drive| {np.max(np.abs(r['tau_drive'])):.2f} N m")
    assert err < 0.01


def test_fmu_equals_the_design_law_on_the_physics_core(torus_path, ctrl_fmu, turn):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    r = closed_loop(torus_path, ctrl_fmu, y0, 3.0, 0.005, lambda t: (PHI18, v))
    c = control.simulate_closed_loop(paper_wheel(), control.make_law(), y0, 3.0, 0.005,
                                     lambda t: (PHI18, v), rtol=1e-8, atol=1e-10)
    assert np.allclose(r["tau_steer"], c["tau_steer"], rtol=1e-6, atol=1e-6)
    assert np.allclose(r["phi"], c["phi"], rtol=0, atol=1e-8)


def test_torque_limit_parameters_are_respected(torus_path, ctrl_fmu, turn):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    r = closed_loop(torus_path, ctrl_fmu, y0, 5.0, 0.005, lambda t: (PHI18, v),
                    ctrl_start={"tau_steer_max": 6.0, "tau_drive_max": 3.0})
    assert np.max(np.abs(r["tau_steer"])) == pytest.approx(6.0)
    assert np.max(np.abs(r["tau_drive"])) <= 3.0


# --------------------------------------------------------------- state, bad input
def _ctrl_run(inst, k0, n, h=0.01):
    rows = []
    for k in range(k0, k0 + n):
        t = k * h
        inst.set(phi=0.3 + 0.001 * k, phi_dot=0.01, theta_dot=-2.4, psi_dot=2.5,
                 speed=0.54 + 0.0001 * k, phi_ref=0.3 if k < 50 else -0.2, speed_ref=0.54)
        rows.append(inst.get("tau_steer", "tau_drive", "phi_ref_filtered"))
        inst.slave.doStep(t, h)
    return rows


def test_state_get_set_and_serialize_continue_bit_for_bit(ctrl_fmu):
    inst = Slave(ctrl_fmu)
    fresh = Slave(ctrl_fmu, "fresh")
    try:
        inst.initialize(phi_ref=0.3, speed_ref=0.54)
        _ctrl_run(inst, 0, 45)
        state = inst.slave.getFMUstate()
        blob = inst.slave.serializeFMUstate(state)
        first = _ctrl_run(inst, 45, 20)  # crosses the reference change at k = 50
        inst.slave.setFMUstate(state)
        assert _ctrl_run(inst, 45, 20) == first
        fresh.initialize()
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        assert _ctrl_run(fresh, 45, 20) == first
        inst.slave.freeFMUstate(state)
    finally:
        inst.close()
        fresh.close()


@pytest.mark.parametrize("name", ["phi", "theta_dot", "speed", "phi_ref", "speed_ref"])
def test_non_finite_input_is_refused_and_the_run_continues(ctrl_fmu, name):
    ref_inst = Slave(ctrl_fmu)
    try:
        ref_inst.initialize(phi_ref=0.3, speed_ref=0.54)
        ref = _ctrl_run(ref_inst, 0, 30)
    finally:
        ref_inst.close()
    inst = Slave(ctrl_fmu)
    try:
        inst.initialize(phi_ref=0.3, speed_ref=0.54)
        rows = _ctrl_run(inst, 0, 15)
        inst.set(**{name: math.nan})
        errors = inst.texts(status=fmi2Error, category="logStatusError")
        assert any(name in m and "finite" in m for m in errors), inst.messages
        assert all(math.isfinite(x) for x in inst.get("tau_steer", "tau_drive"))
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.15, 0.01)
        assert info.value.status == fmi2Discard
        rows += _ctrl_run(inst, 15, 15)  # valid inputs again: as if nothing happened
        assert rows == ref
    finally:
        inst.close()


@pytest.mark.parametrize("step", [0.0, -0.005, math.nan])
def test_bad_step_is_refused_without_losing_state(ctrl_fmu, step):
    inst = Slave(ctrl_fmu)
    try:
        inst.initialize(phi_ref=0.3, speed_ref=0.54)
        _ctrl_run(inst, 0, 10)
        before = inst.get("tau_steer", "tau_drive", "phi_ref_filtered")
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.1, step)
        assert info.value.status == fmi2Discard
        assert any("step size" in m for m in inst.texts(status=fmi2Error))
        assert inst.get("tau_steer", "tau_drive", "phi_ref_filtered") == before
        inst.slave.doStep(0.1, 0.01)  # a corrected call continues
    finally:
        inst.close()


@pytest.mark.parametrize("values, word", [
    ({"m": -20.0}, "must be > 0"),
    ({"castor_angle": 2.0}, "castor_angle"),
    ({"tau_steer_max": -1.0}, "must be > 0"),
    ({"roll_ref_omega": 0.0}, "must be > 0"),
])
def test_invalid_parameters_are_refused_at_initialization(ctrl_fmu, values, word):
    inst = Slave(ctrl_fmu)
    try:
        inst.initialize(**values)
        errors = inst.texts(status=fmi2Error)
        assert any(word in m for m in errors), inst.messages
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.0, 0.01)
        assert info.value.status == fmi2Discard
    finally:
        inst.close()


def test_another_wheel_is_redesigned_at_initialization_and_controlled(torus_path, ctrl_fmu):
    """A heavier wheel with a castor angle: the FMU redesigns the schedule (stdlib) and
    holds that wheel's open-loop unstable steady turn (18 deg, 140 deg/s)."""
    wheel = {"m": 17.0, "castor_angle": 0.05}
    model = paper_wheel(**wheel)
    thd = -140.0 * DEG
    psid = steady.steady_yaw_rates(model, PHI18, thd)[0]
    ev = np.linalg.eigvals(analysis.jacobians(model, (PHI18, 0.0, thd, psid))[0])
    assert np.max(ev.real) > 0.5  # unstable open loop for this wheel too
    v = model.speed(PHI18, thd, psid)
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, thd, psid]
    tor = Slave(torus_path, "torus")
    ctl = Slave(ctrl_fmu, "controller")
    try:
        tor.initialize(**{f"{n}_start": v for n, v in zip(STATE_NAMES, y0)}, **wheel)
        m = tor.get(*MEAS)
        ctl.initialize(phi_ref=PHI18, speed_ref=v, **dict(zip(MEAS, m)), **wheel)
        assert any("redesigned" in msg for msg in ctl.texts(category="logEvents"))
        phis = []
        h = 0.005
        for k in range(int(10.0 / h)):
            m = tor.get(*MEAS)
            ctl.set(**dict(zip(MEAS, m)))
            tau = ctl.get("tau_steer", "tau_drive")
            tor.set(tau_steer=tau[0], tau_drive=tau[1])
            tor.slave.doStep(k * h, h)
            ctl.slave.doStep(k * h, h)
            phis.append(m[0])
        phis = np.array(phis)
        assert np.max(np.abs(phis[int(5.0 / h):] - PHI18)) < 0.2 * DEG
        assert abs(tor.get("speed")[0] - v) < 0.01 * v
    finally:
        tor.close()
        ctl.close()


def test_constant_references_from_start_values_with_simulate_fmu(ctrl_fmu):
    """Alone, with the measured inputs at a steady turn, the torques stay ~0 (a grid node)."""
    wheel = paper_wheel()
    sched = packaged_schedule()
    v = sched["speed_grid"][8]
    thd, psid = steady.steady_turn_at_speed(wheel, PHI18, v)
    res = fmpy.simulate_fmu(str(ctrl_fmu), stop_time=1.0, output_interval=0.01,
                            start_values={"phi": PHI18, "theta_dot": thd, "psi_dot": psid,
                                          "speed": v, "phi_ref": PHI18, "speed_ref": v},
                            output=["tau_steer", "tau_drive", "phi_ref_filtered"])
    assert np.max(np.abs(res["tau_steer"])) < 1e-6
    assert np.max(np.abs(res["tau_drive"])) < 1e-6
    assert np.allclose(res["phi_ref_filtered"], PHI18, rtol=1e-12)


def test_torques_are_computed_in_initialization_mode(ctrl_fmu):
    """Initial unknowns: a master exchanging values in initialization mode sees the torques
    the law gives for the start values, the same as right after initialization."""
    inst = Slave(ctrl_fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.set(phi_ref=0.3, speed_ref=0.54)
        inst.slave.enterInitializationMode()
        inst.set(phi=0.32, phi_dot=0.0, theta_dot=-2.4, psi_dot=2.5, speed=0.54)
        during = inst.get("tau_steer", "tau_drive")
        inst.slave.exitInitializationMode()
        after = inst.get("tau_steer", "tau_drive")
        assert during == after
        assert abs(during[0]) > 0.1  # the roll error of 0.02 rad is acted on
    finally:
        inst.close()


def test_references_outside_the_schedule_are_clamped_with_a_warning(ctrl_fmu):
    from fmpy.fmi2 import fmi2Warning

    inst = Slave(ctrl_fmu)
    try:
        inst.initialize(phi_ref=0.0, speed_ref=0.54, theta_dot=-1.8, speed=0.54)
        for k in range(200):
            inst.set(phi_ref=1.0)  # 57 deg: beyond the 30 deg of the schedule
            inst.slave.doStep(k * 0.01, 0.01)
        warnings = inst.texts(status=fmi2Warning)
        assert sum("clamped" in m for m in warnings) == 1, warnings  # once per episode
        phi_f = inst.get("phi_ref_filtered")[0]
        assert 0.99 * 30 * DEG < phi_f <= 30 * DEG  # heading for the 30 deg limit, not 57
    finally:
        inst.close()


def test_a_step_whose_torques_would_not_be_finite_is_discarded(ctrl_fmu):
    """Outputs are checked after a step only where magnitudes make an overflow possible:
    there (1e308 rad of roll and rad/s of yaw rate give inf - inf = NaN in the steer law)
    the step is discarded with the law's state kept; ordinary magnitudes step with fmi2OK
    and finite torques."""
    inst = Slave(ctrl_fmu)
    try:
        inst.initialize(phi_ref=0.3, speed_ref=0.54)
        _ctrl_run(inst, 0, 10)
        before = inst.get("phi_ref_filtered")
        inst.set(phi=1e308, psi_dot=1e308, phi_ref=-0.2)  # the filter would move
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.1, 0.01)
        assert info.value.status == fmi2Discard
        assert any("not finite" in m and "tau_steer" in m
                   for m in inst.texts(status=fmi2Error)), inst.messages
        assert inst.get("phi_ref_filtered") == before  # the law's state was kept
    finally:
        inst.close()
