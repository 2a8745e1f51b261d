"""The drawn wheel touches the ground where the physics core says, to within a pixel."""

from __future__ import annotations

import numpy as np
import pytest

from torus_fmu.apps.viewer.data import load_run
from torus_fmu.apps.viewer.mesh import pose_points, profile_curve, wheel_mesh
from torus_fmu.apps.viewer.video import Options, Renderer
from torus_fmu.core.profiles import PolynomialProfile


def _bilinear_distance(quads_xyz: np.ndarray, p: np.ndarray, n: int = 24) -> float:
    """Smallest distance from ``p`` to the (bilinear) quads (m)."""
    s = np.linspace(0.0, 1.0, n)
    a, b = np.meshgrid(s, s, indexing="ij")
    w = np.stack([(1 - a) * (1 - b), a * (1 - b), a * b, (1 - a) * b], -1).reshape(-1, 4)
    pts = np.einsum("kc,fcx->fkx", w, quads_xyz)
    return float(np.min(np.linalg.norm(pts - p, axis=-1)))


def test_contact_point_on_ground_and_on_drawn_surface(turn_csv):
    run = load_run(turn_csv)
    r = Renderer(run, Options())
    tire = ~r.mesh.double_sided
    fine = wheel_mesh(run.model.params.profile, n_spin=1440, n_tread=180, n_inner=8)
    for i in np.linspace(0, len(run.t) - 1, 7).astype(int):
        pose = {k: float(getattr(run, k)[i]) for k in ("phi", "theta", "psi", "x", "y")}
        sc = r.scene(pose)
        cam = r.camera_at(sc["centre"])
        px = 1.0 / cam.pixels_per_metre(sc["contact"])  # metres per pixel there
        c = sc["contact"]
        assert c[2] == 0.0
        # the FMU's own contact output agrees with the pose the viewer reconstructs
        assert abs(c[0] - run.extra["x_contact"][i]) < 1e-9
        assert abs(c[1] - run.extra["y_contact"][i]) < 1e-9
        # the drawn faces pass within a pixel of the contact point
        fv = sc["verts"][r.mesh.quads[tire]]
        near = np.linalg.norm(fv.mean(axis=1) - c, axis=1) < 0.08
        assert _bilinear_distance(fv[near], c) < px
        # the true surface's lowest point is the contact point, on the ground
        v = pose_points(fine.vertices, sc["centre"], pose["phi"], pose["theta"], pose["psi"])
        low = v[np.argmax(v[:, 2])]
        assert abs(low[2]) < 0.05 * px  # z = 0 within a twentieth of a pixel
        assert np.linalg.norm(low[:2] - c[:2]) < px
        # and nothing of the drawn wheel is below the ground
        assert sc["verts"][:, 2].max() < 0.05 * px


def test_profile_curve_is_the_torus_tube():
    from torus_fmu.core.profiles import StandardTorus

    w, d, n = profile_curve(StandardTorus(0.2, 0.1), 24, 12)
    assert np.allclose(np.hypot(w, d - 0.2), 0.1)  # the whole tube, inner closure included
    assert d.max() == pytest.approx(0.3) and n == 25
    w, d, _ = profile_curve(PolynomialProfile(0.2, 0.1, k2=0.5), 24, 12)
    assert d.max() == pytest.approx(0.3) and not np.allclose(np.hypot(w, d - 0.2), 0.1)


def test_general_profile_touches_where_the_physics_says():
    prof = PolynomialProfile(0.2, 0.1, k2=0.8)
    fine = wheel_mesh(prof, n_spin=720, n_tread=360, n_inner=4)
    for phi in (0.0, 0.3, -0.6):
        _, c2, c3 = prof.geometry(phi)
        v = pose_points(fine.vertices, np.array([0.0, 0.0, -c3]), phi, 1.3, 0.4)
        low = v[np.argmax(v[:, 2])]
        want = np.array([-np.sin(0.4) * c2, np.cos(0.4) * c2])  # x + Rz(psi) c_h
        assert abs(low[2]) < 1e-5 and np.linalg.norm(low[:2] - want) < 2e-3
