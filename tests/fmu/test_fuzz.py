"""Property-based fuzzing of both FMUs through the FMI interface (hypothesis).

Each example instantiates the FMU through fmpy (the extracted folder is reused), sets
fuzzed parameters and start values (mostly near the nominal ones, often hostile: NaN,
+-inf, 0, -0, subnormal, +-1e300, negative, out of range), a fuzzed start time and
tolerance, initializes, then runs a fuzzed sequence of calls: input sets, steps of
fuzzed sizes (including 0, negative, NaN, huge), steps from a wrong time, late parameter
sets, state get/set. Properties:

* no call raises anything but fmpy's FMICallException, and none returns fmi2Fatal;
* every status other than OK comes with a logged message of status >= Warning;
* every refused set (non-finite value) is logged with fmi2Error;
* after an OK doStep (and after an initialization that logged no error) every Real
  output is finite;
* afterwards, reset or a state restore gives a working instance back: reset + the
  default initialization runs exactly like a fresh instance; restoring the state saved
  right after initialization repeats the step taken from it bit for bit.

Default runs: 100 examples per FMU (about 10 s together);
``-m slow``: 1000 (RollingTorus) and 500, magnitudes spread over the whole float range.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torus_fmu.cosim.fmi_driver import DISCARD, ERROR, FATAL, OK, WARNING, Slave

HOSTILE = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e300,
           -1e300, 1.7976931348623157e308, -1.0]


#: typical size of the variables whose nominal value is 0
SCALE = {"phi": 0.5, "phi_dot": 2.0, "psi_dot": 2.0, "phi_start": 0.5, "theta_start": 10.0,
         "psi_start": 10.0, "x_start": 100.0, "y_start": 100.0, "phi_dot_start": 2.0,
         "psi_dot_start": 2.0, "castor_angle": 0.5, "k2": 1.0, "k4": 1.0, "tau_drive": 2.0,
         "tau_steer": 2.0, "phi_ref": 0.3}


def _value(nominal: float, wide: bool, scale: float = 1.0,
           hostile: bool = True) -> st.SearchStrategy[float]:
    """Near the nominal value (x 0.1..10, or +-scale around 0), or (``hostile``) hostile;
    with ``wide`` also log-uniform over the whole float range."""
    if nominal:
        near = st.floats(-1.0, 1.0).map(lambda e: nominal * 10.0 ** e)
    else:
        near = st.floats(-scale, scale)
    if not hostile:
        return near
    options = [near, near, near, st.sampled_from(HOSTILE + [nominal])]
    if wide:
        options.append(st.builds(lambda s, e, m: s * m * 10.0 ** e, st.sampled_from([-1, 1]),
                                 st.integers(-300, 300), st.floats(1.0, 9.99)))
    return st.one_of(*options)


MODELS = {
    "RollingTorus": {
        "params": {"r": 0.2, "rho": 0.1, "m": 14.7, "Ix": 0.38, "Iy": 0.64, "g": 9.81,
                   "castor_angle": 0.0, "k2": 0.0, "k4": 0.0, "phi_max": 1.2,
                   "tolerance": 1e-8, "max_step": 0.05},
        "starts": {"phi_start": 0.0, "theta_start": 0.0, "psi_start": 0.0, "x_start": 0.0,
                   "y_start": 0.0, "phi_dot_start": 0.0, "theta_dot_start": -10.0,
                   "psi_dot_start": 0.0},
        "inputs": {"tau_drive": 0.0, "tau_steer": 0.0},
        # below this max_step a 1 s step takes > 10^4 internal steps (slow, not hostile)
        "floor": {"max_step": 1e-4},
    },
    "SteeringController": {
        # the wheel parameters redesign the schedule (~1 s per new wheel): in the default
        # run only the nominal wheel, one other (cached per process) and hostile values
        "params": {"tau_steer_max": 20.0, "tau_drive_max": 20.0, "roll_ref_omega": 5.0,
                   "speed_ref_omega": 2.0},
        "wheel": {"r": 0.2, "rho": 0.1, "m": 14.7, "Ix": 0.38, "Iy": 0.64, "g": 9.81,
                  "castor_angle": 0.0},
        "starts": {},
        "inputs": {"phi": 0.0, "phi_dot": 0.0, "theta_dot": -10.0, "psi_dot": 0.0,
                   "speed": 3.0, "phi_ref": 0.0, "speed_ref": 3.0},
        "floor": {},
    },
}


@st.composite
def scenarios(draw, model: str, wide: bool):
    spec = MODELS[model]
    values = {}
    # half of the examples start from a plausible configuration (only the calls after
    # initialization are hostile), half from a hostile one
    hostile = draw(st.booleans())
    for name, nominal in {**spec["params"], **spec["starts"], **spec["inputs"]}.items():
        if draw(st.integers(0, 7)) == 0:  # each variable fuzzed with probability 1/8
            v = draw(_value(nominal, wide, SCALE.get(name, 1.0), hostile))
            floor = spec["floor"].get(name)
            if floor is not None and math.isfinite(v) and 0.0 < v < floor:
                v = floor
            values[name] = v
    if "wheel" in spec and hostile and draw(st.integers(0, 5)) == 0:
        name = draw(st.sampled_from(sorted(spec["wheel"])))
        values[name] = draw(st.sampled_from([math.nan, math.inf, -1.0, 0.0, 1e300])
                            if not wide else _value(spec["wheel"][name], True))
        if not wide and draw(st.booleans()):
            values = {k: v for k, v in values.items() if k not in spec["wheel"]}
            values["m"] = 10.0  # the one other wheel of the default run
    start_time = draw(st.one_of(st.just(0.0), st.floats(-1e3, 1e3),
                                st.sampled_from([math.nan, math.inf, 1e300, -1e300]))
                      if hostile else st.one_of(st.just(0.0), st.floats(-1e3, 1e3)))
    tolerance = draw(st.one_of(st.none(), st.sampled_from([1e-6, 1e-10, 0.0, -1.0, 2.0,
                                                            math.nan, math.inf]))
                     if hostile else st.one_of(st.none(), st.just(1e-6)))
    names = sorted({**spec["params"], **spec.get("wheel", {}), **spec["starts"]})
    inputs = sorted(spec["inputs"])
    step_sizes = st.one_of(st.sampled_from([0.01, 0.001, 0.1, 0.5]), st.floats(1e-9, 1.0),
                           st.sampled_from([0.0, -0.01, math.nan, math.inf, -math.inf,
                                            1e300, 5e-324, 1e-300]))
    op = st.one_of(
        st.tuples(st.just("step"), step_sizes),
        st.tuples(st.just("step"), step_sizes),
        st.tuples(st.just("input"), st.sampled_from(inputs),
                  _value(0.0, wide, 2.0)),
        st.tuples(st.just("input"), st.sampled_from(inputs), st.sampled_from(HOSTILE)),
        st.tuples(st.just("wrong_time"), st.sampled_from([-0.5, 0.5, 1e-3, math.nan])),
        st.tuples(st.just("late_set"), st.sampled_from(names), _value(1.0, wide)),
        st.tuples(st.just("state"), st.booleans()),
    )
    ops = draw(st.lists(op, min_size=1, max_size=10))
    recovery = draw(st.sampled_from(["reset", "restore"]))
    return values, start_time, tolerance, ops, recovery


def _finite_outputs(inst):
    names = [n for n, v in inst.variables.items() if v.causality == "output"]
    vals = inst.get(*names)
    return {n: v for n, v in zip(names, vals) if not math.isfinite(v)}


class Checker:
    """Runs calls on a Slave and checks the per-call properties."""

    def __init__(self, inst):
        self.inst = inst
        self.counts = {OK: 0, WARNING: 0, DISCARD: 0, ERROR: 0, FATAL: 0}
        self.non_ok = 0

    def call(self, fname, *args):
        n = len(self.inst.messages)
        status, result = self.inst.call(fname, *args)
        self.counts[status] = self.counts.get(status, 0) + 1
        assert status != FATAL, (fname, args, self.inst.messages[n:])
        assert status in (OK, WARNING, DISCARD, ERROR), status
        if status != OK:
            self.non_ok += 1
            assert any(s >= WARNING for s, _, _ in self.inst.messages[n:]), (
                fname, args, status, self.inst.messages[n - 3:])
        return status, result, self.inst.messages[n:]

    def set(self, name, value):
        st_, _, new = self.call("setReal", [self.inst.vr[name]], [float(value)])
        if not math.isfinite(value):
            assert any(s == ERROR and name in m for s, _, m in new), (name, value, new)

    def step(self, t, h):
        status, _, new = self.call("doStep", t, h)
        if status == OK:
            bad = _finite_outputs(self.inst)
            assert not bad, (t, h, bad)
        return status


_REFERENCE: dict[str, list] = {}


def _default_run(fmu, model):
    """The default initialization and 5 steps of 0.01 s (outputs), once per model."""
    if model not in _REFERENCE:
        with Slave(fmu, "reference") as ref:
            ref.initialize()
            rows = []
            for k in range(5):
                assert ref.call("doStep", k * 0.01, 0.01)[0] == OK
                rows.append(sorted(ref.outputs().items()))
            _REFERENCE[model] = rows
    return _REFERENCE[model]


STATS: dict[str, dict] = {}


def _run_scenario(fmu, model, scenario):
    values, start_time, tolerance, ops, recovery = scenario
    inst = Slave(fmu, "fuzz")
    chk = Checker(inst)
    stats = STATS.setdefault(model, {"examples": 0, "calls": 0, "non_ok": 0,
                                     "init_failed": 0, "resets": 0, "restores": 0})
    try:
        chk.call("setupExperiment", tolerance, start_time)
        for name, v in values.items():
            chk.set(name, v)
        chk.call("enterInitializationMode")
        n = len(inst.messages)
        chk.call("exitInitializationMode")
        init_ok = not any(s == ERROR for s, _, _ in inst.messages)
        if init_ok:
            assert not _finite_outputs(inst), (values, inst.messages[n:])
        else:
            stats["init_failed"] += 1
        t = start_time if math.isfinite(start_time) else 0.0
        # the state right after initialization and the step taken from it
        good = inst.slave.getFMUstate()
        first = (chk.step(t, 1e-3), sorted(inst.outputs().items()))
        inst.slave.setFMUstate(good)
        saved = None
        for op in ops:
            kind = op[0]
            if kind == "step":
                if chk.step(t, op[1]) == OK:
                    t = t + op[1]
            elif kind == "input":
                chk.set(op[1], op[2])
            elif kind == "wrong_time":
                st_ = chk.step(t + op[1], 0.01)
                if not abs((t + op[1]) - t) <= 1e-9 * max(1.0, abs(t)):  # really wrong
                    assert st_ == DISCARD, (t, op)
                elif st_ == OK:
                    t = t + op[1] + 0.01
            elif kind == "late_set":  # fixed parameters / start values: refused now
                before = repr(inst.get(op[1]))
                n = len(inst.messages)
                chk.set(op[1], op[2])
                assert repr(inst.get(op[1])) == before
                assert any(s == ERROR and op[1] in m for s, _, m in inst.messages[n:])
            else:
                if op[1] or saved is None:
                    if saved is not None:
                        inst.slave.freeFMUstate(saved[0])
                    saved = (inst.slave.getFMUstate(), t)
                else:
                    chk.call("setFMUstate", saved[0])
                    t = saved[1]
        if saved is not None:
            inst.slave.freeFMUstate(saved[0])
        # recovery
        if recovery == "restore" or not init_ok:
            chk.call("setFMUstate", good)
            again = (chk.step(start_time if math.isfinite(start_time) else 0.0, 1e-3),
                     sorted(inst.outputs().items()))
            assert repr(again) == repr(first)  # bit for bit (repr: NaN == NaN)
            stats["restores"] += 1
        if recovery == "reset" or not init_ok:
            chk.call("reset")
            inst.initialize()
            rows = []
            for k in range(5):
                assert chk.step(k * 0.01, 0.01) == OK
                rows.append(sorted(inst.outputs().items()))
            assert rows == _default_run(fmu, model)
            stats["resets"] += 1
        inst.slave.freeFMUstate(good)
    finally:
        inst.close()
    stats["examples"] += 1
    stats["calls"] += sum(chk.counts.values())
    stats["non_ok"] += chk.non_ok


def _fuzz_test(model, n_default, n_slow, slow):
    def test(built_fmus, capsys):
        if model not in built_fmus:
            pytest.skip(f"{model} is not built")
        fmu = built_fmus[model].fmu

        @settings(max_examples=n_slow if slow else n_default, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
        @given(scenario=scenarios(model, slow))
        def run(scenario):
            _run_scenario(fmu, model, scenario)

        STATS.pop(model, None)
        run()
        s = STATS[model]
        with capsys.disabled():  # the counts, for the reliability report
            print(f"\n[fuzz{' wide' if slow else ''}] {model}: {s['examples']} examples, "
                  f"{s['calls']} FMI calls, {s['non_ok']} non-OK statuses, "
                  f"{s['init_failed']} failed initializations, {s['resets']} resets, "
                  f"{s['restores']} restores, 0 Fatal")

    return test


test_fuzz_rolling_torus = _fuzz_test("RollingTorus", 100, 1000, slow=False)
test_fuzz_steering_controller = _fuzz_test("SteeringController", 100, 500, slow=False)
test_fuzz_rolling_torus_wide = pytest.mark.slow(_fuzz_test("RollingTorus", 100, 1000, True))
test_fuzz_steering_controller_wide = pytest.mark.slow(
    _fuzz_test("SteeringController", 100, 500, True))


# ---------------------------------------------------------------------- found by fuzzing
HOSTILE_SCRIPT = r"""
import json, math, sys, time
from torus_fmu.cosim.fmi_driver import Slave
out = {{}}
def case(name, fmu, start, steps, inputs=None, t_start=0.0):
    s = Slave(fmu, name)
    s.initialize(start_time=t_start, **start)
    if inputs:
        s.set(**inputs)
    before = s.outputs()
    t0 = time.perf_counter()
    st = [s.call("doStep", t, h)[0] for t, h in steps]
    after = s.outputs()
    out[name] = {{"status": st, "seconds": time.perf_counter() - t0,
                  "finite": all(math.isfinite(v) for v in after.values()),
                  "kept": repr(after) == repr(before),
                  "errors": s.errors()[-1:]}}
    s.close()
