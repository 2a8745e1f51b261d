"""``torus-fmu animate RESULT.csv [MORE.csv ...]``: a video (MP4 or GIF) or an interactive
HTML viewer; several CSVs are drawn in one scene on one time axis (``--label`` names them).

Kept free of heavy imports: ``torus-fmu --help`` imports this module.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .arguments import (
    CLIError,
    assignment,
    assignments,
    number_with_unit,
    positive,
    progress,
    require_extra,
)

__all__ = ["add_animate", "add_view_options", "cmd_animate", "require_views", "views_for"]


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not WIDTHxHEIGHT, e.g. 960x540") from None
    if w < 64 or h < 64 or w % 2 or h % 2:
        raise argparse.ArgumentTypeError(f"{text}: width and height must be even and >= 64")
    return w, h


def add_animate(add: Callable[..., argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Register the ``animate`` subcommand through the CLI's ``add(name, func, help)``."""
    p = add("animate", cmd_animate,
            "draw a result CSV as a 3-D video of the wheel (MP4 beside the CSV; --gif) or "
            "an interactive viewer (--html); several CSVs side by side in one scene")
    p.add_argument("csv", nargs="+",
                   help="result CSV (any the project writes: simulate, a scenario, a "
                        "co-simulation); several are drawn in one scene on one time axis (a "
                        "run that ended early stays at its last pose, marked as ended)")
    p.add_argument("--label", action="append", metavar="TEXT",
                   help="the name drawn beside a CSV's wheel, once per CSV in their order "
                        "(default: the file's name)")
    p.add_argument("--out", help="output file (default: beside the (first) CSV, NAME.mp4/.gif/"
                                 ".html; for several CSVs A_vs_B.mp4 ...)")
    p.add_argument("--gif", action="store_true", help="write a GIF instead of an MP4")
    p.add_argument("--html", action="store_true",
                   help="write a self-contained interactive HTML viewer instead of a video")
    p.add_argument("--unit", help="which wheel in a multi-FMU CSV (the prefix of torus.phi; "
                                  "of every CSV given)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   type=assignment("--param"),
                   help="wheel parameter overriding the sidecar's, e.g. r=0.25 (repeatable; "
                        "of every CSV given)")
    p.add_argument("--fps", type=positive, help="frames per second (MP4 30, GIF 15)")
    p.add_argument("--speed", type=positive, default=1.0,
                   help="simulated seconds per second of video (1 = real time)")
    p.add_argument("--size", type=_size, help="WIDTHxHEIGHT in pixels (MP4 960x540, GIF 480x270)")
    p.add_argument("--camera", choices=("follow", "fixed"), default="follow",
                   help="follow the wheel (default) or fixed, showing the whole track")
    p.add_argument("--azimuth", type=float, default=225.0,
                   help="compass direction from the wheel to the camera, deg (225: south-west)")
    p.add_argument("--elevation", type=float, default=25.0, help="camera elevation, deg (25)")
    p.add_argument("--distance", type=positive, help="camera distance in m (9 crown radii)")
    p.add_argument("--forces", action="store_true",
                   help="draw the road's force on the tire (normal and friction)")
    p.add_argument("--start", type=float, help="first simulated time to draw (s)")
    p.add_argument("--end", type=float, help="last simulated time to draw (s)")
    p.add_argument("--hold", type=float, default=0.0,
                   help="seconds of video to hold the last frame (0)")
    p.add_argument("--workers", type=int, help="drawing processes (default: up to 2)")
    return p


def add_view_options(parser: argparse.ArgumentParser) -> None:
    """``--animate`` and ``--html`` for the scenarios' shared command line."""
    parser.add_argument("--animate", action="store_true",
                        help="also write an MP4 of the wheel in 3-D beside each CSV")
    parser.add_argument("--html", action="store_true",
                        help="also write an interactive HTML viewer beside each CSV")


_log = progress


def require_views(video: bool, html: bool, gif: bool = False) -> None:
    """Raise :class:`~torus_fmu.apps.cli.arguments.CLIError` (one line naming the ``viewer`` extra)
    when the MP4/GIF (``imageio_ffmpeg``) or the HTML viewer (``plotly``) cannot be
    written here; called before any work is done."""
    if video:
        require_extra("viewer", "the GIF" if gif else "the MP4", ["imageio_ffmpeg"])
    if html:
        require_extra("viewer", "the HTML viewer", ["plotly"])


