"""The no-slip validity monitor in the native RollingTorus (issues 11 and 13): the same
parameters (``mu_road``, ``slip_ends_run``), Boolean output (``no_slip``), warnings, event
times and Discard as the pythonfmu FMU, in Co-Simulation and Model Exchange.

The monitor's definition lives once on the Python side -- ``mu_required`` in the physics
core (``torus_fmu.core.dynamics``), the episode functions ``RollingTorus._monitor`` built from
``TorusModel.contact_force_of`` -- and its C port is tied to it over random states,
torques and roads (like tests/native/test_core.py)."""

from __future__ import annotations

import re
from ctypes import POINTER, c_double

import fmpy
import numpy as np
import pytest
from by_name import assert_close_by_name

from torus_fmu.core.defaults import MU_ROAD
from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS, RollingTorus

from .helpers import DISCARD, ERROR, OK, WARNING, Native
from .test_core import WHEELS, describe_case, random_states

N_PER_WHEEL = 2500
#: a road per wheel of test_core, so that both signs of the monitor's margin occur
ROADS = {"torus": 1.0, "disk": 0.3, "polynomial": 3.0, "polynomial_heavy": 0.05}
OUT = ["phi", "theta_dot", "speed", "mu_required", "F_normal", "no_slip"]


def _python_slave(params: dict) -> RollingTorus:
    """The pythonfmu slave itself (its own _build and compute_outputs), not a re-derivation."""
    slave = RollingTorus(instance_name="tie", resources=None)
    for k, v in params.items():
        setattr(slave, k, v)
    assert slave._build() == []
    return slave


@pytest.mark.parametrize("wheel", list(WHEELS))
def test_monitor_matches_python_over_random_inputs(native_fmu, wheel, rng, seed):
    """The ME event indicator of the monitor (outside and inside an episode), the local
    ``slip_margin`` and the output ``no_slip`` equal the Python definitions (seeded
    sample: the seed is printed and in a failure's message)."""
    params = {**WHEELS[wheel], "mu_road": ROADS[wheel]}
    slave = _python_slave(params)
    rhs = slave.model.make_rhs()
    ys, taus = random_states(rng, N_PER_WHEEL)
    case = describe_case(ys, taus)
    fs = [rhs(list(y), *t) for y, t in zip(ys, taus)]
    py_start = np.array([slave._monitor[0].g(list(y), f) for y, f in zip(ys, fs)])
    py_end = np.array([slave._monitor[1].g(list(y), f) for y, f in zip(ys, fs)])
    py_no_slip = []
    for y, t in zip(ys, taus):
        for name, v in zip(STATE_OUTPUTS, y):
            setattr(slave, name, float(v))
        slave.tau_drive, slave.tau_steer = float(t[0]), float(t[1])
        slave.compute_outputs()
        py_no_slip.append(slave.no_slip)
    with Native(native_fmu("RollingTorus", 2), "ModelExchange", logging=False) as fmu:
        assert fmu.initialize(**params) == OK
        f = fmu.f
        tau_vrs = [fmu.vr["tau_drive"], fmu.vr["tau_steer"]]
        x, z = np.zeros(8), np.zeros(3)
        px, pz = x.ctypes.data_as(POINTER(c_double)), z.ctypes.data_as(POINTER(c_double))

        def sample():
            zs, margins, flags = [], [], []
            for y, t in zip(ys, taus):
                f.setReal(tau_vrs, list(t))
                x[:] = y
                f.setContinuousStates(px, 8)
                f.getEventIndicators(pz, 3)
                zs.append(z[2])  # (phi_margin, F_normal, slip_margin)
                margins.append(fmu.get("slip_margin")[0])
                flags.append(f.getBoolean([fmu.vr["no_slip"]])[0])
            return np.array(zs), np.array(margins), flags

        c_start, c_margin, c_no_slip = sample()
        # enter an episode: an event at a state where the monitor's margin is negative
        k = next(i for i in range(N_PER_WHEEL) if py_start[i] < 0 and abs(ys[i][0]) < 1.1
                 and slave.model.normal_load(ys[i][0], ys[i][5], fs[i][5]) > 0)
        f.setReal(tau_vrs, list(taus[k]))
        x[:] = ys[k]
        f.setContinuousStates(px, 8)
        f.enterEventMode()
        assert not f.newDiscreteStates()[1]  # terminateSimulation
        f.enterContinuousTimeMode()
        c_end, _, _ = sample()
    assert_close_by_name(c_start, py_start, ["slip_margin (indicator, no episode)"],
                         rtol=1e-12, case=case, seed=seed)
    assert_close_by_name(c_margin, c_start, ["slip_margin (local vs indicator)"], rtol=0.0,
                         case=case, seed=seed)
    assert_close_by_name(c_end, py_end, ["slip_margin (indicator, in an episode)"],
                         rtol=1e-12, case=case, seed=seed)
    assert_close_by_name([float(b) for b in c_no_slip], [float(b) for b in py_no_slip],
                         ["no_slip"], rtol=0.0, case=case, seed=seed)
    assert (py_start > 0).any() and (py_start < 0).any()  # both sides of the threshold
    assert any(py_no_slip) and not all(py_no_slip)


