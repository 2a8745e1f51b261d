"""Every scenario has --animate and --html (the scenarios' shared command line)."""

from __future__ import annotations

import pytest

import scenarios
from scenarios import _common as C


@pytest.mark.parametrize("name", scenarios.NAMES)
def test_every_scenario_offers_animate_and_html(name):
    mod = scenarios.module(name)
    assert "C.execute(p, run, args=a," in open(mod.__file__).read()  # execute makes the views
    a = C.arg_parser(mod.__doc__, duration=1.0, step=0.01).parse_args(["--animate", "--html"])
    assert a.animate and a.html


def test_free_rolling_writes_video_and_viewer(fmu_dir, tmp_path):
    mod = scenarios.module("free_rolling")
    mod.main(["--out", str(tmp_path), "--dist", str(fmu_dir), "--duration", "0.5",
              "--animate", "--html"])
    mp4, page = tmp_path / "free_rolling.mp4", tmp_path / "free_rolling.html"
    assert mp4.stat().st_size > 10_000 and page.stat().st_size > 1_000_000
