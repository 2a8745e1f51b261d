"""See it roll: the wheel of a result CSV in 3-D, as a video or an interactive viewer.

* :func:`load_run` reads a result CSV (bare or qualified ``unit.variable`` columns) and its
  sidecar ``NAME.meta.json`` (the wheel's parameters) into a :class:`Run`;
* :func:`render_video` draws it frame by frame (MP4 or GIF through imageio-ffmpeg);
* :func:`write_html` writes one self-contained interactive HTML page (plotly).

Both take a list of runs too: several wheels in one scene, on one time axis (a run that
ended earlier holds its last pose, marked as ended).

The command line is ``torus-fmu animate RESULT.csv [MORE.csv ...]`` (``--label``, ``--gif``,
``--html``, ``--forces``, ``--camera fixed``, ``--speed``, ...) and ``--animate`` /
``--html`` on every scenario and on ``torus-fmu track``.
Needs the ``viewer`` extra (plotly, imageio, imageio-ffmpeg).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Options", "ResultError", "Run", "load_run", "render_video", "write_html"]


def __getattr__(name: str) -> Any:  # imported on first use (the CLI's --help stays fast)
    if name in ("ResultError", "Run", "load_run"):
        from . import data

        return getattr(data, name)
    if name in ("Options", "render_video"):
        from . import video

        return getattr(video, name)
    if name == "write_html":
        from .html import write_html

        return write_html
    raise AttributeError(name)
