"""The plot style every PNG of the project uses: plain tick labels, flat lines flat."""

from __future__ import annotations

import numpy as np

from torus_fmu.analysis import plotting


def _offset_text(ax) -> str:
    ax.figure.canvas.draw()
    return ax.yaxis.get_major_formatter().get_offset()


def test_no_offset_notation_on_a_slowly_varying_quantity(tmp_path):
    fig, ax = plotting.figure()
    t = np.linspace(0.0, 1.0, 50)
    ax.plot(t, 104.94246 + 1e-4 * np.sin(6 * t))  # matplotlib's default: "+1.0494e2"
    assert _offset_text(ax) == ""
    assert plotting.save(fig, tmp_path / "a.png").stat().st_size > 1000


def test_round_off_on_a_constant_is_not_magnified(tmp_path, rng):
    fig, ax = plotting.figure()
    t = np.linspace(0.0, 1.0, 50)
    y = 104.94246 + 1e-12 * rng.standard_normal(50)
    ax.plot(t, y)
    assert plotting.flat_band(ax, y)
    lo, hi = ax.get_ylim()
    assert lo < 104.94246 < hi and hi - lo > 1.0  # a band of +-1 % around the value
    assert _offset_text(ax) == ""
    zero = np.zeros(10)
    fig2, ax2 = plotting.figure()
    ax2.plot(zero)
    assert plotting.flat_band(ax2, zero) and ax2.get_ylim() == (-1.0, 1.0)
    varying = np.linspace(0.0, 1e-3, 10)
    assert not plotting.flat_band(ax2, varying)
    plotting.save(fig, tmp_path / "b.png")
    plotting.save(fig2, tmp_path / "c.png")
