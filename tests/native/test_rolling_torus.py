"""Native RollingTorus (FMI 2.0): same trajectories as the pythonfmu FMU, Model Exchange
agrees with Co-Simulation, FMI statuses at the call that brings a bad value, events
located in time, FMU states bit-exact, logging per category, the checkers' verdicts."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest
from by_name import assert_results_close
from external_tools import FMU_CHECK_MISSING, fmu_check
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
from fmpy.validation import validate_fmu

from torus_fmu.core.defaults import PHI_MAX
from torus_fmu.fmu.build import _rolling_torus_manoeuvre
from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS
from torus_fmu.native.make import VERSIONS

from .helpers import DISCARD, ERROR, OK, WARNING, Native

#: the FMU Compliance Checker ($TORUS_FMUCHECK, or shared/tools beside the repository)
FMU_CHECK = fmu_check() or Path("fmuCheck.linux64 (not found)")
ANGLES = ("phi", "theta", "psi")


def _signals(rows, stop):
    names = sorted({k for _, v in rows for k in v})
    cur = {k: 0.0 for k in names}
    out = []
    for i, (t, vals) in enumerate(rows):
        if i:
            out.append((t, *[cur[k] for k in names]))
        cur.update(vals)
        out.append((t, *[cur[k] for k in names]))
    out.append((stop, *[cur[k] for k in names]))
    return np.array(out, dtype=[("time", float)] + [(k, float) for k in names])


MANOEUVRE = _rolling_torus_manoeuvre()
SCENARIOS = {
    # the FMI cross-check manoeuvre of the build (inputs change every 0.5 s)
    "cross_check_10ms": (MANOEUVRE.inputs, 5.0, 0.01, {}),
    "cross_check_1ms": (MANOEUVRE.inputs, 5.0, 0.001, {}),
    # long communication steps: extrapolation (GBS) path of the stepper
    "cross_check_100ms": (MANOEUVRE.inputs, 5.0, 0.1, {}),
    # polynomial profile, castor, leaned start, steering
    "polynomial_castor": ([(0.0, {"tau_steer": 0.3, "tau_drive": 0.5}),
                           (1.0, {"tau_steer": -0.6})], 3.0, 0.02,
                          {"k2": 0.5, "k4": -0.1, "castor_angle": 0.2, "phi_start": 0.2,
                           "psi_dot_start": 0.5}),
    # the wheel falls: an event inside a communication step
    "fall": ([(0.0, {"tau_steer": 0.0})], 2.0, 0.05, {"phi_start": 0.3, "theta_dot_start": 0.0}),
    # undriven leaned rolling (the paper's periodic motions), disk profile
    "disk_free": ([(0.0, {"tau_drive": 0.0})], 4.0, 0.01,
                  {"rho": 0.0, "r": 0.3, "phi_start": 0.4, "theta_dot_start": -8.0,
                   "psi_dot_start": 1.0}),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_trajectories_match_pythonfmu(native_fmu, built_fmus, name):
    rows, stop, step, start = SCENARIOS[name]
    sig = _signals(rows, stop)
    kw = dict(stop_time=stop, output_interval=step, input=sig, start_values=start,
              output=list(STATE_OUTPUTS))
    nat = fmpy.simulate_fmu(str(native_fmu("RollingTorus", 2)), **kw)
    py = fmpy.simulate_fmu(str(built_fmus["RollingTorus"].fmu), **kw)
    assert len(nat) == len(py)
    # at a terminal event pythonfmu reports the step start as the last successful time,
    # the native FMU the event time (fmpy writes its last row there); the states agree
    np.testing.assert_array_equal(nat["time"][:-1], py["time"][:-1])
    for n in ANGLES:
        assert np.max(np.abs(nat[n] - py[n])) <= 1e-9, n
    assert_results_close(nat, py, STATE_OUTPUTS, rtol=1e-9, atol=1e-9)
    if name == "fall":
        assert py["time"][-2] < nat["time"][-1] < py["time"][-2] + step  # the event time
        assert abs(abs(nat["phi"][-1]) - start.get("phi_max", PHI_MAX)) < 1e-9


def test_model_exchange_agrees_with_co_simulation(native_fmu):
    fmu = str(native_fmu("RollingTorus", 2))
    sig = _signals(MANOEUVRE.inputs, 5.0)
    kw = dict(stop_time=5.0, output_interval=0.01, input=sig, output=list(STATE_OUTPUTS))
    cs = fmpy.simulate_fmu(fmu, start_values={"tolerance": 1e-11}, **kw)
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", relative_tolerance=1e-11, **kw)
    # fmpy's ME result has two rows at each input change (time events): keep the first
    _, first = np.unique(me["time"], return_index=True)
    me = me[first]
    np.testing.assert_allclose(me["time"], cs["time"], rtol=0, atol=1e-12)
    for n in ANGLES:
        assert np.max(np.abs(cs[n] - me[n])) < 1e-6, n
    # the fall: CVode's root finder and the stepper's bisection find the same event
    start = {"phi_start": 0.3, "theta_dot_start": 0.0}
    cs = fmpy.simulate_fmu(fmu, stop_time=2.0, output_interval=0.01, start_values=start)
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", stop_time=2.0, output_interval=0.01,
                           start_values=start, relative_tolerance=1e-10)
    assert abs(cs["time"][-1] - me["time"][-1]) < 1e-6
    assert cs["time"][-1] < 0.6


# ------------------------------------------------------------------ statuses
def test_bad_values_get_error_at_the_call(native_fmu):
    """fmi2Error at the call that brings a bad value, nothing of the call set; as in the
    pythonfmu FMU (torus_fmu.fmu.status), the refused value stays pending until a valid
    one of the same variable is set: it blocks initialization or the next step."""
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.set(r=-0.1) == ERROR
        assert "r = -0.10000000000000001 refused: must be >= 0" in f.texts(ERROR)[-1]
        assert "initialization fails until a valid value is set" in f.texts(ERROR)[-1]
        assert f.set(phi_max=2.0) == ERROR
        assert f.set(tolerance=0.0) == ERROR
        assert f.set(m=math.nan) == ERROR
        assert f.set(z=1.0) == ERROR and "calculated output" in f.texts(ERROR)[-1]
        assert f.get("r", "phi_max", "m") == [0.2, 1.2, 14.7]  # values kept
        assert f.initialize() == ERROR
        assert ("refused set call(s): r (its last value was refused); m (its last value was "
                "refused); phi_max (its last value was refused); tolerance") in \
            f.texts(ERROR)[-1]
        assert f.call("reset")[0] == OK
        assert f.set(r=-0.1) == ERROR and f.set(r=0.25) == OK  # corrected: not pending
        assert f.set(phi_start=1.6) == ERROR and "|phi_start| < pi/2" in f.texts(ERROR)[-1]
        assert f.set(phi_start=0.2, psi_dot_start=0.7) == OK
        assert f.get("phi", "psi_dot") == [0.2, 0.7]  # read as their start before a step
        assert f.initialize(phi_start=0.1) == OK
        assert f.get("r", "phi", "psi_dot") == [0.25, 0.1, 0.7]
        assert f.set(tau_drive=math.inf) == ERROR
        assert f.set(tau_drive=1.0, tau_steer=math.nan) == ERROR
        assert f.get("tau_drive", "tau_steer") == [0.0, 0.0]  # all or nothing
        assert f.set(m=2.0) == ERROR and "fixed parameter" in f.texts(ERROR)[-1]
        assert f.set(phi=0.3) == ERROR  # after initialization: refused, not pending
        assert f.call("setReal", [9999], [1.0])[0] == ERROR
        assert f.call("getReal", [9999])[0] == ERROR
        assert f.do_step(0.0, 0.01)[0] == ERROR
        assert "invalid input(s): tau_drive (its last value was refused); tau_steer" in \
            f.texts(ERROR)[-1]
        assert f.set(tau_drive=1.0) == OK
        assert f.do_step(0.0, 0.01)[0] == ERROR  # tau_steer still pending
        assert f.set(tau_steer=0.0) == OK
        assert f.do_step(0.0, 0.01)[0] == OK
        assert f.get("phi")[0] != 0.1


@pytest.mark.parametrize("version", VERSIONS)
def test_setting_a_state_output_blocks_initialization(native_fmu, version):
    """A state output set before initialization ends (the old way to give the initial
    state) is refused with fmi2Error naming its start parameter, and initialization fails
    (as in the pythonfmu FMU): the FMU never runs silently from another initial state."""
    with Native(native_fmu("RollingTorus", version)) as f:
        assert f.set(phi=0.3) == ERROR
        assert "set phi_start instead" in f.texts(ERROR)[-1]
        assert f.set(phi_start=0.3) == OK  # does not undo the refused set
        assert f.initialize() == ERROR
        assert ("phi (its initial value is the parameter phi_start: set phi_start instead)"
                in f.texts(ERROR)[-1])
        assert f.do_step(0.0, 0.01)[0] == ERROR
        assert f.call("reset")[0] == OK
        assert f.initialize(phi_start=0.3) == OK
        assert f.get("phi") == [0.3]


def test_state_output_start_values_through_fmpy(native_fmu, built_fmus):
    """What a user sees who gives a state output a start value, in both FMUs: fmpy's
    ``simulate_fmu`` refuses it itself (the outputs are calculated in both model
    descriptions); a master that sets it anyway (torus_fmu.cosim.Master over fmpy) gets
    the FMU's refusal naming ``phi_start`` and nothing is simulated -- the native FMU
    fails the set call (fmi2Error: set-up fails), the pythonfmu FMU (whose set calls can
    only return fmi2OK) does not initialize (every step Discard). The documented way
    (``phi_start``) gives the same start in both."""
    from torus_fmu.cosim import Master, Unit

    fmus = {"native": native_fmu("RollingTorus", 2), "pythonfmu": built_fmus["RollingTorus"].fmu}
    for fmu in fmus.values():
        with pytest.raises(Exception, match="start values for the following variables could "
                           "not be set: phi"):
            fmpy.simulate_fmu(str(fmu), stop_time=0.1, start_values={"phi": 0.1})
    inputs = {"torus.tau_drive": 0.0, "torus.tau_steer": 0.0}
    with pytest.raises(RuntimeError, match=r"fmi2SetReal failed with status 3 .*phi is a "
                       r"calculated output.*set phi_start instead.*initialization fails"):
        with Master([Unit("torus", fmus["native"], {"phi": 0.1})], [], 0.01) as m:
            m.simulate(0.1, inputs=inputs)
    with Master([Unit("torus", fmus["pythonfmu"], {"phi": 0.1})], [], 0.01) as m:
        res = m.simulate(0.1, inputs=inputs)
    assert res.status == "discard" and res.steps == 0
    assert "set phi_start = 0.1 instead" in res.message
    for fmu in fmus.values():
        res = fmpy.simulate_fmu(str(fmu), stop_time=0.1, start_values={"phi_start": 0.1})
        assert res["phi"][0] == 0.1 and res["time"][-1] == pytest.approx(0.1)


@pytest.mark.parametrize("start,text", [
    ({"r": 0.0, "rho": 0.0}, "r + rho must be > 0"),
    ({"phi_start": 1.3}, "at or beyond phi_max"),
    ({"k2": -3.0}, "curvature radius"),
    ({"theta_dot_start": -200.0, "phi_dot_start": 80.0, "phi_start": 0.5}, "no normal load"),
])
def test_invalid_configuration_errors_at_exit_initialization(native_fmu, start, text):
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.initialize(**start) == ERROR
        assert any(text in m for m in f.texts(ERROR))
        assert f.do_step(0.0, 0.01)[0] == ERROR  # not allowed in the error state
        assert f.call("reset")[0] == OK  # reset recovers
        assert f.initialize() == OK
        assert f.do_step(0.0, 0.01)[0] == OK


def test_bad_steps_are_refused_with_the_state_kept(native_fmu):
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.initialize(phi_start=0.05) == OK
        assert f.do_step(0.0, 0.1)[0] == OK
        before = f.get(*STATE_OUTPUTS)
        for t, h in ((0.1, 0.0), (0.1, -0.01), (0.1, math.nan), (0.1, math.inf), (0.3, 0.1),
                     (0.1, 2e5)):
            assert f.do_step(t, h)[0] == ERROR, (t, h)
            assert f.get(*STATE_OUTPUTS) == before
        assert any("step size 0 must be finite and > 0" in m for m in f.texts(ERROR))
        assert any("not the last communication point" in m for m in f.texts(ERROR))
        assert any("more than 2000 internal steps" in m for m in f.texts(ERROR))
        assert f.do_step(0.1, 0.1)[0] == OK
        assert f.f.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.2, abs=1e-15)


def test_event_discard_and_last_successful_time(native_fmu):
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.initialize(phi_start=0.3, theta_dot_start=0.0) == OK
        t, st = 0.0, OK
        while st == OK:
            st = f.do_step(t, 0.25)[0]
            t += 0.25
        assert st == DISCARD
        te = f.f.getRealStatus(fmi2LastSuccessfulTime)
        assert t - 0.25 < te < t  # the event time, inside the last step
        assert f.f.getBooleanStatus(fmi2Terminated)
        phi = f.get("phi")[0]
        assert abs(phi) == pytest.approx(1.2, abs=1e-9)  # outputs at the event
        assert any("fell over" in m for m in f.texts(DISCARD))
        assert f.do_step(t, 0.25)[0] == ERROR  # terminated


def test_overflow_fails_with_error_and_reset_recovers(native_fmu):
    with Native(native_fmu("RollingTorus", 2)) as f:
        assert f.initialize() == OK
        assert f.set(tau_drive=1e200, tau_steer=-1e200) == OK
        assert f.do_step(0.0, 0.01)[0] == ERROR
        assert all(math.isfinite(v) for v in f.get(*STATE_OUTPUTS))  # last valid state
        assert f.call("reset")[0] == OK
        assert f.initialize() == OK and f.do_step(0.0, 0.01)[0] == OK


def test_wrong_guid_is_refused(native_fmu):
    from fmpy.fmi2 import FMU2Slave

    from .helpers import extracted

    unzip, md = extracted(native_fmu("RollingTorus", 2))
    s = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzip,
                  modelIdentifier="RollingTorus", instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        s.instantiate()


# ------------------------------------------------------------------ FMU state
def test_fmu_state_bit_exact(native_fmu):
    fmu = native_fmu("RollingTorus", 2)
    with Native(fmu) as a, Native(fmu) as b:
        assert a.initialize(phi_start=0.1, psi_dot_start=0.4) == OK
        t = 0.0
        for k in range(30):
            a.set(tau_steer=0.01 * k)
            assert a.do_step(t, 0.033)[0] == OK
            t += 0.033
        state = a.f.getFMUstate()
        blob = a.f.serializeFMUstate(state)

        def continuation(f):
            out = []
            for k in range(40):
                f.set(tau_steer=-0.02 * k)
                assert f.do_step(t + 0.07 * k, 0.07)[0] == OK
                out.append(f.get(*STATE_OUTPUTS, "F_normal", "energy"))
            return out

        ref = continuation(a)
        a.f.setFMUstate(state)
        assert continuation(a) == ref  # bit for bit
        a.f.freeFMUstate(state)
        # a serialized state continues bit for bit in another instance
        assert b.initialize() == OK
        restored = b.f.deSerializeFMUstate(blob)
        b.f.setFMUstate(restored)
        assert continuation(b) == ref
        b.f.freeFMUstate(restored)
        bad = bytes(blob[:8]) + b"x" * (len(blob) - 8)
        assert b.call("deSerializeFMUstate", bad)[0] == ERROR
        assert b.call("deSerializeFMUstate", bytes(blob[:-1]))[0] == ERROR


# ------------------------------------------------------------------ logging
def test_logging_per_category(native_fmu):
    fmu = native_fmu("RollingTorus", 2)
    with Native(fmu, logging=False) as f:
        assert f.initialize(phi_start=0.3, theta_dot_start=0.0) == OK
        f.do_step(0.0, 1.0)
        assert f.texts(category="logEvents") == []  # logging off: no events
        assert f.set(tau_drive=math.nan) == ERROR
        assert f.texts(ERROR)  # errors always reach the importer
    with Native(fmu, logging=False) as f:
        f.call("setDebugLogging", True, ["logEvents"])
        assert f.initialize(phi_start=0.3, theta_dot_start=0.0) == OK
        assert any("initialized" in m for m in f.texts(category="logEvents"))
        assert f.do_step(0.0, 1.0)[0] == DISCARD
        assert any("fell over" in m for m in f.texts(category="logEvents"))
        assert f.call("setDebugLogging", True, ["noSuchCategory"])[0] == ERROR
    with Native(fmu, logging=True) as f:
        f.call("setupExperiment", True, 5.0, 0.0)  # tolerance out of (0, 1): ignored
        assert f.texts(WARNING)


# ------------------------------------------------------------------ checkers
def test_fmpy_validate(native_fmu):
    assert validate_fmu(str(native_fmu("RollingTorus", 2))) == []


@pytest.mark.skipif(not FMU_CHECK.exists(), reason=FMU_CHECK_MISSING)
@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_compliance_checker_without_preload(native_fmu, tmp_path, name, kind):
    """0 errors, 0 warnings, simulated to the end, in an empty environment (no preload)."""
    fmu = native_fmu(name, 2)
    out, log = tmp_path / "out.csv", tmp_path / "log.txt"
    res = subprocess.run(["env", "-i", str(FMU_CHECK), "-k", kind, "-s", "2", "-h", "0.001",
                          "-o", str(out), "-e", str(log), str(fmu)],
                         capture_output=True, text=True, timeout=120)
    text = log.read_text()
    assert res.returncode == 0, text[-2000:]
    assert "0 Warning(s)" in text and "0 Error(s)" in text, text[-2000:]
    rows = out.read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(2.0)
