"""The signed-frequency estimator on signals whose answer is known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torus_fmu.cosim.sweep.measure import signed_frequency_from_samples


@pytest.mark.parametrize("omega", [0.3, 1.5484, 12.0, 171.67, 500.0])
def test_oscillation_gives_its_angular_frequency(omega):
    h = 0.005
    t = np.arange(0.0, 4.0, h)
    y = 1e-6 * np.sin(omega * t + 0.3)
    s, _ = signed_frequency_from_samples(y, h)
    assert s == pytest.approx(omega, rel=1e-9)


@pytest.mark.parametrize("lam", [0.05, 1.1141, 5.0])
def test_saddle_gives_minus_its_growth_rate(lam):
    h = 0.005
    t = np.arange(0.0, 3.0, h)
    y = 2e-7 * np.exp(lam * t) - 0.7e-7 * np.exp(-lam * t)
    s, _ = signed_frequency_from_samples(y, h)
    assert s == pytest.approx(-lam, rel=1e-8)


def test_too_few_samples_or_no_signal_give_nan():
    assert math.isnan(signed_frequency_from_samples(np.ones(5), 0.01)[0])
    assert math.isnan(signed_frequency_from_samples(np.zeros(100), 0.01)[0])