def cmd_animate(args: argparse.Namespace) -> int:
    from ..viewer.data import ResultError, load_run

    require_views(video=not args.html, html=args.html, gif=args.gif)
    params = {}
    for name, a in assignments(args.param, "--param").items():
        value, unit = number_with_unit("--param", a)
        if unit:
            raise CLIError(f"--param '{a.item}': give the wheel parameter as a plain number "
                           "in SI units (m, kg, kg m^2, rad)")
        params[name] = value
    csvs = list(args.csv)
    labels = args.label or []
    if labels and len(labels) != len(csvs):
        raise CLIError(f"--label: give one per CSV ({len(csvs)} CSVs, {len(labels)} labels)")
    try:
        runs = [load_run(csv, unit=args.unit, params=params) for csv in csvs]
        if len(runs) > 1:
            from ..viewer.data import default_labels

            labels = labels or default_labels(runs)
        for run, text in zip(runs, labels):
            run.name = text
        path = render(runs[0] if len(runs) == 1 else runs, args, out=args.out)
    except ResultError as err:
        raise CLIError(str(err)) from None
    print(path)
    return 0


def render(run, args: argparse.Namespace, out: str | None = None) -> Path:
    """Write the video or HTML viewer ``args`` asks for of one run, or of several (a list)
    in one scene; return its path."""
    runs = run if isinstance(run, list) else [run]
    csv = Path(runs[0].source)
    stem = csv.stem + (f"_{runs[0].unit}" if getattr(args, "unit_suffix", False)
                       and runs[0].unit else "")
    if len(runs) > 1:
        stem = "_vs_".join(Path(r.source).stem for r in runs)
    label = " and ".join(r.label for r in runs)
    t0 = time.perf_counter()
    if args.html:
        from ..viewer.html import write_html

        path = Path(out) if out else csv.with_name(stem + ".html")
        _log(f"writing the HTML viewer of {label} ...")
        info = write_html(run, path)
        _log(f"wrote {path} ({info['bytes'] / 1e6:.1f} MB) in {time.perf_counter() - t0:.1f} s")
        return path
    from ..viewer.video import Options, frame_count, render_video

    gif = bool(getattr(args, "gif", False))
    size = getattr(args, "size", None) or ((480, 270) if gif else (960, 540))
    opts = Options(fps=getattr(args, "fps", None) or (15.0 if gif else 30.0),
                   speed=getattr(args, "speed", 1.0), width=size[0], height=size[1],
                   camera=getattr(args, "camera", "follow"),
                   azimuth=getattr(args, "azimuth", 225.0),
                   elevation=getattr(args, "elevation", 25.0),
                   distance=getattr(args, "distance", None),
                   forces=getattr(args, "forces", False), t_start=getattr(args, "start", None),
                   t_end=getattr(args, "end", None), hold=getattr(args, "hold", 0.0), gif=gif)
    path = Path(out) if out else csv.with_name(stem + (".gif" if gif else ".mp4"))
    n = frame_count(run, opts)
    _log(f"rendering {label}: {n} frames at {opts.fps:g} frames/s, "
         f"{opts.width}x{opts.height}, {opts.speed:g}x real time (wheel from "
         f"{', '.join(dict.fromkeys(r.param_source for r in runs))}) ...")
    info = render_video(run, path, opts, progress=_log, workers=getattr(args, "workers", None))
    _log(f"wrote {path}: {info['frames']} frames, {info['bytes'] / 1e6:.2f} MB in "
         f"{info['wall_s']:.1f} s")
    return path


def views_for(csvs: Sequence[str | Path], animate: bool, html: bool) -> list[Path]:
    """The videos and/or HTML viewers of a scenario's CSVs (every wheel in each CSV that
    holds a pose; the file names get the unit when a CSV holds several wheels)."""
    from ..viewer.data import load_run, read_table, wheel_units

    out: list[Path] = []
    if not (animate or html):
        return out
    for csv in csvs:
        cols, _ = read_table(csv)
        units = wheel_units(list(cols))
        for unit in units:
            run = load_run(csv, unit=unit)
            for kind in (["mp4"] if animate else []) + (["html"] if html else []):
                ns = argparse.Namespace(html=kind == "html", unit_suffix=len(units) > 1)
                out.append(render(run, ns))
    return out
