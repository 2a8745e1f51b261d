"""The wheel as a body-fixed mesh, built from the physics core's contact profile.

The tire is the surface of revolution about the axle (body y) whose cross-section is the
contact profile: the contact point at roll angle ``zeta`` lies, in the rolled heading
frame ``Rz(psi) Rx(zeta)``, at ``Rx(zeta)^T c_h(zeta) = (0, c c2 + s c3, c4)`` (EQUATIONS.md,
"Contact profile"; ``c2, c3`` from :meth:`Profile.geometry`). Sweeping that curve for
``|zeta| <= 90 deg`` around the axle gives the tread the wheel can touch the ground with.
The inside of the tire (never in contact) is closed by a half ellipse through the
profile's ends; for the standard torus this is exactly the inner half of the tube.

Body-fixed vertices ``(d sin b, w, d cos b)`` for the profile point ``(w, d)`` and spin
angle ``b``; a body point ``v`` is drawn at ``centre + R v`` with
``R = Rz(psi) Rx(phi) Ry(theta)``. At ``b = -theta`` and ``zeta = phi`` that is exactly the
physics core's contact point ``x + Rz(psi) c_h(phi)`` on the ground.

Faces are coloured in alternating sectors (one marked red) and the spokes are drawn in
the wheel plane, so that the spin theta is visible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torus_fmu.analysis.reference import rotation_matrix
from torus_fmu.core.profiles import Profile

__all__ = ["WheelMesh", "profile_curve", "wheel_mesh", "pose_points"]

#: RGB of the tire sectors (light, dark), the marked sector, the spokes and hub
TIRE_LIGHT = (0.30, 0.34, 0.40)
TIRE_DARK = (0.14, 0.16, 0.20)
TIRE_MARK = (0.85, 0.18, 0.12)
SPOKE = (0.80, 0.62, 0.20)
#: each wheel's colour (its tracks, contact point, label) when several runs share a scene;
#: not the force arrows' green and orange
RUN_COLOURS = ("#1f77b4", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def profile_curve(profile: Profile, n_tread: int = 24, n_inner: int = 12
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    """Closed cross-section of the tire: ``(w, d)`` (m; along the axle, radial) around
    the loop, the tread first (``zeta`` from -90 to +90 deg, from the profile), then the
    inner closure. Returns ``(w, d, n_tread_points)``."""
    zetas = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n_tread + 1)
    w, d = [], []
    for z in zetas:
        _, c2, c3 = profile.geometry(float(z))
        w.append(math.cos(z) * c2 + math.sin(z) * c3)
        d.append(profile.c4(float(z)))
    wb, db = w[-1], d[-1]
    depth = min(abs(wb), 0.8 * db)
    for u in np.linspace(0.0, math.pi, n_inner + 1)[1:-1]:
        w.append(wb * math.cos(u))
        d.append(db - depth * math.sin(u))
    return np.array(w), np.array(d), n_tread + 1


@dataclass
class WheelMesh:
    """Body-fixed quads of the tire plus the spokes, with base colours and spin angles."""

    vertices: np.ndarray     # (nv, 3) body frame
    quads: np.ndarray        # (nf, 4) vertex indices, outward orientation
    colors: np.ndarray       # (nf, 3) RGB
    double_sided: np.ndarray  # (nf,) bool: spokes (no back-face culling)
    spin_angles: np.ndarray  # (n_spin,) body spin angle b of each vertex ring
    ring: np.ndarray         # (n_prof, n_spin) vertex index of profile point i at ring j
    inner_radius: float      # radius the spokes reach (m)


def wheel_mesh(profile: Profile, n_spin: int = 64, n_tread: int = 24, n_inner: int = 12,
               sectors: int = 16, spokes: int = 6) -> WheelMesh:
    """Mesh of the tire (``n_spin`` rings around the axle) and ``spokes`` spokes."""
    w, d, _ = profile_curve(profile, n_tread, n_inner)
    n_prof = len(w)
    b = 2.0 * math.pi * np.arange(n_spin) / n_spin
    sb, cb = np.sin(b), np.cos(b)
    verts = np.stack([d[:, None] * sb[None, :], np.broadcast_to(w[:, None], (n_prof, n_spin)),
                      d[:, None] * cb[None, :]], axis=-1).reshape(-1, 3)
    ring = np.arange(n_prof * n_spin).reshape(n_prof, n_spin)
    i = np.arange(n_prof)[:, None]
    j = np.arange(n_spin)[None, :]
    i1, j1 = (i + 1) % n_prof, (j + 1) % n_spin
    quads = np.stack([ring[i, j], ring[i, j1], ring[i1, j1], ring[i1, j]],
                     axis=-1).reshape(-1, 4)
    # orientation: outward normals (checked on the crown face below, flipped if needed)
    sector = ((2 * j + 1) * sectors // (2 * n_spin)) % sectors
    sector = np.broadcast_to(sector, (n_prof, n_spin)).reshape(-1)
    colors = np.where((sector % 2 == 0)[:, None], TIRE_LIGHT, TIRE_DARK).astype(float)
    colors[sector == 0] = TIRE_MARK
    v = verts[quads]
    normal = np.cross(v[:, 2] - v[:, 0], v[:, 3] - v[:, 1])
    centre = v.mean(axis=1)
    # the crown (profile index of zeta = 0) faces away from the axle: radial outward
    radial = centre.copy()
    radial[:, 1] = 0.0
    crown = n_tread // 2
    k = crown * n_spin
    if float(normal[k] @ radial[k]) < 0.0:
        quads = quads[:, ::-1]
    double = np.zeros(len(quads), bool)
    # spokes: flat quads in the wheel plane from a hub to the inside of the tire
    r_in = float(d.min())
    hub = 0.18 * r_in
    half = 0.05 * r_in
    sverts, squads = [], []
    for s in range(spokes):
        a = 2.0 * math.pi * (s + 0.5) / spokes
        ca, sa = math.cos(a), math.sin(a)
        # radial direction (sin a, 0, cos a), tangential (cos a, 0, -sin a)
        base = len(verts) + len(sverts)
        for rad, side in ((hub, -1), (r_in * 1.01, -1), (r_in * 1.01, 1), (hub, 1)):
            sverts.append((rad * sa + side * half * ca, 0.0, rad * ca - side * half * sa))
        squads.append((base, base + 1, base + 2, base + 3))
    # hub: a small polygon (octagon split in two quads and a centre fan of quads)
    base = len(verts) + len(sverts)
    for k8 in range(8):
        a = 2.0 * math.pi * k8 / 8
        sverts.append((1.6 * hub * math.sin(a), 0.0, 1.6 * hub * math.cos(a)))
    sverts.append((0.0, 0.0, 0.0))
    cidx = base + 8
    for k8 in range(0, 8, 2):
        squads.append((cidx, base + k8, base + (k8 + 1) % 8, base + (k8 + 2) % 8))
    verts = np.vstack([verts, np.array(sverts)])
    quads = np.vstack([quads, np.array(squads)])
    colors = np.vstack([colors, np.tile(SPOKE, (len(squads), 1))])
    double = np.concatenate([double, np.ones(len(squads), bool)])
    return WheelMesh(verts, quads, colors, double, b, ring, r_in)


def pose_points(body: np.ndarray, centre: np.ndarray, phi: float, theta: float,
                psi: float) -> np.ndarray:
    """World points (NED) ``centre + R body`` with ``R = Rz(psi) Rx(phi) Ry(theta)``."""
    return centre + body @ rotation_matrix(phi, theta, psi).T
