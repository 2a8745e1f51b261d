"""The pure-Python stepper (torus_fmu.core.integrator) on problems with exact answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from torus_fmu import paper_wheel
from torus_fmu.analysis.reference import simulate
from torus_fmu.core.integrator import DormandPrince45, Event, Extrapolation, Stepper


def decay(y):
    return [-y[0]]


def oscillator(y):
    return [y[1], -y[0]]


def _run_to(solver: DormandPrince45, t_end: float) -> list[tuple[float, list]]:
    """Step to exactly t_end; return the accepted (t, y) points."""
    pts = []
    while solver.t < t_end:
        solver.step(t_end - solver.t)
        pts.append((solver.t, list(solver.y)))
    return pts


@pytest.mark.parametrize("rtol", [1e-6, 1e-8, 1e-10])
def test_exponential_decay_reaches_the_tolerance(rtol):
    sv = DormandPrince45(decay, 0.0, [1.0], rtol=rtol, atol=1e-14)
    pts = _run_to(sv, 5.0)
    assert sv.t == 5.0
    errs = [abs(y[0] - math.exp(-t)) / math.exp(-t) for t, y in pts]
    assert max(errs) < 10 * rtol
    assert sv.n_steps == len(pts) and sv.n_steps > 3


def test_error_decreases_with_the_tolerance():
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        sv = DormandPrince45(oscillator, 0.0, [1.0, 0.0], rtol=rtol, atol=1e-12)
        _run_to(sv, 10.0)
        errs.append(math.hypot(sv.y[0] - math.cos(10.0), sv.y[1] + math.sin(10.0)))
    assert errs[0] > 20 * errs[1] > 400 * errs[2]


@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_harmonic_oscillator(rtol):
    sv = DormandPrince45(oscillator, 0.0, [1.0, 0.0], rtol=rtol, atol=rtol)
    pts = _run_to(sv, 10.0)
    err = max(math.hypot(y[0] - math.cos(t), y[1] + math.sin(t)) for t, y in pts)
    assert err < 20 * rtol
    assert sv.y[0] == pytest.approx(math.cos(10.0), abs=20 * rtol)


def test_dense_output_accuracy():
    """Shampine's 4th-order interpolant inside every step, against cos t / -sin t."""
    rtol = 1e-8
    sv = DormandPrince45(oscillator, 0.0, [1.0, 0.0], rtol=rtol, atol=rtol)
    worst = 0.0
    while sv.t < 8.0:
        sv.step()
        y_end_err = math.hypot(sv.y[0] - math.cos(sv.t), sv.y[1] + math.sin(sv.t))
        for s in (0.1, 0.37, 0.5, 0.83):
            t = sv.t_old + s * sv.h_used
            yd = sv.dense(t)
            worst = max(worst, math.hypot(yd[0] - math.cos(t), yd[1] + math.sin(t)))
        # the interpolant hits both ends of the step exactly
        assert sv.dense(sv.t) == pytest.approx(sv.y, abs=1e-15)
        assert sv.dense(sv.t_old) == pytest.approx(sv.y_old, abs=1e-15)
        assert y_end_err < 50 * rtol
    assert worst < 50 * rtol


def test_stepper_locates_events_precisely():
    """Terminal event y0 = cos t = 0 at t = pi/2, then 3 pi/2."""
    sv = DormandPrince45(oscillator, 0.0, [1.0, 0.0], rtol=1e-10, atol=1e-12)
    st = Stepper(sv, [Event("zero", lambda y, f: y[0])])
    ev = st.advance(3.0, ())
    assert ev is not None and ev.name == "zero"
    assert st.t_comm == pytest.approx(0.5 * math.pi, abs=1e-9)
    assert st.y_comm[0] > 0.0  # last state with the old sign
    assert st.y_comm[1] == pytest.approx(-1.0, abs=1e-9)
    # terminal: the stepper cannot step through the event; advancing again stops there
    t_ev = st.t_comm
    assert st.advance(3.0, ()) is ev and st.t_comm == pytest.approx(t_ev, abs=1e-12)
    # a stepper started past the first crossing finds the next one, 3 pi / 2
    sv2 = DormandPrince45(oscillator, 2.0, [math.cos(2.0), -math.sin(2.0)], rtol=1e-10,
                          atol=1e-12)
    st2 = Stepper(sv2, [Event("zero", lambda y, f: y[0])])
    assert st2.advance(4.0, ()) is None
    assert st2.t_comm == 4.0 and st2.y_comm[0] == pytest.approx(math.cos(4.0), abs=1e-9)
    assert st2.advance(6.0, ()) is not None
    assert st2.t_comm == pytest.approx(1.5 * math.pi, abs=1e-9)


