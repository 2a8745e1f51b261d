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


def test_a_spike_at_the_start_is_moved_to_an_inset(tmp_path):
    fig, ax = plotting.figure()
    t = np.linspace(0.0, 10.0, 2001)
    spike = 15.0 * np.exp(-t / 0.05) + 0.004 * np.exp(-t / 3.0)   # N m: kick, then mN m
    ax.plot(t, spike)
    ax.plot(t, -0.5 * spike, ":")
    inset = plotting.clip_transient(ax, 1.0)
    lo, hi = ax.get_ylim()
    later = spike[t >= 1.0]
    assert lo < -0.5 * later.max() and hi > later.max()      # what follows is all shown
    assert hi - lo < 0.01                                      # the spike is not
    assert inset is not None and inset.get_ylim()[1] >= 15.0 and inset.get_xlim() == (0.0, 1.0)
    assert len(inset.get_lines()) == 2
    plotting.save(fig, tmp_path / "d.png")
    # a panel without a dominating transient is left alone
    fig2, ax2 = plotting.figure()
    ax2.plot(t, np.sin(t))
    before = ax2.get_ylim()
    assert plotting.clip_transient(ax2, 1.0) is None and ax2.get_ylim() == before
    plotting.save(fig2, tmp_path / "e.png")
