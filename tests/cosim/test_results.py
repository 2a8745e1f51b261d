"""The result files: CSV in fmpy's layout plus the ``NAME.meta.json`` sidecar."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fmpy.util import read_csv

from torus_fmu.cosim import results


def _data(times, **cols):
    dtype = [("time", float)] + [(n, float) for n in cols]
    return np.array(list(zip(times, *cols.values())), dtype=dtype)


def test_round_trip_and_fmpy_reads_it(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    data = _data(t, phi=np.sin(t) / 3.0, speed=np.full_like(t, 3.0))
    path = results.write_result(tmp_path / "run.csv", data, model="RollingTorus",
                                units={"phi": "rad", "speed": "m/s"},
                                parameters={"r": 0.2}, start_values={"phi": 0.0},
                                inputs={"tau_drive": -0.5}, status="ok")
    back, meta = results.read_result(path)
    assert back.dtype.names == ("time", "phi", "speed")
    assert np.array_equal(back["phi"], data["phi"])  # shortest round-trip literals
    fm = read_csv(path)  # plain header names: fmpy's reader keeps working
    assert fm.dtype.names == ("time", "phi", "speed") and np.array_equal(fm["phi"], data["phi"])
    side = json.loads((tmp_path / "run.meta.json").read_text())
    assert side == meta
    assert meta["format"] == "torus_fmu.result/1" and meta["model"] == "RollingTorus"
    assert meta["units"] == {"time": "s", "phi": "rad", "speed": "m/s"}
    assert meta["status"] == "completed" and meta["end_time"] == 1.0
    assert meta["parameters"] == {"r": 0.2} and meta["inputs"] == {"tau_drive": -0.5}


@pytest.mark.parametrize("word, status", [("ok", "completed"), ("discard", "ended_early"),
                                          ("error", "failed"), ("ended_early", "ended_early")])
def test_status_words(word, status):
    assert results.status_of(word) == status


def test_unknown_status_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown run status"):
        results.write_result(tmp_path / "x.csv", _data([0.0, 1.0], a=[1, 2]), model="M",
                             status="fine")


def test_a_last_row_labelled_twice_is_refused(tmp_path):
    """The signature of a Discard recorded with the step's start time."""
    data = _data([0.0, 0.96, 0.97, 0.97], phi=[0.0, 1.1, 1.16, 1.2])
    with pytest.raises(ValueError, match="the last row must carry the time"):
        results.write_result(tmp_path / "x.csv", data, model="M")


def test_end_row_at_relabels_or_drops():
    data = _data([0.0, 0.96, 0.97, 0.97], phi=[0.0, 1.1, 1.16, 1.2])
    fixed = results.end_row_at(data, 0.9794)
    assert list(fixed["time"]) == [0.0, 0.96, 0.97, 0.9794] and fixed["phi"][-1] == 1.2
    dropped = results.end_row_at(data, None)  # time unknown: the row cannot be placed
    assert list(dropped["time"]) == [0.0, 0.96, 0.97] and dropped["phi"][-1] == 1.16
    clean = _data([0.0, 0.5, 1.0], phi=[0.0, 0.1, 0.2])
    assert results.end_row_at(clean, 0.7) is clean


def test_csv_without_sidecar_reads_with_empty_meta(tmp_path):
    p = tmp_path / "other.csv"
    p.write_text('"time","x"\n0,1\n0.5,2\n')
    data, meta = results.read_result(p)
    assert list(data["x"]) == [1.0, 2.0]
    assert meta["format"] is None and meta["status"] is None and meta["end_time"] == 0.5


def test_first_column_must_be_time(tmp_path):
    with pytest.raises(ValueError, match="'time'"):
        results.write_csv(tmp_path / "x.csv", np.zeros(2, dtype=[("t", float)]))