def _signal(rows, stop):
    t = [r[0] for r in rows] + [stop]
    drive = [r[1] for r in rows] + [rows[-1][1]]
    sig = np.zeros(2 * len(t) - 2, dtype=[("time", float), ("tau_drive", float),
                                          ("tau_steer", float)])
    # piecewise constant: two rows per change
    k = 0
    for i in range(len(rows)):
        for tt in (t[i], t[i + 1]):
            sig[k] = (tt, drive[i], 0.0)
            k += 1
    return sig


def _run(fmu, start, rows, stop, step=0.01, **kw):
    msgs = []
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=step,
                            input=_signal(rows, stop), start_values=start, output=OUT,
                            debug_logging=True,
                            logger=lambda *a: msgs.append((a[-3], a[-2].decode(),
                                                           a[-1].decode())), **kw)
    return res, msgs


def _same(nat, py):
    """Native and pythonfmu results agree: the flag and the times exactly, the states bit
    for bit in practice (asserted to 1e-12), derived outputs to rounding (hypot)."""
    np.testing.assert_array_equal(nat["time"], py["time"])
    np.testing.assert_array_equal(nat["no_slip"], py["no_slip"])
    for n in OUT[:-1]:
        np.testing.assert_allclose(nat[n], py[n], rtol=1e-12, atol=0, err_msg=n)


def _warnings(msgs):
    return [m for s, c, m in msgs if s == WARNING and "no-slip" in m]


#: a leaned wheel driven forward on a slippery road: mu_required rises through mu_road
#: inside communication steps, twice (episodes start, end and start again)
LEANED = {"phi_start": 0.3, "psi_dot_start": 1.0, "mu_road": 0.25}


@pytest.mark.parametrize("version", (2, 3))
def test_episodes_located_and_warned_like_pythonfmu(native_fmu, built_fmus, version):
    rows = [(0.0, -10.0)]
    nat, nmsg = _run(native_fmu("RollingTorus", version), LEANED, rows, 2.0)
    py, pmsg = _run(built_fmus["RollingTorus"].fmu, LEANED, rows, 2.0)
    _same(nat, py)
    warned = _warnings(nmsg)
    assert len(warned) >= 2 and warned == _warnings(pmsg)  # same texts (times, values)
    ends = [m for s, c, m in nmsg if "holds again" in m]
    assert ends == [m for s, c, m in pmsg if "holds again" in m]
    assert len(ends) in (len(warned), len(warned) - 1)  # warned once per episode
    t0 = float(re.match(r"t = (\S+) s", warned[0]).group(1))
    assert 1.2 < t0 < 1.21 and round(t0 / 0.01) * 0.01 != t0  # located inside a step
    assert nat["no_slip"][0] and not nat["no_slip"].all()


