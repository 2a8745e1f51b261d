"""Several runs in one scene (``torus-fmu animate A.csv B.csv``): one time axis to the
longest run's end, each wheel drawn where its own data puts it, a run that ended earlier
held at its last pose and marked as ended, in the video and in the HTML viewer."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from torus_fmu.apps.cli import main as cli
from torus_fmu.apps.viewer.data import default_labels, frame_times, load_run
from torus_fmu.apps.viewer.mesh import pose_points
from torus_fmu.apps.viewer.video import Options, Renderer

from .test_html import _browser_or_skip, _wait_shown
from .test_video import _decode, _tire_pixels


@pytest.fixture
def pair(straight_csv, turn_csv, tmp_path):
    """The 2 s straight run (its sidecar says it ended early) and the 3 s turn."""
    a, b = tmp_path / "short.csv", tmp_path / "long.csv"
    shutil.copy(straight_csv, a)
    shutil.copy(turn_csv, b)
    shutil.copy(turn_csv.with_suffix(".meta.json"), b.with_suffix(".meta.json"))
    meta = json.loads(straight_csv.with_suffix(".meta.json").read_text())
    meta.update(status="ended_early", message="the test's reason")
    a.with_suffix(".meta.json").write_text(json.dumps(meta))
    return a, b


def _near(px: np.ndarray, at: np.ndarray, radius: float) -> np.ndarray:
    """Tire pixels (row, col) within ``radius`` pixels of the screen point ``at``."""
    xy = np.column_stack([px[:, 1], px[:, 0]])
    return xy[np.linalg.norm(xy - at, axis=1) < radius]


def test_two_runs_in_one_video_on_one_time_axis(pair, tmp_path, capsys):
    a, b = pair
    assert cli.main(["animate", str(a), str(b), "--label", "straight", "--label", "turn",
                     "--fps", "5", "--size", "480x270", "--camera", "fixed"]) == 0
    mp4 = tmp_path / "short_vs_long.mp4"
    assert capsys.readouterr().out.strip() == str(mp4)
    runs = [load_run(a), load_run(b)]
    assert runs[0].t[-1] == pytest.approx(2.0) and runs[1].t[-1] == pytest.approx(3.0)
    _, frames = _decode(mp4)
    times = frame_times(0.0, 3.0, 5.0, 1.0)
    assert len(frames) == len(times) == 16  # to the longer run's end
    # each wheel drawn where the fixed camera puts its own centre, also after the short
    # run ended (2 s): it stays at its last pose
    r = Renderer(runs, Options(fps=5.0, width=480, height=270, camera="fixed"))
    cam = r.camera_at(np.zeros((2, 3)))  # fixed: the whole of both tracks
    for i in (5, 10, 12, 15):  # 1 s, 2 s, 2.4 s, 3 s
        px = _tire_pixels(frames[i], 480, 270)
        for run in runs:
            p = run.at(times[i:i + 1])
            c = run.centre(p["phi"][0], p["x"][0], p["y"][0])
            sx, sy, _ = cam.project(c)
            size = 2 * run.model.params.profile.h0 * cam.pixels_per_metre(c)
            got = _near(px, np.array([sx, 270 - sy]), 0.7 * size)
            assert len(got) > 15, (i, run.label, len(got))
            assert np.linalg.norm(got.mean(axis=0) - [sx, 270 - sy]) < 0.35 * size
    # the short run is at its last sample from 2 s on: its wheel does not move
    last = runs[0].at(np.array([2.0, 2.4, 3.0]))
    assert np.ptp(last["x"]) == 0.0 and np.ptp(last["y"]) == 0.0


def test_a_run_that_ended_is_marked_in_the_frame(pair):
    """The drawn frame after the short run's end differs from the same frame drawn as if
    it were still running only by its label and clock line (the pose is the same)."""
    runs = [load_run(p) for p in pair]
    r = Renderer(runs, Options(width=480, height=270, camera="fixed"))
    t = 2.5
    poses = [{k: float(v[0]) for k, v in run.at(np.array([t])).items()} for run in runs]
    assert r._ended(0, t) and not r._ended(1, t) and not r._ended(0, 1.9)
    ended = r.draw(t, poses).astype(int)
    runs[0].t = runs[0].t.copy()
    runs[0].t[-1] = 3.0  # now it ends with the other
    running = r.draw(t, poses).astype(int)
    diff = np.any(np.abs(ended - running) > 0, axis=2)
    assert diff.sum() > 100  # "(ended at 2.00 s)" and "ended 2.00 s" in the clock
    rows, cols = np.nonzero(diff)
    assert rows.min() > 0 and cols.max() < 480


def test_one_label_per_csv_and_default_labels(pair, capsys):
    a, b = pair
    assert cli.main(["animate", str(a), str(b), "--label", "only one"]) == 2
    assert "--label: give one per CSV (2 CSVs, 1 labels)" in capsys.readouterr().err
    runs = [load_run(a), load_run(a), load_run(b)]
    assert default_labels(runs) == [f"{a.parent.name}/short", f"{a.parent.name}/short",
                                    "long [torus]"]


@pytest.fixture
def pair_html(pair, tmp_path):
    out = tmp_path / "pair.html"
    assert cli.main(["animate", *map(str, pair), "--html", "--out", str(out)]) == 0
    return out


def test_two_runs_in_one_html_viewer(pair, pair_html):
    text = pair_html.read_text()
    assert "short: run ended early: the test&#x27;s reason" in text
    driver = _browser_or_skip()
    try:
        from torus_fmu.apps.viewer.browser import open_viewer

        open_viewer(driver, pair_html)
        assert driver.execute_script("return window.__errors") == []
        n = driver.execute_script("return window.torusViewer.n")
        t = driver.execute_script("return D.t")
        assert len(t) == n and t[0] == 0.0 and t[-1] == pytest.approx(3.0)
        runs = [load_run(p) for p in pair]
        k = n - 5  # after the short run's end at 2 s
        driver.execute_script(
            "const s = document.getElementById('slider'); s.value = arguments[0];"
            "s.dispatchEvent(new Event('input'));", k)
        _wait_shown(driver, k)
        for j, run in enumerate(runs):  # each wheel at its own pose (the short one held)
            p = run.at(np.array([t[k]]))
            body = np.array(driver.execute_script("return D.wheels[arguments[0]].body",
                                                  j)).reshape(-1, 3)
            w = driver.execute_script("return window.torusViewer.wheelAt(arguments[0], "
                                      "arguments[1])", k, j)
            centre = run.centre(p["phi"][0], p["x"][0], p["y"][0])
            want = pose_points(body, centre, p["phi"][0], p["theta"][0], p["psi"][0])
            got = np.column_stack([w["y"], w["x"], -np.array(w["z"])])
            assert np.abs(got - want).max() < 1e-4
        clock = driver.find_element("id", "clock").text
        assert "short: roll =" in clock and "ended at 2.00 s" in clock
        assert "long [torus]: roll =" in clock and "speed =" in clock
        assert driver.execute_script("return window.__errors") == []
    finally:
        driver.quit()
