"""Benchmark rows of the viewer (``torus-fmu bench``, section ``viewer``).

* the flagship's closed loop (RollingTorus + SteeringController, 35 s; ``tiny``: 1 s)
  drawn to MP4 at 30 frames/s, 960x540: wall time (target: under 60 s for 35 s);
* its HTML viewer in headless chromium: time to open (page load to the first pose drawn)
  and to play 30 poses after it (target: opens and plays in under 5 s; ``full`` only).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["bench_viewer"]

SPANS = {"tiny": 1.0, "full": 35.0}


def bench_viewer(fmu_dir: Path, size_name: str, report: Callable[[str], None]) -> dict:
    from torus_fmu.cosim import systems as C
    from torus_fmu.cosim.results import write_result

    from ..viewer.browser import BrowserUnavailable, open_browser, open_viewer, play_frames
    from ..viewer.data import load_run
    from ..viewer.html import write_html
    from ..viewer.video import Options, render_video

    span = SPANS[size_name]
    torus, ctrl = C.flagship_units(fmu_dir)
    res = C.run([torus, ctrl], C.closed_loop(torus, ctrl), span, 0.005)
    out: dict = {"sim_s": span}
    with tempfile.TemporaryDirectory() as tmp:
        csv = write_result(Path(tmp) / "stabilized_turn.csv", res.data,
                           model="StabilizedTurn", status=res.status, message=res.message)
        run = load_run(csv)
        info = render_video(run, Path(tmp) / "stabilized_turn.mp4", Options())
        out["mp4"] = {k: info[k] for k in ("frames", "width", "height", "fps", "wall_s",
                                           "bytes")}
        report(f"  flagship {span:g} s closed loop to MP4 ({info['frames']} frames, "
               f"{info['width']}x{info['height']}, {info['fps']:g} fps): {info['wall_s']:.1f} s "
               f"wall, {info['bytes'] / 1e6:.2f} MB")
        t0 = time.perf_counter()
        page = write_html(run, Path(tmp) / "stabilized_turn.html")
        out["html"] = {"write_s": time.perf_counter() - t0, "bytes": page["bytes"]}
        try:
            if size_name == "tiny":
                raise BrowserUnavailable("the tiny size opens no browser (tests/viewer does)")
            driver = open_browser()
        except BrowserUnavailable as err:
            out["html"]["skipped"] = str(err)
            report(f"  HTML viewer: {page['bytes'] / 1e6:.1f} MB; browser part skipped: {err}")
            return out
        try:
            opened = open_viewer(driver, page["path"])
            marks = driver.execute_script("return window.torusViewer.timing")
            played = play_frames(driver, 30)
        finally:
            driver.quit()
        # where the opening time goes (page clock, from the page's first script on)
        parts = {"plotly_js_s": (marks["plotly"] - marks["start"]) / 1e3,
                 "first_draw_s": (marks["ready"] - marks["plotly"]) / 1e3}
        out["html"].update(open_s=opened, play_30_poses_s=played,
                           open_and_play_s=opened + played, **parts)
        report(f"  HTML viewer ({page['bytes'] / 1e6:.1f} MB) in headless chromium: opens in "
               f"{opened:.2f} s (plotly.js loaded in {parts['plotly_js_s']:.2f} s, the plots "
               f"with the first pose drawn in {parts['first_draw_s']:.2f} s), 30 poses in "
               f"{played:.2f} s ({30 / played:.0f} poses/s)")
    return out
