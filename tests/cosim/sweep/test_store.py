"""The incremental result table: parts, merge, resume, no duplicates."""

from __future__ import annotations

import math

import pandas as pd

from torus_fmu.cosim.sweep import ResultStore, read_table


def _row(i, status="ok", **metrics):
    return {"case": i, "case_key": f"k{i}", "x": float(i), **metrics, "status": status,
            "message": "" if status == "ok" else "boom", "wall_s": 0.1, "cpu_s": 0.1,
            "worker": "h:1"}


def test_parts_are_readable_before_the_merge_and_merged_once(tmp_path):
    path = tmp_path / "s.parquet"
    store = ResultStore(path, flush_every=0.0, csv=True)
    for i in (2, 0, 1):
        assert store.add(_row(i, y=i * 10.0))
    assert not store.add(_row(1, y=-1.0))            # a key is recorded once
    partial = read_table(path)                       # as a killed run leaves it
    assert not path.exists() and list(partial["case"]) == [0, 1, 2]
    table = store.finalize()
    assert path.is_file() and path.with_suffix(".csv").is_file()
    assert not (tmp_path / "s.parquet.parts").exists()
    assert list(table.columns) == ["case", "case_key", "x", "y", "status", "message",
                                   "wall_s", "cpu_s", "worker"]
    assert list(table["y"]) == [0.0, 10.0, 20.0]
    csv = pd.read_csv(path.with_suffix(".csv"), keep_default_na=False)
    pd.testing.assert_frame_equal(csv, table, check_dtype=False)


def test_resume_keeps_and_fresh_start_clears(tmp_path):
    path = tmp_path / "s.parquet"
    store = ResultStore(path)
    store.add(_row(0, y=1.0))
    store.add(_row(1, status="failed"))
    store.finalize()
    again = ResultStore(path, resume=True)
    assert again.done == {"k0", "k1"} and again.n_previous == 2
    assert not again.add(_row(0, y=5.0))
    again.add(_row(2, y=3.0))
    table = again.finalize()
    assert list(table["case"]) == [0, 1, 2] and table["y"].iloc[0] == 1.0
    assert math.isnan(table["y"].iloc[1]) and table["message"].iloc[1] == "boom"
    fresh = ResultStore(path)
    assert fresh.done == set() and len(read_table(path)) == 0
