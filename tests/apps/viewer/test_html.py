"""The HTML viewer: self-contained, and in a real headless browser (Debian's chromium):
no JavaScript errors, a non-blank 3-D canvas, the wheel moves when the slider moves,
the cursor follows, the page's pose formula agrees with the physics core's."""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest

from torus_fmu.apps.cli import main as cli
from torus_fmu.apps.viewer.browser import missing, open_browser, open_viewer, play_frames
from torus_fmu.apps.viewer.data import load_run
from torus_fmu.apps.viewer.mesh import pose_points


def _browser_or_skip():
    why = missing()
    if why:
        if os.environ.get("CI") == "true":
            pytest.fail(f"in CI a headless browser must be there (.ci/run installs chromium): "
                        f"{why}")
        pytest.skip(f"no headless browser: {why}")
    return open_browser()


def _scene_shot(driver) -> np.ndarray:
    from PIL import Image

    rect = driver.execute_script(
        "const r = document.querySelector('#scene').getBoundingClientRect();"
        "return [r.left, r.top, r.width, r.height];")
    png = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    x, y, w, h = (int(round(v)) for v in rect)
    return np.asarray(png)[y:y + h, x:x + w].astype(int)


def _wait_shown(driver, k: int) -> None:
    t0 = time.perf_counter()
    while driver.execute_script("return window.torusViewer.current") != k or \
            driver.execute_script("return window.torusViewer.frames") < 1:
        assert time.perf_counter() - t0 < 30
        time.sleep(0.02)
    time.sleep(0.3)  # let the WebGL frame reach the screen


@pytest.fixture(scope="module")
def viewer_html(turn_csv, tmp_path_factory):
    out = tmp_path_factory.mktemp("html") / "turn.html"
    assert cli.main(["animate", str(turn_csv), "--html", "--out", str(out)]) == 0
    return out


def test_html_is_self_contained_and_small(viewer_html):
    import plotly.offline

    text = viewer_html.read_text()
    js = plotly.offline.get_plotlyjs().replace("</script", "<\\/script")
    assert text.count(js) == 1  # plotly.js inlined, once
    ours = text.replace(js, "")
    assert "src=" not in ours and "http" not in ours and "<link" not in ours
    assert "Plotly.newPlot" in ours and viewer_html.stat().st_size < 10e6


def test_viewer_in_headless_chromium(viewer_html, turn_csv):
    driver = _browser_or_skip()
    try:
        open_viewer(driver, viewer_html)
        assert driver.execute_script("return window.__errors") == []
        # nothing came from the network
        assert driver.execute_script(
            "return performance.getEntriesByType('resource').map(e => e.name)"
            ".filter(u => !u.startsWith('file:') && !u.startsWith('data:'))") == []
        assert "WebGL is not supported" not in driver.find_element("tag name", "body").text
        a = _scene_shot(driver)
        # non-blank: many colours, and the wheel's dark tire among them
        assert len(np.unique(a.reshape(-1, 3), axis=0)) > 200
        dark = np.all(a < 90, axis=2).sum()
        assert dark > 200, dark
        n = driver.execute_script("return window.torusViewer.n")
        k = n // 2
        # move the slider as a user does (value + input event)
        driver.execute_script(
            "const s = document.getElementById('slider'); s.value = arguments[0];"
            "s.dispatchEvent(new Event('input'));", k)
        _wait_shown(driver, k)
        b = _scene_shot(driver)
        changed = np.any(np.abs(a - b) > 30, axis=2).mean()
        assert changed > 0.002, changed  # the wheel moved (and spun) on the screen
        t_k = driver.execute_script("return D.t[arguments[0]]", k)
        cursor = driver.execute_script(
            "const g = document.getElementById('panels'), s = document.getElementById('view3d');"
            "const c = [...g.querySelectorAll('.cursor')], box = g.getBoundingClientRect();"
            "const ax = g._fullLayout.xaxis;"  # plotly's own mapping of the time axis
            "return [c.map(e => +e.dataset.t), s.data[3].x[0],"
            " c.map(e => e.getBoundingClientRect().left + 1 - box.left),"
            " ax._offset + ax.l2p(arguments[0]), c.map(e => e.offsetHeight)]", t_k)
        assert cursor[0] == [t_k, t_k]
        # drawn where plotly puts t_k on the panels' time axis (to a pixel), on both panels
        assert all(abs(x - cursor[3]) <= 1.0 for x in cursor[2]), cursor
        assert min(cursor[4]) > 50
        # the page's R = Rz(psi) Rx(phi) Ry(theta) against the physics core's pose
        run = load_run(turn_csv)
        p = run.at(np.array([t_k]))
        body = np.array(driver.execute_script("return D.wheels[0].body")).reshape(-1, 3)
        w = driver.execute_script("return window.torusViewer.wheelAt(arguments[0])", k)
        centre = run.centre(p["phi"][0], p["x"][0], p["y"][0])
        want = pose_points(body, centre, p["phi"][0], p["theta"][0], p["psi"][0])
        got = np.column_stack([w["y"], w["x"], -np.array(w["z"])])  # (east, north, up)
        assert np.abs(got - want).max() < 1e-4
        assert abs(cursor[1] - run.contact(p["phi"][0], p["psi"][0], p["x"][0],
                                           p["y"][0])[1]) < 1e-4
        # stepping through poses: each one drawn
        assert play_frames(driver, 5) > 0
        # play runs the clock forward
        driver.find_element("id", "play").click()
        time.sleep(1.5)
        assert driver.execute_script("return window.torusViewer.current") != k
        assert driver.execute_script("return window.__errors") == []
    finally:
        driver.quit()
