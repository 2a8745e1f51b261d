"""The ManoeuvreController FMU (pythonfmu, FMI 2.0 CS) through fmpy: it validates, carries
its plan and nothing of the host, equals the core's tracking law step by step (the
handover included), and refuses a plan resource someone edited, with the reason."""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import scipy.integrate
from fmpy.fmi2 import fmi2Discard
from fmpy.validation import validate_fmu

from torus_fmu.analysis.tracking_design import design_tracking, wheel_model
from torus_fmu.core.control_law import GainSchedule, SteeringLaw, packaged_schedule
from torus_fmu.core.defaults import TAU_DRIVE_MAX, TAU_STEER_MAX
from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.core.tracking_law import PLAN_FILE, STATES, TrackingLaw, TrackingPlan
from torus_fmu.cosim.fmi_driver import Slave
from torus_fmu.fmu.build import build_manoeuvre_controller

INPUTS = ("phi", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot", "speed")


def pulse_plan() -> dict:
    """Straight rolling at 3 m/s with a steer pulse, 0.3 s: the plan's design (pose
    tracked)."""
    rhs = wheel_model().make_rhs()
    n, h = 15, 0.02
    torques = np.zeros((n, 2))
    torques[:5, 1] = 0.6
    torques[5:10, 1] = -0.6
    y = [0.0] * len(STATE_NAMES)
    y[STATE_NAMES.index("theta_dot")] = -10.0
    states = [np.array(y)]
    for u in torques:
        sol = scipy.integrate.solve_ivp(lambda t, z, u=u: rhs(list(z), u[0], u[1]), (0.0, h),
                                        states[-1], rtol=1e-11, atol=1e-12)
        states.append(sol.y[:, -1])
    return design_tracking(np.linspace(0.0, n * h, n + 1), np.array(states), torques,
                           fixed=("psi", "y"), name="pulse")


@pytest.fixture(scope="module")
def plan_data():
    return pulse_plan()


@pytest.fixture(scope="module")
def ctrl_fmu(plan_data, tmp_path_factory):
    d = tmp_path_factory.mktemp("manoeuvre")
    path = d / "pulse.json"
    path.write_text(json.dumps(plan_data))
    return build_manoeuvre_controller(path, d / "fmu").fmu


def test_validates_clean_and_carries_its_plan(ctrl_fmu, plan_data):
    assert validate_fmu(str(ctrl_fmu)) == []
    with zipfile.ZipFile(ctrl_fmu) as z:
        names = z.namelist()
        (res,) = [n for n in names if n.endswith("/" + PLAN_FILE)]
        assert res.startswith("resources/_tfcore_")
        assert json.loads(z.read(res)) == plan_data
        sources = {n: z.read(n).decode() for n in names
                   if n.startswith("resources/") and n.endswith(".py") and "/pythonfmu/" not in n}
    assert any(n.endswith("/tracking_law.py") for n in sources)
    for name, src in sources.items():  # standard library only, none of the host's package
        for node in ast.walk(ast.parse(src)):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0
                    else [])
            for mod in mods:
                top = mod.split(".")[0]
                assert top in sys.stdlib_module_names or top == "pythonfmu" or \
                    top.startswith("_tfcore_"), (name, mod)


def test_the_fmu_is_the_core_law_along_the_plan_and_after_the_handover(ctrl_fmu, plan_data,
                                                                        rng):
    plan = TrackingPlan(plan_data)
    steady = SteeringLaw(GainSchedule(packaged_schedule()), TAU_STEER_MAX, TAU_DRIVE_MAX)
    law = TrackingLaw(plan, TAU_DRIVE_MAX, TAU_STEER_MAX, steady)
    inst = Slave(ctrl_fmu, "controller")
    h = 0.005
    try:
        inst.initialize()
        assert not inst.errors(), inst.messages
        worst = 0.0
        for k in range(100):  # the plan's 0.3 s, then 0.2 s of the steady-turn law
            t = k * h
            y = [float(v) for v in plan.state_at(t)]
            y = [v + 0.01 * e for v, e in zip(y, rng.normal(size=len(y)))]
            y[1] = 0.0  # theta: not an input
            speed = 3.0 + 0.01 * rng.normal()
            inst.set(**{n: y[STATES.index(n)] for n in INPUTS if n != "speed"}, speed=speed)
            got = inst.get("tau_drive", "tau_steer", *(f"{s}_plan" for s in STATES),
                           "plan_active")
            want = law.output(t, y, speed)
            assert got[2:10] == pytest.approx(plan.state_at(t), abs=1e-12)
            assert got[10] == (1.0 if law.on_plan(t) else 0.0)
            worst = max(worst, abs(got[0] - want[0]), abs(got[1] - want[1]))
            law.advance(t, h, y, speed)
            assert inst.step(h) == 0, inst.messages
        assert worst < 1e-12
        assert law.handed_over
        assert any("handed over" in m for m in inst.texts()), inst.messages
    finally:
        inst.close()