rt, sc = {rt!r}, {sc!r}
case("rt_step_max_float", rt, {{}}, [(0.0, 1.7976931348623157e308)])
case("rt_step_1e300", rt, {{}}, [(0.0, 1e300)])
case("rt_tiny_max_step", rt, {{"max_step": 1e-9}}, [(0.0, 0.01)])
case("rt_huge_torque", rt, {{}}, [(0.0, 0.01)], {{"tau_drive": 1e300}})
case("rt_huge_start_time", rt, {{}}, [(1e300, 0.01)], t_start=1e300)
if sc:
    case("sc_step_1e300", sc, {{}}, [(0.0, 1e300)], {{"speed_ref": 0.0}})
print(json.dumps(out))
sys.exit(0)
"""


def test_hostile_calls_found_by_fuzzing_neither_hang_nor_report_ok_with_bad_outputs(
        built_fmus):
    """Regressions of what the fuzzing found (run in a subprocess with a timeout, so a
    hang fails the test instead of stopping the suite): a huge step or a tiny max_step
    used to make doStep loop for ever (now refused up front, state kept); a huge torque
    used to return OK with energy = power = inf, a step at t = 1e300 answered OK without
    advancing the time (now refused), and a huge step of the controller (with
    speed_ref = 0, found by the fuzzing above) OK with NaN torques (the filter is fixed:
    now OK with finite torques)."""
    import json
    import subprocess
    import sys

    sc = str(built_fmus["SteeringController"].fmu) if "SteeringController" in built_fmus \
        else ""
    script = HOSTILE_SCRIPT.format(rt=str(built_fmus["RollingTorus"].fmu), sc=sc)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for name in ("rt_step_max_float", "rt_step_1e300", "rt_tiny_max_step"):
        r = out[name]
        assert r["status"] == [DISCARD] and r["kept"] and r["finite"], (name, r)
        assert "refused" in r["errors"][0] and "state kept" in r["errors"][0], r
    r = out["rt_huge_torque"]
    assert r["status"] == [DISCARD] and r["finite"] and r["kept"], r
    assert "not finite" in r["errors"][0] and "terminated" in r["errors"][0], r
    # at t = 1e300 a step of 0.01 s does not advance the time (t + h == t): refused since
    # issue 32 (it answered OK and the time stood still), the state kept
    r = out["rt_huge_start_time"]
    assert r["status"] == [DISCARD] and r["finite"] and r["kept"], r
    assert "does not advance the time" in r["errors"][0], r
    if sc:
        # the control law's reference filter used to compute inf * 0 = NaN for such a
        # step (the base layer then discarded it); it now lands on its target: OK, finite
        r = out["sc_step_1e300"]
        assert r["status"] == [OK] and r["finite"], r