def test_large_drive_torque_flags_and_warns_once(native_fmu, built_fmus):
    """A drive torque of -100 N m from 0.5 s to 1.5 s needs mu_required of about 2 on a
    dry road: no_slip is false while it lasts, one warning (at the input change, 0.5 s),
    the episode ends when the torque goes; the wheel keeps rolling (default: warn only)."""
    rows = [(0.0, 0.0), (0.5, -100.0), (1.5, 0.0)]
    nat, nmsg = _run(native_fmu("RollingTorus", 2), {}, rows, 2.0)
    py, pmsg = _run(built_fmus["RollingTorus"].fmu, {}, rows, 2.0)
    warned = _warnings(nmsg)
    assert len(warned) == 1 and warned == _warnings(pmsg)
    assert warned[0].startswith("t = 0.5 s: the no-slip assumption does not hold (mu_required")
    assert f"mu_road = {MU_ROAD!r}" in warned[0]
    assert "slip_ends_run = true ends the run" in warned[0]
    # (fmpy records the outputs at t after the step that ends there: the inputs of t - h)
    during = (nat["time"] > 0.5 + 1e-9) & (nat["time"] < 1.5 + 1e-9)
    assert not nat["no_slip"][during].any() and nat["no_slip"][~during].all()
    assert (nat["mu_required"][during] > MU_ROAD).all()
    assert nat["time"][-1] == 2.0
    _same(nat, py)


@pytest.mark.parametrize("rows,start", [([(0.0, -10.0)], LEANED),
                                        ([(0.0, 0.0), (0.5, -100.0)], {})])
def test_slip_ends_run_discards_at_the_same_time_as_pythonfmu(native_fmu, built_fmus, rows,
                                                              start):
    start = {**start, "slip_ends_run": True}
    nat, nmsg = _run(native_fmu("RollingTorus", 2), start, rows, 2.0)
    py, pmsg = _run(built_fmus["RollingTorus"].fmu, start, rows, 2.0)
    end = [m for s, c, m in nmsg if s == DISCARD and "no-slip assumption fails" in m]
    pend = [m for s, c, m in pmsg if s == DISCARD and "no-slip assumption fails" in m
            and c == "logEvents"]
    assert len(end) == 1 and end == pend  # the same message: the same time and state
    t_event = float(re.search(r"at t = (\S+) s", end[0]).group(1))
    # the native FMU's last row is at the event (fmi2LastSuccessfulTime = event time)
    assert nat["time"][-1] == t_event < 2.0
    # pythonfmu reports the step start as the last successful time (wrapper limitation)
    assert py["time"][-1] <= t_event < py["time"][-1] + 0.01 + 1e-12
    assert not _warnings(nmsg)


def test_default_road_leaves_results_unchanged(native_fmu):
    """With the defaults the monitor never fires on an ordinary manoeuvre and does not
    perturb the integration: bit-identical to the same run on a road it cannot exceed."""
    from .test_rolling_torus import MANOEUVRE, _signals

    sig = _signals(MANOEUVRE.inputs, 5.0)
    kw = dict(stop_time=5.0, output_interval=0.01, input=sig, output=list(STATE_OUTPUTS)
              + ["no_slip"])
    fmu = str(native_fmu("RollingTorus", 2))
    default = fmpy.simulate_fmu(fmu, **kw)
    grippy = fmpy.simulate_fmu(fmu, start_values={"mu_road": 1e9}, **kw)
    assert default["no_slip"].all()
    for n in STATE_OUTPUTS:
        np.testing.assert_array_equal(default[n], grippy[n], err_msg=n)