def test_stepper_event_on_the_torus_matches_scipy():
    """Roll maximum (phi_dot: + -> -) of the undriven paper wheel vs solve_ivp's event."""
    model = paper_wheel()
    y0 = [0.3, 0.0, 0.0, 0.0, 0.0, 0.4, -8.0, 1.0]
    sv = DormandPrince45(model.make_rhs(), 0.0, y0, rtol=1e-10, atol=1e-12, args=(0.0, 0.0))
    st = Stepper(sv, [Event("roll max", lambda y, f: y[5])])
    ev = None
    t = 0.0
    while ev is None and t < 5.0:
        t += 0.01
        ev = st.advance(t, (0.0, 0.0))
    assert ev is not None

    def g(t, y):
        return y[5]

    g.terminal = True
    ref = simulate(model, y0, (0.0, 5.0), events=g)
    assert st.t_comm == pytest.approx(ref.t_events[0][0], abs=1e-8)


def _torus_stepper(rtol=1e-9):
    model = paper_wheel(castor_angle=0.2)
    y0 = [0.2, 0.0, 0.0, 0.0, 0.0, 0.3, -9.0, 0.8]
    sv = DormandPrince45(model.make_rhs(), 0.0, y0, rtol=rtol, atol=rtol * 1e-2,
                         args=(0.0, 0.0))
    return model, y0, Stepper(sv)


