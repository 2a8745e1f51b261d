"""Render a run as a video: the wheel in 3-D at its true pose, frame by frame.

matplotlib's own 3-D axes (mplot3d) is far too slow for this (measured: about 1.2 s per
frame for one shaded torus on the 2-core machine), so the scene is projected here with a
pinhole camera and drawn with matplotlib's 2-D artists on the Agg canvas: the tire's
quads as one ``PolyCollection`` in painter's order (far to near) with back faces culled
and Lambert shading, the ground as a horizon split and a grid of lines, the tracks as
lines on the ground. Frames go straight into ffmpeg's pipe (imageio-ffmpeg, which ships
its own ffmpeg): H.264 MP4, or a GIF with a per-video palette.

Coordinates are the paper's NED frame (x north, y east, z down); the camera's up is -z.
"""

from __future__ import annotations

import math
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .data import ResultError, Run, frame_times, span
from .mesh import RUN_COLOURS, WheelMesh, pose_points, wheel_mesh

__all__ = ["Camera", "Options", "Renderer", "frame_count", "render_video"]

UP = np.array([0.0, 0.0, -1.0])
SKY = (0.93, 0.95, 0.98)
GROUND = (0.86, 0.88, 0.84)
GRID = (0.66, 0.69, 0.63)
CONTACT = "#d62728"
COM = "#1f77b4"
LIGHT = np.array([-0.35, -0.55, -0.76])  # towards the light: from above, north-west
LIGHT = LIGHT / np.linalg.norm(LIGHT)


@dataclass
class Options:
    """What to draw and how (defaults: 960x540 at 30 frames/s, real time)."""

    fps: float = 30.0
    speed: float = 1.0
    width: int = 960
    height: int = 540
    camera: str = "follow"    # follow | fixed
    azimuth: float = 225.0    # deg, compass direction from the wheel to the camera
    elevation: float = 25.0   # deg above the ground
    distance: float | None = None  # m from the target (follow); default 7 crown radii
    forces: bool = False
    t_start: float | None = None
    t_end: float | None = None
    hold: float = 0.0         # s of video to hold the last frame
    gif: bool = False


@dataclass
class Camera:
    """Pinhole camera: ``eye`` looking at ``target``, focal length in pixels."""

    eye: np.ndarray
    target: np.ndarray
    focal: float
    width: int
    height: int

    def __post_init__(self) -> None:
        f = self.target - self.eye
        f = f / np.linalg.norm(f)
        r = np.cross(f, UP)
        r = r / np.linalg.norm(r)
        self._basis = (r, np.cross(r, f), f)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors right, up and forward (line of sight) of the camera."""
        return self._basis

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Screen ``(sx, sy)`` in pixels (origin bottom left) and depth of ``pts`` (..., 3)."""
        r, u, f = self.basis()
        d = pts - self.eye
        zc = d @ f
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = 0.5 * self.width + self.focal * (d @ r) / zc
            sy = 0.5 * self.height + self.focal * (d @ u) / zc
        return sx, sy, zc

    def pixels_per_metre(self, point: np.ndarray) -> float:
        """Image scale at ``point`` (pixels per metre across the line of sight)."""
        return self.focal / float((point - self.eye) @ self.basis()[2])