def _edited(ctrl_fmu, tmp_path, edit) -> str:
    out = tmp_path / "ManoeuvreController.fmu"
    with zipfile.ZipFile(ctrl_fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename.endswith("/" + PLAN_FILE):
                data = edit(data)
                if data is None:
                    continue
            dst.writestr(item, data)
    return str(out)


def _nan_gain(data: bytes) -> bytes:
    plan = json.loads(data)
    plan["gains"][3][1][0] = math.inf
    return json.dumps(plan).encode()


_HOST = """
import json, sys
from fmpy.fmi1 import FMICallException
from torus_fmu.cosim.fmi_driver import Slave
inst = Slave(sys.argv[1], "controller")
inst.initialize()
try:
    inst.slave.doStep(0.0, 0.005)
    step = 0
except FMICallException as exc:
    step = exc.status
print(json.dumps({"errors": inst.errors(), "step": step}))
inst.close()
"""


@pytest.mark.parametrize("edit, words", [
    (_nan_gain, "gains[3][1]: every entry must be a finite number"),
    (lambda data: data[: len(data) // 2], "not valid JSON"),
    (lambda data: None, "cannot read the plan"),
], ids=["infinite-gain", "truncated", "missing"])
def test_an_edited_plan_resource_fails_initialization_with_the_reason(ctrl_fmu, tmp_path,
                                                                     edit, words):
    """In a host of its own: the edited FMU has the original's module names (pythonfmu
    shares the host's modules, the first imported wins), as it would in a user's tool."""
    fmu = _edited(ctrl_fmu, tmp_path, edit)
    out = subprocess.run([sys.executable, "-c", _HOST, fmu], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert any("the tracking plan is unusable" in m and words in m for m in res["errors"]), res
    assert res["step"] == fmi2Discard


def _run(inst, k0: int, n: int, h: float = 0.005) -> list[list[float]]:
    rows = []
    for k in range(k0, k0 + n):
        inst.set(phi=0.001 * k, psi=0.002, x=3.0 * k * h, y=0.001, phi_dot=0.01,
                 theta_dot=-10.0 + 0.001 * k, psi_dot=0.02, speed=3.0 + 0.0003 * k)
        rows.append(inst.get("tau_drive", "tau_steer", "phi_plan", "plan_active"))
        inst.slave.doStep(k * h, h)
    return rows


@pytest.mark.parametrize("k0", [55, 62], ids=["before-the-handover", "after-it"])
def test_state_get_set_and_serialize_continue_bit_for_bit(ctrl_fmu, k0):
    """A state saved on the plan, 5 steps before its end (0.3 s), or 2 steps after the
    handover (the torques' difference decaying): the continuation is the same after
    restoring it, in the instance and in a fresh one."""
    inst = Slave(ctrl_fmu, "controller")
    fresh = Slave(ctrl_fmu, "fresh")
    try:
        inst.initialize()
        _run(inst, 0, k0)
        state = inst.slave.getFMUstate()
        blob = inst.slave.serializeFMUstate(state)
        first = _run(inst, k0, 20)
        assert first[-1][3] == 0.0 and (first[0][3] == 1.0) == (k0 < 60)
        inst.slave.setFMUstate(state)
        assert _run(inst, k0, 20) == first
        fresh.initialize()
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        assert _run(fresh, k0, 20) == first
        inst.slave.freeFMUstate(state)
    finally:
        inst.close()
        fresh.close()


@pytest.mark.parametrize("name", ["phi", "y", "theta_dot", "speed"])
def test_a_non_finite_input_is_refused_and_the_run_continues(ctrl_fmu, name):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Error

    ref_inst = Slave(ctrl_fmu, "reference")
    try:
        ref_inst.initialize()
        ref = _run(ref_inst, 0, 80)
    finally:
        ref_inst.close()
    inst = Slave(ctrl_fmu, "controller")
    try:
        inst.initialize()
        rows = _run(inst, 0, 40)
        inst.set(**{name: math.nan})
        errors = inst.texts(status=fmi2Error)
        assert any(name in m and "finite" in m for m in errors), inst.messages
        assert all(math.isfinite(x) for x in inst.get("tau_drive", "tau_steer"))
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(40 * 0.005, 0.005)
        assert info.value.status == fmi2Discard
        rows += _run(inst, 40, 40)  # valid inputs again: as if nothing happened
        assert rows == ref
    finally:
        inst.close()


@pytest.mark.parametrize("values, words", [
    ({"tau_steer_max": -1.0}, "must be > 0"),
    ({"handover_blend": 0.0}, "must be > 0"),
    ({"roll_ref_omega": -5.0}, "must be > 0"),
])
def test_invalid_parameters_are_refused(ctrl_fmu, values, words):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Error

    inst = Slave(ctrl_fmu, "controller")
    try:
        try:
            inst.initialize(**values)
        except FMICallException:
            pass  # refused at the set call or at initialization: either says why
        errors = inst.texts(status=fmi2Error)
        assert any(words in m and next(iter(values)) in m for m in errors), inst.messages
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(0.0, 0.005)
        assert info.value.status in (fmi2Discard, fmi2Error)
    finally:
        inst.close()


def test_a_plan_ending_outside_the_steady_schedule_is_warned_of(tmp_path):
    """A plan that ends at 5 m/s (the schedule reaches 4 m/s): initialization says what the
    handover will hold instead."""
    from fmpy.fmi2 import fmi2Warning

    data = pulse_plan()
    data["final"] = {"phi": 0.0, "speed": 5.0}
    path = tmp_path / "fast.json"
    path.write_text(json.dumps(data))
    fmu = build_manoeuvre_controller(path, tmp_path / "fmu").fmu
    inst = Slave(fmu, "controller")
    try:
        inst.initialize()
        warnings = inst.texts(status=fmi2Warning)
        assert any("outside the steady-turn law's schedule" in m and "speed = 4.0" in m
                   for m in warnings), inst.messages
    finally:
        inst.close()
