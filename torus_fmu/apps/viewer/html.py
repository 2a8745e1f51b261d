"""An interactive viewer of a run: one self-contained HTML file (plotly, inlined).

The page holds plotly.js (from the plotly Python package, inlined so no network is
needed), the wheel's body-fixed mesh (:mod:`torus_fmu.apps.viewer.mesh`, from the run's own
profile) and the pose samples the physics core reconstructs: centre ``(x, y, -c3(phi))``,
angles ``(phi, theta, psi)`` and the contact point ``x + Rz(psi) c_h(phi)``. A short
script of ours places the mesh at ``centre + R v`` with ``R = Rz(psi) Rx(phi) Ry(theta)``
for the time the slider or the player selects (tests compare it with
:func:`torus_fmu.apps.viewer.mesh.pose_points`). Plotly's 3-D scene gives orbit and zoom;
beside it the roll angle and the speed over time with a cursor that follows the slider.

Display axes: plotly's z is up, so the scene shows (east, north, up) = (y, x, -z).
"""

from __future__ import annotations

import html as _html
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .data import Run, span
from .mesh import RUN_COLOURS, wheel_mesh

__all__ = ["write_html"]

_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>__TITLE__</title>
<script>window.torusTiming = {start: performance.now()};</script>
<style>
html, body { height: 100%; }
body { font-family: sans-serif; margin: 0; background: #f4f6f8; color: #222;
       display: flex; flex-direction: column; overflow: hidden; }
#bar { padding: 6px 12px; display: flex; gap: 10px; align-items: center; flex-wrap: wrap;
       background: #fff; border-bottom: 1px solid #ccc; }
#bar input[type=range] { flex: 1; min-width: 200px; }
#clock { font-family: monospace; min-width: 23em; }
#views { flex: 1; min-height: 0; display: flex; }
#view3d { flex: 3; min-width: 0; }
#panels { flex: 2; min-width: 0; position: relative; }
.cursor { position: absolute; width: 2px; margin-left: -1px; background: #d62728;
          pointer-events: none; z-index: 10; }
#bar button { min-width: 5em; }  /* ours only: plotly's mode bar buttons are buttons too */
</style></head><body>
<div id="bar">
  <button id="play" title="play / pause (space)">&#9654; play</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1" title="time">
  <span id="clock"></span>
  <label>speed <select id="speed">
    <option value="0.25">0.25x</option><option value="0.5">0.5x</option>
    <option value="1" selected>1x</option><option value="2">2x</option>
    <option value="4">4x</option></select></label>
  <label title="keep the wheel in the middle of the 3-D view"><input id="follow"
    type="checkbox"> follow</label>
  <span style="color:#666;font-size:85%">__SUBTITLE__</span>