def orbit_camera(target: np.ndarray, distance: float, azimuth_deg: float, elevation_deg: float,
                 width: int, height: int, fov_deg: float = 40.0) -> Camera:
    """Camera ``distance`` from ``target`` in the compass direction ``azimuth`` (0 = north,
    90 = east), ``elevation`` above the ground; horizontal field of view ``fov``."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    eye = target + distance * np.array([math.cos(el) * math.cos(az),
                                        math.cos(el) * math.sin(az), -math.sin(el)])
    focal = 0.5 * width / math.tan(0.5 * math.radians(fov_deg))
    return Camera(eye, np.asarray(target, float), focal, width, height)


def _nice_step(span: float) -> float:
    raw = span / 8.0
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * mag >= raw:
            return m * mag
    return 10.0 * mag


def _clip_segments(cam: Camera, a: np.ndarray, b: np.ndarray, near: float) -> np.ndarray:
    """Segments ``a -> b`` (n, 3) clipped to depth >= near, projected: (m, 2, 2) pixels."""
    f = cam.basis()[2]
    za, zb = (a - cam.eye) @ f, (b - cam.eye) @ f
    keep = (za > near) | (zb > near)
    a, b, za, zb = a[keep], b[keep], za[keep], zb[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.clip((near - za) / (zb - za), 0.0, 1.0)
    a2 = np.where((za < near)[:, None], a + s[:, None] * (b - a), a)
    b2 = np.where((zb < near)[:, None], a + s[:, None] * (b - a), b)
    xa, ya, _ = cam.project(a2)
    xb, yb, _ = cam.project(b2)
    return np.stack([np.stack([xa, ya], -1), np.stack([xb, yb], -1)], 1)


def mesh_resolution(width: int, h0: float, distance: float, fov_deg: float = 40.0
                    ) -> dict[str, int]:
    """Mesh sizes whose chords stay within about 0.7 pixel of the true surface.

    A chord of a circle of radius R cut in n segments sags ``R pi^2 / (2 n^2)``; the
    wheel's radius (about h0) seen from ``distance`` spans ``h0 focal / distance`` pixels.
    """
    focal = 0.5 * width / math.tan(0.5 * math.radians(fov_deg))
    r_px = h0 * focal / distance
    n_spin = max(24, 4 * math.ceil(math.pi * math.sqrt(r_px / 1.4) / 4))
    return {"n_spin": n_spin, "n_tread": max(8, n_spin // 3), "n_inner": max(4, n_spin // 6)}


class Renderer:
    """Draws frames of one run, or of several in one scene (RGB arrays, height x width x 3).

    Per frame, matplotlib (Agg) draws only what moves: ground, grid, shadows, tracks, the
    wheels' polygons (all wheels in one painter's order), the contact points and force
    arrows. What stays (title, legend, the inset map's frame and whole tracks) is drawn once
    into an RGBA overlay and blended in; the changing text and the inset map's markers are
    drawn with Pillow (text through matplotlib's own glyph renderer costs several times
    more per frame).

    With several runs each wheel has its colour (its tracks, contact point, label), all share
    one time axis, and a run that ended before the others stays at its last pose, its label
    saying when it ended. The pose given to :meth:`draw` is then a list, one per run.
    """

    def __init__(self, run: Run | Sequence[Run], opts: Options,
                 mesh: WheelMesh | None = None) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure

        runs = [run] if isinstance(run, Run) else list(run)
        if not runs:
            raise ResultError("no run to draw")
        for r in runs:
            if opts.forces and not r.has("F_long", "F_lat", "F_normal"):
                raise ResultError(f"{r.source}: --forces needs the columns F_long, F_lat, "
                                  f"F_normal{' of ' + r.unit if r.unit else ''}")
        if opts.camera not in ("follow", "fixed"):
            raise ResultError(f"unknown camera '{opts.camera}' (follow or fixed)")
        self.runs, self.run, self.opts = runs, runs[0], opts
        self.multi = len(runs) > 1
        self.h0 = max(r.model.params.profile.h0 for r in runs)
        self.meshes = [mesh if mesh is not None and i == 0 else wheel_mesh(
            r.model.params.profile, **mesh_resolution(opts.width, r.model.params.profile.h0,
                                                       opts.distance or 9.0 * self.h0))
            for i, r in enumerate(runs)]
        self.mesh = self.meshes[0]
        self.colours = RUN_COLOURS if self.multi else [CONTACT]
        self.t_end = max(float(r.t[-1]) for r in runs)
        w, h = opts.width, opts.height
        self.scale = s = h / 540.0
        self.fig = Figure(figsize=(w / 100.0, h / 100.0), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_xlim(0, w)
        ax.set_ylim(0, h)
        ax.set_axis_off()
        self.fig.set_facecolor(SKY)
        self.ground = ax.fill([0, w, w, 0], [0, 0, 0, 0], color=GROUND, lw=0, zorder=0)[0]
        self.grid = LineCollection([], colors=[GRID], linewidths=0.8 * s, zorder=1)
        ax.add_collection(self.grid)
        self.shadows, self.com_lines, self.contact_lines = [], [], []
        self.contact_dots, self.com_dots = [], []
        for i in range(len(runs)):
            c = self._colour(i)
            self.shadows.append(ax.fill([0], [0], color=(0.62, 0.63, 0.60), lw=0, zorder=2)[0])
            self.com_lines.append(ax.plot([], [], "-", color=COM if not self.multi else c,
                                          lw=1.2 * s, alpha=1.0 if not self.multi else 0.5,
                                          zorder=3)[0])
            self.contact_lines.append(ax.plot([], [], "-", color=c, lw=1.8 * s, zorder=3)[0])
            self.contact_dots.append(ax.plot([], [], "o", color=c, ms=7 * s, mec="white",
                                             mew=1.3 * s, zorder=8)[0])
            self.com_dots.append(ax.plot([], [], "o", color=COM if not self.multi else c,
                                         ms=4 * s, zorder=3)[0])
        self.wheel = PolyCollection([], closed=True, zorder=5, linewidths=0.0)
        ax.add_collection(self.wheel)
        # kept for the one-run callers: the first wheel's artists
        self.shadow, self.com_line, self.contact_line = (self.shadows[0], self.com_lines[0],
                                                         self.contact_lines[0])
        self.contact_dot, self.com_dot = self.contact_dots[0], self.com_dots[0]
        self.force_lines = LineCollection([], colors=["#2ca02c", "#ff7f0e"],
                                          linewidths=3.0 * s, zorder=9, capstyle="round")
        ax.add_collection(self.force_lines)
        self.all_contacts = [np.array([r.contact(p, q, x, y) for p, q, x, y in
                                       zip(r.phi, r.psi, r.x, r.y)]) for r in runs]
        self.contacts = self.all_contacts[0]
        if opts.forces:
            # m of arrow per N: the weight is 1.5 h0
            self.force_scales = [1.5 * r.model.params.profile.h0
                                 / (r.model.params.m * r.model.params.g) for r in runs]
            self.force_scale = self.force_scales[0]
        self.grid_step = _nice_step(16.0 * self.h0)
        self._overlay_setup()
        from matplotlib import font_manager
        from PIL import ImageFont

        mono = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans Mono"))
        self.font = ImageFont.truetype(mono, max(11, int(round(15 * s))))
        self.font_small = ImageFont.truetype(mono, max(10, int(round(12 * s))))

    def _colour(self, i: int) -> str:
        return self.colours[i % len(self.colours)]

    def _rgb(self, i: int) -> tuple[int, int, int]:
        c = self._colour(i).lstrip("#")
        return tuple(int(c[k:k + 2], 16) for k in (0, 2, 4))  # type: ignore[return-value]

    def _ended(self, i: int, t: float) -> bool:
        """Whether run ``i`` ended before ``t`` (it then holds its last pose)."""
        return self.multi and t > float(self.runs[i].t[-1]) + 1e-9

    # ------------------------------------------------------------------ static overlay
    def _overlay_setup(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D

        runs, o, s = self.runs, self.opts, self.scale
        run = self.run
        w, h = o.width, o.height
        fig = Figure(figsize=(w / 100.0, h / 100.0), dpi=100)
        fig.patch.set_alpha(0.0)
        canvas = FigureCanvasAgg(fig)
        if self.multi:
            title = " vs ".join(r.label for r in runs)
        else:
            title = run.label
            if run.status and run.status != "completed":
                title += f" ({run.status.replace('_', ' ')})"
        fig.text(1 - 8 * s / w, 6 * s / h, title + f"   camera: {o.camera}", ha="right",
                 va="bottom", fontsize=max(6.0, 8 * s), color="0.3")
        if self.multi:
            handles = [Line2D([], [], color=self._colour(i), lw=2, marker="o", mec="white",
                              label=r.label[:40]) for i, r in enumerate(runs)]
            handles += [Line2D([], [], color="0.35", lw=2, label="contact path"),
                        Line2D([], [], color="0.35", lw=1.5, alpha=0.5,
                               label="centre of mass (on the ground)")]
        else:
            handles = [Line2D([], [], color=CONTACT, lw=2, label="contact path"),
                       Line2D([], [], color=COM, lw=1.5, label="centre of mass (on the ground)"),
                       Line2D([], [], color=CONTACT, marker="o", ls="", mec="white",
                              label="contact point (physics core)")]
        if o.forces:
            handles += [Line2D([], [], color="#2ca02c", lw=3, label="road on tire: normal"),
                        Line2D([], [], color="#ff7f0e", lw=3, label="road on tire: friction")]
        fig.legend(handles=handles, loc="lower left", fontsize=max(6.0, 7.5 * s), framealpha=0.85,
                   bbox_to_anchor=(4 * s / w, 4 * s / h), ncols=1)
        size = 0.30 * h
        mx = fig.add_axes((1 - (size + 10 * s) / w, 1 - (size + 22 * s) / h,
                           size / w, size / h))
        mx.set_facecolor((1, 1, 1, 0.85))
        for i, r in enumerate(runs):
            mx.plot(r.y, r.x, color="0.72" if not self.multi else self._colour(i),
                    alpha=1.0 if not self.multi else 0.3, lw=1.0)
            mx.plot(r.y[:1], r.x[:1], "k.", ms=4)
        mx.set_aspect("equal", adjustable="datalim")
        mx.set_xticks([])
        mx.set_yticks([])
        for spine in mx.spines.values():
            spine.set_color("0.6")
        xmin, xmax = min(r.x.min() for r in runs), max(r.x.max() for r in runs)
        ymin, ymax = min(r.y.min() for r in runs), max(r.y.max() for r in runs)
        span = max(float(xmax - xmin), float(ymax - ymin), 4.0 * self.h0)
        cx, cy = 0.5 * (xmax + xmin), 0.5 * (ymax + ymin)
        mx.set_xlim(cy - 0.6 * span, cy + 0.6 * span)
        mx.set_ylim(cx - 0.6 * span, cx + 0.6 * span)
        # right-aligned on the map: at 480x270 the title is wider than the map, and centred
        # it ran off the picture's right edge
        mx.set_title(f"track, N up ({_nice_step(span) * 2:g} m grid)",
                     fontsize=max(6.0, 7 * s), pad=2, loc="right")
        step = _nice_step(span) * 2
        for v in np.arange(math.floor((cy - span) / step), math.ceil((cy + span) / step) + 1):
            mx.axvline(v * step, color="0.9", lw=0.6, zorder=0)
        for v in np.arange(math.floor((cx - span) / step), math.ceil((cx + span) / step) + 1):
            mx.axhline(v * step, color="0.9", lw=0.6, zorder=0)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba()).astype(np.float32) / 255.0
        self.map_span = span
        self.map_transform = mx.transData.frozen()
        # blend only where the overlay is not transparent (a few rectangles)
        alpha = rgba[:, :, 3]
        rows = np.nonzero(alpha.max(axis=1) > 0)[0]
        self.overlay = []
        if len(rows):
            # split into horizontal bands of consecutive rows, each with its column span
            cuts = np.nonzero(np.diff(rows) > 1)[0]
            for band in np.split(rows, cuts + 1):
                cols = np.nonzero(alpha[band[0]:band[-1] + 1].max(axis=0) > 0)[0]
                sl = (slice(band[0], band[-1] + 1), slice(cols[0], cols[-1] + 1))
                a = alpha[sl][:, :, None]
                self.overlay.append((sl, rgba[sl][:, :, :3] * a, 1.0 - a))

    # ------------------------------------------------------------------ camera
    def camera_at(self, centre: np.ndarray) -> Camera:
        """The camera of a frame: ``centre`` is the wheel's centre, or (several runs) the
        centres of all wheels, one row each (the camera follows their middle and backs
        off to keep them all in view)."""
        o = self.opts
        centres = np.atleast_2d(np.asarray(centre, float))
        if o.camera == "fixed":
            runs = self.runs
            lo = np.array([min(r.x.min() for r in runs), min(r.y.min() for r in runs)])
            hi = np.array([max(r.x.max() for r in runs), max(r.y.max() for r in runs)])
            target = np.array([*(0.5 * (lo + hi)), -0.5 * self.h0])
            extent = float(np.linalg.norm(hi - lo)) + 4.0 * self.h0
            dist = o.distance or max(9.0 * self.h0, 0.65 * extent / math.tan(math.radians(20.0)))
        else:
            mid = 0.5 * (centres[:, :2].min(axis=0) + centres[:, :2].max(axis=0))
            target = np.array([mid[0], mid[1], -0.5 * self.h0])
            spread = float(np.linalg.norm(np.ptp(centres[:, :2], axis=0)))
            dist = o.distance or max(9.0 * self.h0, 0.75 * (spread + 4.0 * self.h0)
                                     / math.tan(math.radians(20.0)))
        return orbit_camera(target, dist, o.azimuth, o.elevation, o.width, o.height)

    # ------------------------------------------------------------------ one frame
    def scene(self, pose: dict[str, float], i: int = 0) -> dict:
        """World geometry of wheel ``i`` at one pose: mesh vertices, centre, contact point."""
        run = self.runs[i]
        phi, theta, psi, x, y = (float(pose[k]) for k in ("phi", "theta", "psi", "x", "y"))
        centre = run.centre(phi, x, y)
        verts = pose_points(self.meshes[i].vertices, centre, phi, theta, psi)
        return {"centre": centre, "verts": verts, "contact": run.contact(phi, psi, x, y),
                "phi": phi, "psi": psi}

    def draw(self, t: float, pose: dict[str, float] | list[dict[str, float]],
             end: bool = False) -> np.ndarray:
        """The frame at time ``t`` (pose interpolated by the caller; a list of poses, one
        per run, when there are several) as an RGB array."""
        o = self.opts
        poses = [pose] if isinstance(pose, dict) else list(pose)
        scs = [self.scene(p, i) for i, p in enumerate(poses)]
        cam = self.camera_at(np.array([sc["centre"] for sc in scs]))
        self.camera = cam
        self._draw_ground(cam, np.mean([sc["centre"] for sc in scs], axis=0))
        ks = []
        for i, (run, sc) in enumerate(zip(self.runs, scs)):
            # tracks travelled so far (on the ground)
            k = int(np.searchsorted(run.t, t, side="right"))
            stride = max(1, k // 1500)
            ks.append((k, stride))
            path = np.vstack([self.all_contacts[i][:k:stride], sc["contact"][None]])
            com = np.column_stack([run.x[:k:stride], run.y[:k:stride], np.zeros(len(path) - 1)])
            com = np.vstack([com, [sc["centre"][0], sc["centre"][1], 0.0]])
            for line, pts in ((self.contact_lines[i], path), (self.com_lines[i], com)):
                sx, sy, zc = cam.project(pts)
                bad = zc < 0.05
                sx[bad] = np.nan
                sy[bad] = np.nan
                line.set_data(sx, sy)
            cx, cy, _ = cam.project(np.array([sc["centre"][0], sc["centre"][1], 0.0]))
            self.com_dots[i].set_data([cx], [cy])
            px, py, _ = cam.project(sc["contact"])
            self.contact_dots[i].set_data([px], [py])
        self._draw_wheels(cam, scs)
        if o.forces:
            self._draw_forces(cam, scs, poses)
        self.canvas.draw()
        frame = np.array(np.asarray(self.canvas.buffer_rgba())[:, :, :3])
        for sl, premult, keep in self.overlay:
            frame[sl] = (frame[sl] * keep + premult * 255.0).astype(np.uint8)
        return self._draw_text(frame, t, scs, poses, ks, end)

    def _draw_text(self, frame: np.ndarray, t: float, scs: list[dict], poses: list[dict],
                   ks: list[tuple[int, int]], end: bool) -> np.ndarray:
        from PIL import Image, ImageDraw

        o, s = self.opts, self.scale
        h = o.height
        im = Image.fromarray(frame)
        d = ImageDraw.Draw(im)
        # inset map: travelled tracks, positions and headings
        tr = self.map_transform
        for i, (run, sc, (k, _)) in enumerate(zip(self.runs, scs, ks)):
            if k > 1:
                every = max(1, k // 400)
                pts = tr.transform(np.column_stack([run.y[:k:every], run.x[:k:every]]))
                pts[:, 1] = h - pts[:, 1]
                d.line(pts.ravel().tolist(), fill=(31, 119, 180) if not self.multi
                       else self._rgb(i), width=max(1, int(round(1.5 * s))))
            c = sc["centre"]
            L = 0.14 * self.map_span
            (ax_, ay_), (bx_, by_) = tr.transform([[c[1], c[0]],
                                                   [c[1] + L * math.sin(sc["psi"]),
                                                    c[0] + L * math.cos(sc["psi"])]])
            d.line([(ax_, h - ay_), (bx_, h - by_)], fill=(0, 0, 0), width=max(1, int(2 * s)))
            rad = 3.5 * s
            d.ellipse([ax_ - rad, h - ay_ - rad, ax_ + rad, h - ay_ + rad],
                      fill=(214, 39, 40) if not self.multi else self._rgb(i))
        # clock, roll angle, speed (each run's with several)
        lines = [f"t     {t:8.2f} s" + ("" if o.speed == 1.0 else f"  (x{o.speed:g})")]
        if self.multi:
            width = min(16, max(len(r.label) for r in self.runs))
            for i, (run, sc, pose) in enumerate(zip(self.runs, scs, poses)):
                line = f"{run.label[:width]:<{width}} roll {math.degrees(sc['phi']):7.2f} deg"
                speed = pose.get("speed")
                if self._ended(i, t):
                    line += f"  ended {run.t[-1]:.2f} s"
                elif speed is not None:
                    line += f"  {speed:6.3f} m/s"
                lines.append(line)
        else:
            pose, sc = poses[0], scs[0]
            lines.append(f"roll  {math.degrees(sc['phi']):8.2f} deg")
            speed = pose.get("speed")
            if speed is not None:
                lines.append(f"speed {speed:8.3f} m/s")
            if "psi_dot" in pose:
                lines.append(f"yaw   {math.degrees(pose['psi_dot']):8.1f} deg/s")
        text = "\n".join(lines)
        x0, y0 = 10 * s, 10 * s
        box = d.multiline_textbbox((x0, y0), text, font=self.font, spacing=int(4 * s))
        pad = 6 * s
        d.rounded_rectangle([box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad],
                            radius=int(5 * s), fill=(255, 255, 255), outline=(170, 170, 170))
        d.multiline_text((x0, y0), text, font=self.font, fill=(20, 20, 20), spacing=int(4 * s))
        if self.multi:
            self._draw_labels(d, t, scs)
        notes = []
        for i, run in enumerate(self.runs):
            ended = end if not self.multi else (end or self._ended(i, t))
            if ended and run.status and run.status != "completed":
                notes.append((f"{run.label}: " if self.multi else "")
                             + f"run ended at t = {run.t[-1]:.2f} s: "
                             + (run.message or run.status))
        if notes and (end or not self.multi):
            self._draw_note(d, notes, pad)
        return np.asarray(im)

    def _draw_labels(self, d, t: float, scs: list[dict]) -> None:
        """Each wheel's name above it, in its colour; ``(ended at T s)`` once it ended."""
        s = self.scale
        cam = self.camera
        for i, (run, sc) in enumerate(zip(self.runs, scs)):
            sx, sy, zc = cam.project(sc["verts"])
            ok = zc > 0.05
            if not np.any(ok):
                continue
            text = run.label + (f" (ended at {run.t[-1]:.2f} s)" if self._ended(i, t) else "")
            top = float(np.max(sy[ok]))
            xm = float(np.mean(sx[ok]))
            bx = d.textbbox((0, 0), text, font=self.font_small)
            wdt, hgt = bx[2] - bx[0], bx[3] - bx[1]
            xl = min(max(2.0, xm - 0.5 * wdt), self.opts.width - wdt - 2.0)
            yl = max(2.0, self.opts.height - top - hgt - 10 * s)
            d.rectangle([xl - 3 * s, yl - 3 * s, xl + wdt + 3 * s, yl + hgt + 3 * s],
                        fill=(255, 255, 255), outline=self._rgb(i))
            d.text((xl - bx[0], yl - bx[1]), text, font=self.font_small, fill=self._rgb(i))

    def _draw_note(self, d, notes: list[str], pad: float) -> None:
        """The reason a run ended early, wrapped to the frame (at most 4 lines a run)."""
        o, s, h = self.opts, self.scale, self.opts.height
        per_char = max(1.0, d.textlength("m" * 20, font=self.font_small) / 20)
        out = []
        for note in notes:
            lines = textwrap.wrap(note, width=max(20, int(0.9 * o.width / per_char)))
            if len(lines) > 4:
                lines = lines[:3] + [lines[3][:-1] + "…"]
            out += lines
        note = "\n".join(out)
        bx = d.multiline_textbbox((0, 0), note, font=self.font_small, spacing=int(3 * s))
        wdt, hgt = bx[2] - bx[0], bx[3] - bx[1]
        xn, yn = 0.5 * (o.width - wdt), min(0.80 * h, o.height - hgt - 3 * pad)
        d.rectangle([xn - pad, yn - pad, xn + wdt + pad, yn + hgt + pad],
                    fill=(255, 255, 255), outline=(160, 16, 16))
        d.multiline_text((xn - bx[0], yn - bx[1]), note, font=self.font_small,
                         fill=(160, 16, 16), spacing=int(3 * s))

    def _draw_ground(self, cam: Camera, centre: np.ndarray) -> None:
        w, h = self.opts.width, self.opts.height
        # horizon: where the ground's directions at infinity project (a straight line)
        r, u, f = cam.basis()
        g = np.array([f[0], f[1], 0.0])
        g /= np.linalg.norm(g)
        yh = 0.5 * h + cam.focal * (g @ u) / (g @ f)
        self.ground.set_xy([(0, -10), (w, -10), (w, yh), (0, yh)])
        # grid: fixed in the world (it moves past a following camera)
        runs, st = self.runs, self.grid_step
        if self.opts.camera == "fixed":
            lo = np.array([min(r.x.min() for r in runs), min(r.y.min() for r in runs)])
            hi = np.array([max(r.x.max() for r in runs), max(r.y.max() for r in runs)])
            lo, hi = lo - 6 * self.h0, hi + 6 * self.h0
        else:
            reach = 16.0 * self.h0
            if self.multi:  # the camera backs off to keep every wheel in view
                reach *= max(1.0, float(np.linalg.norm(cam.eye - cam.target)) / (9.0 * self.h0))
            lo, hi = centre[:2] - reach, centre[:2] + reach
        xs = np.arange(math.floor(lo[0] / st), math.ceil(hi[0] / st) + 1) * st
        ys = np.arange(math.floor(lo[1] / st), math.ceil(hi[1] / st) + 1) * st
        a = np.concatenate([np.column_stack([xs, np.full_like(xs, ys[0]), 0 * xs]),
                            np.column_stack([np.full_like(ys, xs[0]), ys, 0 * ys])])
        b = np.concatenate([np.column_stack([xs, np.full_like(xs, ys[-1]), 0 * xs]),
                            np.column_stack([np.full_like(ys, xs[-1]), ys, 0 * ys])])
        self.grid.set_segments(_clip_segments(cam, a, b, 0.05))

    def _draw_wheels(self, cam: Camera, scs: list[dict]) -> None:
        from scipy.spatial import ConvexHull

        all_polys, all_colors, all_depth = [], [], []
        for i, (mesh, sc) in enumerate(zip(self.meshes, scs)):
            v = sc["verts"]
            sx, sy, zc = cam.project(v)
            q = mesh.quads
            fv = v[q]  # (nf, 4, 3)
            normal = np.cross(fv[:, 2] - fv[:, 0], fv[:, 3] - fv[:, 1])
            norm = np.linalg.norm(normal, axis=1)
            ok = norm > 1e-12
            normal[ok] /= norm[ok, None]
            centre = fv.mean(axis=1)
            facing = np.einsum("ij,ij->i", normal, cam.eye - centre)
            visible = ok & ((facing > 0) | mesh.double_sided)
            lam = normal @ LIGHT
            lam = np.where(mesh.double_sided, np.abs(lam), np.maximum(lam, 0.0))
            shade = 0.55 + 0.7 * lam
            depth = zc[q].mean(axis=1)
            idx = np.nonzero(visible & (zc[q].min(axis=1) > 0.05))[0]
            all_polys.append(np.stack([sx[q[idx]], sy[q[idx]]], axis=-1))
            all_colors.append(np.clip(mesh.colors[idx] * shade[idx, None], 0.0, 1.0))
            all_depth.append(depth[idx])
            # shadow: the tire's outline seen from straight above, on the ground
            ground = v[:, :2]
            try:
                hull = ground[ConvexHull(ground).vertices]
            except Exception:  # noqa: BLE001 - a degenerate outline (thin disk seen edge-on)
                hull = ground[:1]
            hx, hy, _ = cam.project(np.column_stack([hull, np.zeros(len(hull))]))
            self.shadows[i].set_xy(np.column_stack([hx, hy]))
        # one painter's order (far to near) over every wheel's faces
        order = np.argsort(-np.concatenate(all_depth), kind="stable")
        polys = np.concatenate(all_polys)[order]
        colors = np.concatenate(all_colors)[order]
        # grow each quad by half a pixel about its centre: neighbours overlap, so the
        # antialiased edges leave no seams (cheaper than stroking every edge)
        mid = polys.mean(axis=1, keepdims=True)
        rel = polys - mid
        size = np.linalg.norm(rel, axis=2, keepdims=True)
        polys = mid + rel * (1.0 + 0.5 / np.maximum(size, 0.5))
        self.wheel.set_verts(polys)
        self.wheel.set_facecolors(colors)

    def _draw_forces(self, cam: Camera, scs: list[dict], poses: list[dict]) -> None:
        # f_h is the force of the tire on the road (heading frame); the road pushes the
        # tire with -f_h: up by F_normal, and against the heading-frame friction components
        a, b = [], []
        for sc, pose, k in zip(scs, poses, self.force_scales):
            psi = sc["psi"]
            cp, sp = math.cos(psi), math.sin(psi)
            fl, ft, fn = pose["F_long"], pose["F_lat"], pose["F_normal"]
            fric = -np.array([cp * fl - sp * ft, sp * fl + cp * ft, 0.0])
            normal = np.array([0.0, 0.0, -fn])
            c = sc["contact"]
            a += [c, c]
            b += [c + k * normal, c + k * fric]
        self.force_lines.set_segments(_clip_segments(cam, np.array(a), np.array(b), 0.05))


def _writer(path: Path, opts: Options):
    """ffmpeg (imageio-ffmpeg) encoding the frames; it says only errors (at its default
    level it prints the GIF palette filter's notes on every run)."""
    import imageio_ffmpeg

    size = (opts.width, opts.height)
    if opts.gif:
        graph = ("split[a][b];[a]palettegen=max_colors=128:stats_mode=diff[p];"
                 "[b][p]paletteuse=dither=bayer:bayer_scale=4:diff_mode=rectangle")
        gen = imageio_ffmpeg.write_frames(str(path), size, fps=opts.fps, codec="gif",
                                          pix_fmt_out="pal8", quality=None,
                                          macro_block_size=1, ffmpeg_log_level="error",
                                          output_params=["-filter_complex", graph,
                                                         "-loop", "0"])
    else:
        gen = imageio_ffmpeg.write_frames(str(path), size, fps=opts.fps, codec="libx264",
                                          quality=None, macro_block_size=2,
                                          ffmpeg_log_level="error",
                                          output_params=["-preset", "veryfast", "-crf", "24",
                                                         "-movflags", "+faststart"])
    gen.send(None)
    return gen


#: the renderer the drawing processes inherit (set before they are forked)
_WORKER: dict = {}


def _worker_draw(job: tuple[float, dict, bool]) -> bytes:
    t, pose, end = job
    return np.ascontiguousarray(_WORKER["renderer"].draw(t, pose, end)).tobytes()


def _runs(run: Run | Sequence[Run]) -> list[Run]:
    return [run] if isinstance(run, Run) else list(run)


def _frame_plan(run: Run | Sequence[Run], opts: Options) -> tuple[np.ndarray, int]:
    """The simulated times of the drawn frames (``--start`` .. ``--end`` of the run, or of
    the runs' one time axis) and the number of held copies of the last one (``--hold``)."""
    first, last = span(_runs(run))
    t0 = first if opts.t_start is None else max(first, opts.t_start)
    t1 = last if opts.t_end is None else min(last, opts.t_end)
    if t1 < t0:
        raise ResultError(f"nothing to draw between t = {t0:g} s and {t1:g} s")
    return frame_times(t0, t1, opts.fps, opts.speed), int(round(opts.hold * opts.fps))


def frame_count(run: Run | Sequence[Run], opts: Options) -> int:
    """How many frames :func:`render_video` writes for ``run`` (or the runs) with ``opts``
    (its ``"frames"``)."""
    times, n_hold = _frame_plan(run, opts)
    return len(times) + n_hold


def render_video(run: Run | Sequence[Run], out: str | Path, opts: Options | None = None,
                 progress: Callable[[str], None] | None = None,
                 workers: int | None = None) -> dict:
    """Write ``run`` as a video to ``out`` (MP4, or GIF with ``opts.gif``).

    One frame every ``opts.speed / opts.fps`` simulated seconds from the first sample to
    the last (a long run is subsampled to the frame rate, the pose linearly interpolated
    between samples), then ``opts.hold`` seconds of the last frame. Several runs (a list)
    are drawn in one scene on one time axis, from the earliest start to the latest end;
    a run that ended earlier stays at its last pose, marked as ended. ``workers``
    processes draw the frames (default: up to 2, the cores of the target machine) while
    ffmpeg encodes in its own process. Progress goes to ``progress`` every 2 s of wall
    time. Returns ``{"path", "frames", "width", "height", "fps", "wall_s", "bytes"}``.
    """
    import os

    opts = opts or Options()
    if opts.width % 2 or opts.height % 2 or opts.width < 64 or opts.height < 64:
        raise ResultError("the video's width and height must be even and at least 64")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    runs = _runs(run)
    times, n_hold = _frame_plan(runs, opts)
    poses = [r.at(times) for r in runs]  # np.interp: held at the last sample after the end

    def pose_at(i: int):
        each = [{k: float(v[i]) for k, v in p.items()} for p in poses]
        return each[0] if isinstance(run, Run) else each

    jobs = [(float(t), pose_at(i), i == len(times) - 1) for i, t in enumerate(times)]
    n_total = len(jobs) + n_hold
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    workers = max(1, min(int(workers), len(jobs) // 20 + 1))
    start = time.perf_counter()
    last = start
    pool = None
    renderer = Renderer(run, opts)  # checks the options and columns before anything starts
    if workers > 1:
        import multiprocessing as mp

        _WORKER["renderer"] = renderer
        try:
            pool = mp.get_context("fork").Pool(workers)
        finally:
            _WORKER.clear()
        frames = pool.imap(_worker_draw, jobs, chunksize=4)
    else:
        frames = (np.ascontiguousarray(renderer.draw(*job)).tobytes() for job in jobs)
    gen = _writer(out, opts)
    frame = b""
    try:
        for i, frame in enumerate(frames):
            gen.send(frame)
            now = time.perf_counter()
            if progress and now - last > 2.0:
                last = now
                rate = (i + 1) / (now - start)
                progress(f"  frame {i + 1}/{n_total} ({100 * (i + 1) / n_total:.0f} %), "
                         f"{rate:.1f} frames/s, about {(n_total - i - 1) / rate:.0f} s left")
        for _ in range(n_hold):
            gen.send(frame)
    finally:
        gen.close()
        if pool is not None:
            pool.terminate()
            pool.join()
    wall = time.perf_counter() - start
    return {"path": str(out), "frames": n_total, "width": opts.width, "height": opts.height,
            "fps": opts.fps, "wall_s": wall, "bytes": out.stat().st_size}


def default_progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
