"""The basin sweep's words say what its runs were (issue 26: ``--size tiny`` said
``roll kicks +1...+1 deg`` and "recovers by 5 s" of 1 s runs)."""

from __future__ import annotations

import pytest

pd = pytest.importorskip("pandas")


def _table(kicks, recovered):
    rows = [{"status": "ok", "speed_kick_rel": 0.0, "roll_rate_kick_deg_s": 0.0,
             "roll_kick_deg": k, "recovered": r, "fell": False, "t_end_s": 1.0,
             "settling_time_s": 0.3 if r else 1.0} for k, r in zip(kicks, recovered)]
    return pd.DataFrame(rows)


def test_one_recovered_kick_is_named_once_with_what_was_tried():
    from torus_fmu.cosim.sweep.pictures import summary_basin

    text = summary_basin(_table([1.0, 10.0], [True, False]))
    assert "+1...+1" not in text
    assert "without a rate kick only the roll kick +1 deg (of +1, +10 deg)" in text


def test_a_range_of_recovered_kicks_is_a_range():
    from torus_fmu.cosim.sweep.pictures import summary_basin

    text = summary_basin(_table([-2.0, 0.0, 2.0, 4.0, 6.0], [True, True, True, False, False]))
    assert "the roll kicks -2...+2 deg" in text


def test_the_tiny_basin_says_its_runs_are_1_s():
    from torus_fmu.cosim.sweep.studies import make_sweep

    assert "from the end of the 1 s run" in make_sweep("basin", "tiny").description
    assert "from 5 s on" in make_sweep("basin", "full").description
