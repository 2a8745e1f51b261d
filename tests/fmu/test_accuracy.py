"""Accuracy independent of the communication step, against a tight reference of the core."""

from __future__ import annotations

import numpy as np
import pytest

from .reference import DURATION, SEGMENT, reference_states, run_fmu_lowlevel

STEPS = (0.001, 0.01, 0.1)


@pytest.fixture(scope="module")
def reference():
    times = np.round(np.arange(0.0, DURATION + 1e-9, SEGMENT / 100), 12)
    return times, reference_states(times)


@pytest.mark.parametrize("step", STEPS)
def test_phi_matches_tight_reference_at_any_step(torus_fmu, reference, step):
    times, ref = reference
    states, messages = run_fmu_lowlevel(torus_fmu, step)
    stride = int(round(step / (SEGMENT / 100)))
    ref_here = ref[::stride]
    assert states.shape == ref_here.shape
    err_phi = np.max(np.abs(states[:, 0] - ref_here[:, 0]))
    # the manoeuvre is genuinely driven: phi and heading move by a lot
    assert np.ptp(ref_here[:, 0]) > 0.05
    assert err_phi <= 1e-7, f"max |phi error| = {err_phi:.3g} rad at step {step}"
    # every other state too (angles in rad, positions in m, rates in rad/s)
    err_all = np.max(np.abs(states - ref_here))
    assert err_all <= 1e-6, f"max state error {err_all:.3g} at step {step}"
    print(f"step {step}: max |phi error| = {err_phi:.3g} rad, max state error {err_all:.3g}")


def test_loose_tolerance_is_measurably_worse(torus_fmu, reference):
    """The tolerance parameter reaches the integrator (the test above could not pass blindly)."""
    times, ref = reference
    states, _ = run_fmu_lowlevel(torus_fmu, 0.01, tolerance=1e-3)
    err = np.max(np.abs(states[:, 0] - ref[::10, 0]))
    assert err > 1e-6


def test_setup_experiment_tolerance_overrides_parameter(torus_fmu, reference):
    times, ref = reference
    loose, _ = run_fmu_lowlevel(torus_fmu, 0.01, experiment_tolerance=1e-3)
    tight, _ = run_fmu_lowlevel(torus_fmu, 0.01, experiment_tolerance=1e-10, tolerance=1e-3)
    assert np.max(np.abs(loose[:, 0] - ref[::10, 0])) > 1e-6
    assert np.max(np.abs(tight[:, 0] - ref[::10, 0])) < 1e-8