def _inputs(k: int) -> tuple[float, float]:
    """Piecewise-constant inputs, changing every 0.1 s (k = index of the 10 ms slot)."""
    return (0.5 * math.sin(0.7 * (k // 10)), 0.3 * math.cos(1.1 * (k // 10)))


def test_get_state_set_state_continues_bit_for_bit():
    _, _, a = _torus_stepper()
    for k in range(37):
        a.advance((k + 1) * 0.01, _inputs(k))
    saved = json.loads(json.dumps(a.get_state()))
    cont_a = []
    for k in range(37, 120):
        a.advance((k + 1) * 0.01, _inputs(k))
        cont_a.append((a.t_comm, list(a.y_comm)))
    _, _, b = _torus_stepper()
    b.set_state(saved)
    cont_b = []
    for k in range(37, 120):
        b.advance((k + 1) * 0.01, _inputs(k))
        cont_b.append((b.t_comm, list(b.y_comm)))
    assert cont_a == cont_b  # exact equality of every float
    assert a.solver.get_state() == b.solver.get_state()


@pytest.mark.parametrize("piecewise", [False, True])
def test_results_independent_of_the_communication_step(piecewise):
    """1, 10 and 100 ms communication steps give the same trajectory (and scipy's)."""
    t_end = 2.0
    finals = {}
    for dt in (0.001, 0.01, 0.1):
        model, y0, st = _torus_stepper()
        n = round(t_end / dt)
        for k in range(n):
            t_next = (k + 1) * dt
            slot = int(math.floor(k * dt / 0.01 + 1e-9))
            st.advance(t_next, _inputs(slot) if piecewise else (0.3, -0.2))
        assert st.t_comm == pytest.approx(t_end, abs=1e-12)
        finals[dt] = np.array(st.y_comm)
    if piecewise:
        sched = [(0.1 * j, _inputs(10 * j)) for j in range(20)]
    else:
        sched = (0.3, -0.2)
    ref = simulate(model, y0, (0.0, t_end), u=sched).y[:, -1]
    scale = np.maximum(1.0, np.abs(ref))
    for dt, y in finals.items():
        assert np.max(np.abs(y - ref) / scale) < 1e-7, dt
    assert np.max(np.abs(finals[0.001] - finals[0.1]) / scale) < 1e-7


# ------------------------------------------------------------------ extrapolation (GBS)
@pytest.mark.parametrize("k, big_h", [(4, 0.8), (6, 1.6), (8, 3.2)])
def test_extrapolation_is_of_order_2k(k, big_h):
    """One GBS step on y' = -y: the error falls like H^(2k+1) (halving H: / 2^(2k+1)).

    H is chosen per k so that both errors stay well above round-off."""
    errs = []
    for step in (big_h, 0.5 * big_h):
        ex = Extrapolation(decay, rtol=1.0, atol=1.0, k=k)  # no rejection: fixed H
        t, y, _ = ex.step(0.0, [1.0], [-1.0], (), step, h_guess=step)
        assert t == step
        errs.append(abs(y[0] - math.exp(-step)))
    order = math.log2(errs[0] / errs[1])
    assert order == pytest.approx(2 * k + 1, abs=0.6)


@pytest.mark.parametrize("rtol", [1e-6, 1e-9, 1e-12])
def test_extrapolation_meets_the_tolerance_on_the_oscillator(rtol):
    ex = Extrapolation(oscillator, rtol=rtol, atol=rtol * 1e-2)
    t, y = 0.0, [1.0, 0.0]
    while t < 10.0:
        t, y, _ = ex.step(t, y, oscillator(y), (), 10.0 - t, h_guess=0.1)
    assert t == 10.0
    assert abs(y[0] - math.cos(10.0)) < 50 * rtol
    assert abs(y[1] + math.sin(10.0)) < 50 * rtol
    assert ex.n_steps < 60 and ex.n_evals == ex.n_steps * 49 + ex.n_rejected * 49


def test_long_communication_steps_use_extrapolation_and_agree():
    """100 ms steps are done by extrapolation, 10 ms by Dormand-Prince: same answer."""
    finals = {}
    for dt, use_ex in ((0.01, False), (0.1, True)):
        model, y0, st = _torus_stepper()
        ex = Extrapolation(st.solver.fun, rtol=1e-9, atol=1e-11) if use_ex else None
        st.extrapolation = ex
        for k in range(round(2.0 / dt)):
            st.advance((k + 1) * dt, (0.3, -0.2))
        finals[dt] = np.array(st.y_comm)
        if use_ex:
            assert ex.n_steps >= 20  # one or more per 100 ms interval
    ref = simulate(model, y0, (0.0, 2.0), u=(0.3, -0.2)).y[:, -1]
    scale = np.maximum(1.0, np.abs(ref))
    for y in finals.values():
        assert np.max(np.abs(y - ref) / scale) < 1e-7


def test_event_inside_an_extrapolation_step_is_found():
    """g dips below zero and back inside one long step: the inner look finds it."""
    def line(y):
        return [1.0]

    dip = Event("dip", lambda y, f: (y[0] - 0.5) ** 2 - 0.01)  # < 0 on (0.4, 0.6)
    sv = DormandPrince45(line, 0.0, [0.0], rtol=1e-9, atol=1e-12, h_max=0.05)
    ex = Extrapolation(line, rtol=1e-9, atol=1e-12)
    ex.h = 1.0  # propose one step over the whole interval
    st = Stepper(sv, [dip], extrapolation=ex, long_interval=0.5)
    assert dip.g([0.0], [1.0]) > 0.0 and dip.g([1.0], [1.0]) > 0.0  # same sign at the ends
    hit = st.advance(1.0, ())
    assert st.extrapolation.n_steps == 1  # one step over [0, 1]; only its inner look sees g < 0
    assert hit is dip
    assert st.t_comm == pytest.approx(0.4, abs=1e-9)


def test_state_round_trip_with_extrapolation_bit_for_bit():
    def make():
        _, _, st = _torus_stepper()
        st.extrapolation = Extrapolation(st.solver.fun, rtol=1e-9, atol=1e-11)
        return st

    a = make()
    for k in range(7):
        a.advance((k + 1) * 0.1, _inputs(10 * k))
    saved = json.loads(json.dumps(a.get_state()))
    b = make()
    b.set_state(saved)
    for st in (a, b):
        for k in range(7, 15):
            st.advance((k + 1) * 0.1, _inputs(10 * k))
    assert a.y_comm == b.y_comm and a.get_state() == b.get_state()
