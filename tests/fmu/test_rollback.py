"""Rollback as masters use it, for both FMUs, bit for bit.

A master with step rejection or an iterative coupling does: get the state at t_k, step
to t_k + h, find the step unacceptable, set the state back, step again with a different
input (or a shorter step); a distributed or restartable master serializes the state and
deserializes it into a fresh instance. Each continuation must equal a straight run from
the same state with the same inputs, to the last bit.
"""

from __future__ import annotations

import json
import math

import pytest

from torus_fmu.cosim.fmi_driver import DISCARD, ERROR, OK, Slave

H = 0.01


def _torus_inputs(k):
    """Piecewise-constant inputs changing every 7 steps (both torques)."""
    j = k // 7
    return {"tau_drive": 0.4 * math.sin(0.9 * j), "tau_steer": 0.3 * math.cos(1.3 * j)}


def _ctrl_inputs(k):
    """Measurements that change every step, references that change every 10 steps."""
    t = k * H
    return {"phi": 0.05 * math.sin(3 * t), "phi_dot": 0.15 * math.cos(3 * t),
            "theta_dot": -10.0 + 0.2 * t, "psi_dot": 0.01 * k % 0.03, "speed": 3.0 - 0.06 * t,
            "phi_ref": 0.1 if (k // 10) % 2 else 0.0, "speed_ref": 3.0}


CASES = {
    "RollingTorus": (_torus_inputs, {"phi_start": 0.05}),
    "SteeringController": (_ctrl_inputs, {}),
}


def _other(inputs):
    """A different input for the retried step (every value changed)."""
    return {k: v * 0.5 + 0.01 for k, v in inputs.items()}


@pytest.fixture(params=list(CASES))
def case(request, built_fmus):
    if request.param not in built_fmus:
        pytest.skip(f"{request.param} is not built")
    inputs, start = CASES[request.param]
    return built_fmus[request.param].fmu, inputs, start


def _outputs(inst):
    names = [n for n, v in inst.variables.items() if v.causality == "output"]
    return inst.get(*names)


def _step(inst, k, inputs):
    inst.set(**inputs)
    status, _ = inst.call("doStep", k * H, H)
    assert status == OK, inst.messages[-3:]
    return _outputs(inst)


def _run(inst, k0, n, inputs_of, first=None):
    rows = []
    for k in range(k0, k0 + n):
        rows.append(_step(inst, k, first if (first is not None and k == k0) else inputs_of(k)))
    return rows


def test_reject_a_step_retry_with_another_input_and_restore_into_a_fresh_instance(case):
    fmu, inputs_of, start = case
    k0, n = 33, 40  # mid-segment: the torus's solver has looked ahead past t_k
    retry = _other(inputs_of(k0))
    # the reference: straight runs
    with Slave(fmu, "straight") as ref:
        ref.initialize(**start)
        _run(ref, 0, k0, inputs_of)
        straight_same = _run(ref, k0, n, inputs_of)
    with Slave(fmu, "straight_retry") as ref:
        ref.initialize(**start)
        _run(ref, 0, k0, inputs_of)
        straight_retry = _run(ref, k0, n, inputs_of, first=retry)
    assert straight_retry != straight_same  # the retried input really changes the run

    with Slave(fmu, "master") as inst, Slave(fmu, "fresh") as fresh:
        inst.initialize(**start)
        _run(inst, 0, k0, inputs_of)
        state = inst.slave.getFMUstate()
        blob = inst.slave.serializeFMUstate(state)
        rejected = _step(inst, k0, inputs_of(k0))  # step, then reject it
        inst.slave.setFMUstate(state)
        got = _run(inst, k0, n, inputs_of, first=retry)
        assert got == straight_retry
        assert got[0] != rejected
        # the same state again (a state can be set any number of times)
        inst.slave.setFMUstate(state)
        assert _run(inst, k0, n, inputs_of) == straight_same
        inst.slave.freeFMUstate(state)
        # serialized -> deserialized into a fresh, differently configured instance
        fresh.initialize()
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        assert _run(fresh, k0, n, inputs_of, first=retry) == straight_retry
        assert not inst.errors() and not fresh.errors()


def test_state_before_initialization_and_a_shorter_retried_step(case):
    """Restoring a state saved before initialization brings the instance back there (the
    usual initialization then works); a rejected step retried with half the step size."""
    fmu, inputs_of, start = case
    with Slave(fmu, "a") as inst:
        early = inst.slave.getFMUstate()
        inst.initialize(**start)
        _run(inst, 0, 5, inputs_of)
        state = inst.slave.getFMUstate()
        inst.set(**inputs_of(5))
        assert inst.call("doStep", 5 * H, H)[0] == OK
        inst.slave.setFMUstate(state)
        inst.set(**inputs_of(5))
        assert inst.call("doStep", 5 * H, H / 2)[0] == OK
        half = _outputs(inst)
        inst.slave.setFMUstate(early)
        assert inst.call("doStep", 0.0, H)[0] == DISCARD  # not initialized any more
        inst.initialize(**start)
        _run(inst, 0, 5, inputs_of)
        inst.set(**inputs_of(5))
        assert inst.call("doStep", 5 * H, H / 2)[0] == OK
        assert _outputs(inst) == half
        inst.slave.freeFMUstate(early)
        inst.slave.freeFMUstate(state)


def test_a_state_of_the_other_fmu_or_tampered_bytes_are_refused(built_fmus):
    if "SteeringController" not in built_fmus:
        pytest.skip("SteeringController is not built")
    torus = Slave(built_fmus["RollingTorus"].fmu, "torus")
    ctrl = Slave(built_fmus["SteeringController"].fmu, "ctrl")
    try:
        torus.initialize(phi_start=0.05)
        ctrl.initialize()
        blob_t = torus.slave.serializeFMUstate(torus.slave.getFMUstate())
        blob_c = ctrl.slave.serializeFMUstate(ctrl.slave.getFMUstate())
        tampered = []
        for key, value in [("phi", "abc"), ("phi", None), ("phi", [1.0]), ("phi", True)]:
            d = json.loads(blob_t)
            d["vars"][key] = value
            tampered.append(json.dumps(d).encode())
        d = json.loads(blob_t)
        d["phase"] = "flying"
        tampered.append(json.dumps(d).encode())
        d = json.loads(blob_t)
        d["time"] = float("nan")
        tampered.append(json.dumps(d).encode())
        d = json.loads(blob_t)
        d["model"]["stepper"] = None  # "stepping" without an integrator
        tampered.append(json.dumps(d).encode())
        d = json.loads(blob_t)
        del d["fmu"]  # a state of an older layout
        tampered.append(json.dumps(d).encode())
        for inst, foreign in [(torus, blob_c), (ctrl, blob_t)]:
            for k in range(3):
                assert inst.call("doStep", k * H, H)[0] == OK
            before = _outputs(inst)
            bad = [foreign, b"", b"\xff\xfe", b"[1, 2]", b"{}", b'{"fmu": 1}']
            bad += tampered if inst is torus else []
            for blob in bad:
                n = len(inst.messages)
                st = inst.slave.deSerializeFMUstate(blob)
                assert inst.call("setFMUstate", st)[0] == OK
                inst.slave.freeFMUstate(st)
                errs = [m for s, c, m in inst.messages[n:] if s == ERROR]
                assert any("fmi2SetFMUstate" in m for m in errs), (blob[:80], inst.messages[n:])
                assert _outputs(inst) == before  # nothing changed
            assert inst.call("doStep", 3 * H, H)[0] == OK  # and it still steps
    finally:
        torus.close()
        ctrl.close()