def test_model_exchange_monitor_agrees_with_co_simulation(native_fmu):
    rows = [(0.0, -10.0)]
    cs, cmsg = _run(native_fmu("RollingTorus", 2), {**LEANED, "tolerance": 1e-10}, rows, 2.0)
    me, mmsg = _run(native_fmu("RollingTorus", 2), LEANED, rows, 2.0,
                    fmi_type="ModelExchange", relative_tolerance=1e-10)

    def times(msgs):
        return [float(re.match(r"t = (\S+) s", m).group(1)) for m in _warnings(msgs)]

    assert len(times(mmsg)) == len(times(cmsg)) >= 2
    np.testing.assert_allclose(times(mmsg), times(cmsg), rtol=0, atol=1e-6)
    # slip_ends_run: ME terminates at the event
    start = {**LEANED, "slip_ends_run": True}
    me, _ = _run(native_fmu("RollingTorus", 2), start, rows, 2.0, fmi_type="ModelExchange",
                 relative_tolerance=1e-10)
    assert abs(me["time"][-1] - times(cmsg)[0]) < 1e-6


def test_boolean_variables_statuses(native_fmu):
    with Native(native_fmu("RollingTorus", 2)) as f:
        b = f.vr["slip_ends_run"]
        assert f.call("getBoolean", [b])[1] == [False]
        assert f.call("setBoolean", [b], [True])[0] == OK
        assert f.call("getBoolean", [b, f.vr["no_slip"]])[1] == [True, True]
        assert f.call("getBoolean", [f.vr["phi"]])[0] == ERROR  # a Real
        assert "no Boolean variable with value reference" in f.texts(ERROR)[-1]
        assert f.call("getReal", [f.vr["no_slip"]])[0] == ERROR
        assert f.call("setBoolean", [f.vr["no_slip"]], [False])[0] == ERROR
        assert "calculated output" in f.texts(ERROR)[-1]
        assert f.initialize(tau_drive=-200.0) == ERROR  # slipping at the start, and set
        assert any("no-slip assumption fails at the initial state" in m
                   for m in f.texts(ERROR))
        assert f.call("reset")[0] == OK
        assert f.call("getBoolean", [b])[1] == [False]
        # warn only (default): initialization warns at the start time
        f.f.setupExperiment(startTime=0.25)
        assert f.set(tau_drive=-200.0) == OK
        f.f.enterInitializationMode()
        assert f.f.dll.fmi2ExitInitializationMode(f.f.component) == WARNING
        assert f.texts(WARNING)[-1].startswith("t = 0.25 s: the no-slip assumption")
        assert f.call("setBoolean", [b], [False])[0] == ERROR  # fixed after initialization
        assert f.call("getBoolean", [f.vr["no_slip"]])[1] == [False]
        assert f.step_status(0.25, 0.01) == OK  # the episode goes on: not warned again
        assert len([m for m in f.texts(WARNING) if "no-slip" in m]) == 1
    with Native(native_fmu("RollingTorus", 3)) as f:
        assert f.call("getBoolean", [f.vr["no_slip"]])[1] == [True]
        assert f.call("setBoolean", [f.vr["slip_ends_run"]], [True])[0] == OK
        assert f.call("getBoolean", [f.vr["slip_ends_run"]])[1] == [True]
        assert f.call("getBoolean", [f.vr["m"]])[0] == ERROR


def test_monitor_state_is_part_of_the_fmu_state(native_fmu):
    """Restoring an FMU state inside an episode restores the episode (no second warning
    for the same episode, the same end)."""
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.initialize(**LEANED, tau_drive=-10.0) == OK
        t = 0.0
        while not _count(f):
            assert f.do_step(t, 0.01)[0] == OK
            t = round(t + 0.01, 10)
        blob = f.f.serializeFMUstate(f.f.getFMUstate())
        n0 = len(f.messages)
        ref = [(f.step_status(t + 0.01 * k, 0.01), f.get("phi")[0]) for k in range(30)]
        n1 = len(f.messages)
        f.f.setFMUstate(f.f.deSerializeFMUstate(blob))
        again = [(f.step_status(t + 0.01 * k, 0.01), f.get("phi")[0]) for k in range(30)]
        assert again == ref
        assert f.messages[n1:] == f.messages[n0:n1]  # the same episode end, nothing more
        assert any("holds again" in m for _, _, m in f.messages[n0:n1])


def _count(f) -> int:
    return len([m for m in f.texts(WARNING) if "no-slip" in m])