</div>
<div id="views"><div id="view3d"></div><div id="panels"><div class="cursor"></div>
<div class="cursor"></div></div></div>
<script>__PLOTLYJS__</script>
<script>
window.torusTiming.plotly = performance.now();
const SCENE = __SCENE__;
const PANELS = __PANELS__;
const D = __DATA__;
__VIEWER_JS__
</script>
</body></html>
"""

_VIEWER_JS = r"""
(function () {
  "use strict";
  const g3 = document.getElementById("view3d");
  const g2 = document.getElementById("panels");
  const slider = document.getElementById("slider");
  const clock = document.getElementById("clock");
  const button = document.getElementById("play");
  const follow = document.getElementById("follow");
  const timing = window.torusTiming;
  const T = Float64Array.from(D.t);     // the one time axis of every wheel
  const n = T.length;
  slider.max = n - 1;
  follow.checked = D.follow;
  // per wheel: pose samples (SI, NED) as typed arrays, body-fixed vertices (NED, flat
  // x, y, z); a run that ended before the others holds its last pose
  const W = D.wheels.map(function (w) {
    const P = {};
    for (const name in w.pose) P[name] = Float64Array.from(w.pose[name]);
    return {P: P, V: w.body, nv: w.body.length / 3, label: w.label, end: w.end,
            colour: w.colour};
  });
  const P = W[0].P;
  const multi = W.length > 1;

  // R = Rz(psi) Rx(phi) Ry(theta), body -> NED (EQUATIONS.md, "Frames")
  function rotation(phi, th, psi) {
    const cf = Math.cos(phi), sf = Math.sin(phi), ct = Math.cos(th), st = Math.sin(th);
    const cp = Math.cos(psi), sp = Math.sin(psi);
    const rx = [[1, 0, 0], [0, cf, -sf], [0, sf, cf]];
    const ry = [[ct, 0, st], [0, 1, 0], [-st, 0, ct]];
    const rz = [[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]];
    const mul = (a, b) => a.map((row) => [0, 1, 2].map(
      (j) => row[0] * b[0][j] + row[1] * b[1][j] + row[2] * b[2][j]));
    return mul(mul(rz, rx), ry);
  }

  // world mesh of wheel j (0: the first) at sample k in display axes (east, north, up)
  function wheelAt(k, j) {
    const w = W[j || 0], P = w.P, V = w.V, nv = w.nv;
    const R = rotation(P.phi[k], P.theta[k], P.psi[k]);
    const cx = P.x[k], cy = P.y[k], cz = P.z[k];
    const e = new Array(nv), nn = new Array(nv), u = new Array(nv);
    for (let i = 0; i < nv; i++) {
      const a = V[3 * i], b = V[3 * i + 1], c = V[3 * i + 2];
      nn[i] = cx + R[0][0] * a + R[0][1] * b + R[0][2] * c;
      e[i] = cy + R[1][0] * a + R[1][1] * b + R[1][2] * c;
      u[i] = -(cz + R[2][0] * a + R[2][1] * b + R[2][2] * c);
    }
    return {x: e, y: nn, z: u};
  }

  // follow: the view window moves only when the wheel leaves its middle (a new axis
  // range redraws the axes, so it is not done at every pose)
  let win = null;
  function followRanges(k) {
    // the middle of the wheels (the wheel itself when there is one)
    const es = W.map((w) => w.P.y[k]), ns = W.map((w) => w.P.x[k]);
    const h = D.window, e = 0.5 * (Math.min(...es) + Math.max(...es)),
      nn = 0.5 * (Math.min(...ns) + Math.max(...ns));
    if (win && Math.abs(e - win[0]) < 0.35 * h && Math.abs(nn - win[1]) < 0.35 * h) return null;
    win = [e, nn];
    return {"scene.xaxis.range": [e - h, e + h], "scene.yaxis.range": [nn - h, nn + h]};
  }

  let current = 0, busy = false, pending = null, followed = false;
  function fmt(v, d) { return (v >= 0 ? " " : "") + v.toFixed(d); }
  // the moving traces at sample k, wheel by wheel: wheel, contact point, centre-of-mass
  // ground track (and with several wheels its label, and its label once it ended)
  function traceData(k) {
    const out = {x: [], y: [], z: []};
    W.forEach(function (wh, j) {
      const w = wheelAt(k, j), P = wh.P;
      out.x.push(w.x, [P.yc[k]], P.y.subarray(0, k + 1));
      out.y.push(w.y, [P.xc[k]], P.x.subarray(0, k + 1));
      out.z.push(w.z, [0], new Float64Array(k + 1));
      if (multi) {
        // the label not shown goes below the ground, out of the scene's fixed range
        const ended = T[k] > wh.end + 1e-9, up = -P.z[k] + D.label_height, off = -10 * up;
        out.x.push([P.y[k]], [P.y[k]]);
        out.y.push([P.x[k]], [P.x[k]]);
        out.z.push([ended ? off : up], [ended ? up : off]);
      }
    });
    return out;
  }
  // the time cursor of the roll and speed panels: a line over each panel, placed from the
  // panels' layout (margins, domains, the time axis's current range), so that moving it
  // redraws nothing of the plots
  const cursors = g2.querySelectorAll(".cursor");
  function placeCursor(t) {
    const L = g2.layout;
    if (!L || !L.xaxis || !L.xaxis.range) return;   // not drawn yet
    const m = L.margin, r = L.xaxis.range;
    const w = g2.clientWidth - m.l - m.r, h = g2.clientHeight - m.t - m.b;
    const dx = L.xaxis.domain || [0, 1];
    const u = (t - r[0]) / (r[1] - r[0]);
    const left = m.l + (dx[0] + u * (dx[1] - dx[0])) * w;
    ["yaxis", "yaxis2"].forEach(function (name, i) {
      const dy = (L[name] && L[name].domain) || [0, 1], c = cursors[i];
      c.style.left = left + "px";
      c.style.top = (m.t + (1 - dy[1]) * h) + "px";
      c.style.height = ((dy[1] - dy[0]) * h) + "px";
      c.style.display = u >= 0 && u <= 1 ? "block" : "none";
      c.dataset.t = t;
    });
  }
  function label(k) {
    placeCursor(T[k]);
    slider.value = k;
    if (!multi) {
      clock.textContent = "t =" + fmt(T[k], 2) + " s   roll =" +
        fmt(P.phi[k] * 180 / Math.PI, 2) + " deg   speed =" + fmt(P.speed[k], 3) + " m/s";
      return;
    }
    clock.textContent = "t =" + fmt(T[k], 2) + " s";
    W.forEach(function (w) {
      const s = document.createElement("span");
      s.style.color = w.colour;
      s.className = "wheel";
      s.textContent = "   " + w.label + ": roll =" + fmt(w.P.phi[k] * 180 / Math.PI, 2) +
        " deg" + (T[k] > w.end + 1e-9 ? ", ended at " + w.end.toFixed(2) + " s"
                  : ", speed =" + fmt(w.P.speed[k], 3) + " m/s");
      clock.appendChild(s);
    });
  }
  function show(k) {
    k = Math.max(0, Math.min(n - 1, Math.round(k)));
    if (busy) { pending = k; return Promise.resolve(); }
    busy = true;
    current = k;
    const upd = traceData(k);
    let lay = null;
    if (follow.checked) {
      lay = followRanges(k);
    } else if (followed) {  // back to the whole track
      lay = {"scene.xaxis.range": D.range.x, "scene.yaxis.range": D.range.y};
      win = null;
    }
    followed = follow.checked;
    label(k);
    const drawn = lay ? Plotly.update(g3, upd, lay, D.traces) : Plotly.restyle(g3, upd, D.traces);
    return drawn.then(function () {
      busy = false;
      window.torusViewer.frames += 1;
      if (pending !== null) { const p = pending; pending = null; return show(p); }
    });
  }

  let playing = false, simTime = 0, lastWall = 0;
  function tick(now) {
    if (!playing) return;
    const rate = parseFloat(document.getElementById("speed").value);
    simTime += (now - lastWall) / 1000 * rate;
    lastWall = now;
    if (simTime > T[n - 1]) { simTime = T[n - 1]; setPlaying(false); }
    let k = current;
    while (k < n - 1 && T[k + 1] <= simTime) k++;
    const done = k !== current ? show(k) : Promise.resolve();
    done.then(function () { requestAnimationFrame(tick); });
  }
  function setPlaying(on) {
    playing = on;
    button.innerHTML = on ? "&#10074;&#10074; pause" : "&#9654; play";
    if (on) {
      if (current >= n - 1) { current = 0; }
      simTime = T[current];
      lastWall = performance.now();
      requestAnimationFrame(tick);
    }
  }
  button.addEventListener("click", function () { setPlaying(!playing); });
  slider.addEventListener("input", function () { setPlaying(false); show(+slider.value); });
  follow.addEventListener("change", function () { show(current); });
  document.addEventListener("keydown", function (ev) {
    if (ev.code === "Space") { ev.preventDefault(); setPlaying(!playing); }
  });
  window.torusViewer = {show: show, wheelAt: wheelAt, play: setPlaying, n: n, frames: 0,
                        pose: P, wheels: W, ready: false, timing: timing,
                        get current() { return current; },
                        get playing() { return playing; }};
  // the first draw already shows the pose at t0 (no second redraw before it is ready)
  const config = {responsive: true, displaylogo: false};
  const first = traceData(0);
  D.traces.forEach(function (j, m) {
    Object.assign(SCENE.data[j], {x: first.x[m], y: first.y[m], z: first.z[m]});
  });
  if (D.follow) {
    const r = followRanges(0);
    SCENE.layout.scene.xaxis.range = r["scene.xaxis.range"];
    SCENE.layout.scene.yaxis.range = r["scene.yaxis.range"];
  }
  followed = D.follow;
  label(0);
  Promise.all([Plotly.newPlot(g3, SCENE.data, SCENE.layout, config),
               Plotly.newPlot(g2, PANELS.data, PANELS.layout, config)])
    .then(function () {
      placeCursor(T[current]);
      g2.on("plotly_relayout", function () { placeCursor(T[current]); });
      window.addEventListener("resize", function () { placeCursor(T[current]); });
      timing.ready = performance.now();
      window.torusViewer.ready = true;
    });
})();
"""


def _round(a: np.ndarray, digits: int = 5) -> list[float]:
    return [float(v) for v in np.round(np.asarray(a, float), digits)]


def write_html(run: Run | Sequence[Run], out: str | Path, sample_rate: float = 25.0,
               n_spin: int = 36) -> dict:
    """Write the viewer of ``run`` to ``out``; poses sampled at ``sample_rate`` per
    simulated second (the slider's steps). Several runs (a list) share one scene and one
    time axis, from the earliest start to the latest end; a run that ended earlier holds
    its last pose, its label and the clock saying when it ended. Returns ``{"path",
    "bytes", "samples"}``."""
    import plotly.graph_objects as go
    import plotly.offline
    from plotly.subplots import make_subplots

    runs = [run] if isinstance(run, Run) else list(run)
    multi = len(runs) > 1
    colours = RUN_COLOURS if multi else ["#444"]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    t0, t1 = span(runs)
    n = max(2, int(math.floor((t1 - t0) * sample_rate + 1e-9)) + 1)
    times = np.linspace(t0, t1, n) if t1 > t0 else np.array([t0])
    h0 = max(r.model.params.profile.h0 for r in runs)

    # the 3-D scene (its own plot: a pose redraws only it)
    lo = np.array([min(r.x.min() for r in runs), min(r.y.min() for r in runs)]) - 3.0 * h0
    hi = np.array([max(r.x.max() for r in runs), max(r.y.max() for r in runs)]) + 3.0 * h0
    half = 0.5 * float(max(hi - lo))
    mid = 0.5 * (lo + hi)
    rx = [float(mid[1] - half), float(mid[1] + half)]  # east
    ry = [float(mid[0] - half), float(mid[0] + half)]  # north
    poses = [r.at(times) for r in runs]  # np.interp: held at the last sample after the end
    window = 4.0 * h0
    if multi:  # the followed window keeps every wheel in view
        apart = max(float(np.max(np.ptp([p[c] for p in poses], axis=0))) for c in ("x", "y"))
        window = max(window, 0.5 * apart + 2.0 * h0)
    follow = half > 2.5 * window
    g_lo = lo - (window if follow else 0.0)
    g_hi = hi + (window if follow else 0.0)
    scene = go.Figure()
    scene.add_trace(go.Mesh3d(x=[g_lo[1], g_hi[1], g_hi[1], g_lo[1]],
                              y=[g_lo[0], g_lo[0], g_hi[0], g_hi[0]], z=[0, 0, 0, 0],
                              i=[0, 0], j=[1, 2], k=[2, 3], color="rgb(214,220,208)",
                              flatshading=True, hoverinfo="skip", name="ground",
                              lighting=dict(ambient=1.0, diffuse=0.0, specular=0.0)))
    wheels, traces = [], []
    panels = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.12,
                           subplot_titles=("roll angle (deg)", "speed (m/s)"))
    for j, (r, pose) in enumerate(zip(runs, poses)):
        colour = colours[j % len(colours)]
        prefix = f"{r.label}: " if multi else ""
        centre_z = np.array([r.model.height(p) for p in pose["phi"]])
        contact = np.array([r.contact(p, s, x, y) for p, s, x, y in
                            zip(pose["phi"], pose["psi"], pose["x"], pose["y"])])
        speed_full = r.speed()
        speed = np.interp(times, r.t, speed_full) if speed_full is not None else \
            np.full(len(times), np.nan)
        mesh = wheel_mesh(r.model.params.profile, n_spin=n_spin, n_tread=max(8, n_spin // 3),
                          n_inner=max(4, n_spin // 6))
        quads = mesh.quads
        tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        # face colours as numbers on a discrete colour scale (no colour strings to parse at
        # every redraw): index of the face's colour among the mesh's few colours
        palette, index = np.unique(np.round(np.concatenate([mesh.colors, mesh.colors]), 4),
                                   axis=0, return_inverse=True)
        index = index.ravel()
        rgb = [f"rgb({int(255 * a)},{int(255 * g)},{int(255 * b)})" for a, g, b in palette]
        top_index = max(1, len(palette) - 1)
        colorscale = [[i / top_index, c] for i, c in enumerate(rgb)] if len(rgb) > 1 else \
            [[0.0, rgb[0]], [1.0, rgb[0]]]
        every = max(1, len(r.t) // 1000)  # every redraw of the scene rebuilds this line
        cont_all = np.array([r.contact(p, s, x, y) for p, s, x, y in
                             zip(r.phi[::every], r.psi[::every], r.x[::every],
                                 r.y[::every])])
        scene.add_trace(go.Scatter3d(x=_round(cont_all[:, 1]), y=_round(cont_all[:, 0]),
                                     z=[0.0] * len(cont_all), mode="lines",
                                     line=dict(color="#d62728" if not multi else colour,
                                               width=4),
                                     name=prefix + "contact path", hoverinfo="skip"))
        first = len(scene.data)
        w0 = mesh.vertices
        scene.add_trace(go.Mesh3d(x=_round(w0[:, 1]), y=_round(w0[:, 0]), z=_round(-w0[:, 2]),
                                  i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                  intensity=index.astype(float), intensitymode="cell",
                                  colorscale=colorscale, cmin=0.0, cmax=float(top_index),
                                  showscale=False, flatshading=True, name=prefix + "wheel",
                                  hoverinfo="skip",
                                  lighting=dict(ambient=0.55, diffuse=0.8, specular=0.15,
                                                roughness=0.6),
                                  lightposition=dict(x=-5e4, y=-5e4, z=1e5)))
        scene.add_trace(go.Scatter3d(x=[0.0], y=[0.0], z=[0.0], mode="markers",
                                     marker=dict(color="#d62728" if not multi else colour,
                                                 size=5, line=dict(color="white", width=1)),
                                     name=prefix + "contact point", hoverinfo="skip"))
        scene.add_trace(go.Scatter3d(x=[0.0], y=[0.0], z=[0.0], mode="lines",
                                     line=dict(color="#1f77b4" if not multi else colour,
                                               width=3),
                                     name=prefix + "centre of mass (ground track)",
                                     hoverinfo="skip"))
        if multi:  # the wheel's name above it; another once it ended (one is hidden)
            for text in (r.label, f"{r.label} (ended at {r.t[-1]:.2f} s)"):
                scene.add_trace(go.Scatter3d(x=[0.0], y=[0.0], z=[0.0], mode="text",
                                             text=[text], textfont=dict(color=colour, size=13),
                                             showlegend=False, hoverinfo="skip"))
        traces += list(range(first, len(scene.data)))
        wheels.append({
            "pose": {"x": _round(pose["x"]), "y": _round(pose["y"]),
                     "z": _round(centre_z), "phi": _round(pose["phi"], 6),
                     "theta": _round(pose["theta"], 6), "psi": _round(pose["psi"], 6),
                     "xc": _round(contact[:, 0]), "yc": _round(contact[:, 1]),
                     "speed": _round(np.nan_to_num(speed), 5)},
            "body": _round(mesh.vertices.ravel(), 6), "label": r.label,
            "end": float(r.t[-1]), "colour": colour})
        # roll and speed over time (the page draws the cursor at the slider's time)
        every = max(1, len(r.t) // 2000)
        tt = r.t[::every]
        panels.add_trace(go.Scatter(x=_round(tt, 4), y=_round(np.degrees(r.phi[::every]), 4),
                                    mode="lines", line=dict(color=colour),
                                    name=r.label if multi else "roll", legendgroup=str(j),
                                    showlegend=multi), row=1, col=1)
        if speed_full is not None:
            panels.add_trace(go.Scatter(x=_round(tt, 4), y=_round(speed_full[::every], 5),
                                        mode="lines", line=dict(color=colour),
                                        name=r.label if multi else "speed",
                                        legendgroup=str(j), showlegend=False), row=2, col=1)
    top = 2.2 * h0
    scene.update_layout(
        scene=dict(xaxis=dict(title="east y (m)", range=rx),
                   yaxis=dict(title="north x (m)", range=ry),
                   zaxis=dict(title="up (m)", range=[0.0, top]),
                   aspectmode="manual",
                   aspectratio=dict(x=1, y=1, z=top / (2 * (window if follow else half))),
                   camera=dict(eye=dict(x=-0.95, y=-0.95, z=0.55))),
        legend=dict(x=0.0, y=1.0, bgcolor="rgba(255,255,255,0.7)"),
        margin=dict(l=0, r=0, t=10, b=10), paper_bgcolor="#f4f6f8", uirevision="keep")
    panels.update_layout(margin=dict(l=50, r=20, t=50, b=40), paper_bgcolor="#f4f6f8",
                         uirevision="keep")
    if multi:
        panels.update_layout(legend=dict(orientation="h", x=0.0, y=-0.12))
    panels.update_xaxes(range=[t0, t1] if t1 > t0 else None)
    panels.update_xaxes(title_text="time (s)", row=2, col=1)
    data = {"t": _round(times, 4), "wheels": wheels, "traces": traces, "window": window,
            "follow": bool(follow), "range": {"x": rx, "y": ry}, "label_height": 1.15 * h0}
    label = " vs ".join(r.label for r in runs)
    sources = ", ".join(dict.fromkeys(r.param_source for r in runs))
    subtitle = f"{label}; wheel{'s' if multi else ''} from {sources}; drag to orbit, scroll " \
               "to zoom"
    for r in runs:
        if r.status and r.status != "completed":
            subtitle += f"; {r.label + ': ' if multi else ''}run {r.status.replace('_', ' ')}" \
                        f": {r.message}"

    def as_json(x: object) -> str:
        return json.dumps(x, cls=_Encoder, separators=(",", ":"))

    page = (_TEMPLATE.replace("__TITLE__", _html.escape(label))
            .replace("__SUBTITLE__", _html.escape(subtitle))
            .replace("__SCENE__", as_json(scene.to_plotly_json()))
            .replace("__PANELS__", as_json(panels.to_plotly_json()))
            .replace("__DATA__", as_json(data))
            .replace("__VIEWER_JS__", _VIEWER_JS))
    # plotly.js last: its text must not be searched for the placeholders above
    js = plotly.offline.get_plotlyjs().replace("</script", "<\\/script")
    page = page.replace("__PLOTLYJS__", js)
    out.write_text(page, encoding="utf-8")
    return {"path": str(out), "bytes": out.stat().st_size, "samples": len(times)}


class _Encoder(json.JSONEncoder):
    def default(self, o):  # numpy arrays and scalars from plotly's figure dict
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        return super().default(o)
