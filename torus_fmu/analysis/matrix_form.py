"""The reduced dynamics (6) in the paper's matrix form, written with numpy.

This is an independent second implementation of :mod:`torus_fmu.core.dynamics`
for cross-checking: it builds the matrices of the paper literally

* ``Jwh = [[1,0,0],[0,c,0],[0,s,1]]``, ``Jcwh = -hat(c_h) Jwh``,
* ``I(phi) = Jwh^T Rx(phi) Ib Rx(phi)^T Jwh`` with ``Ib = diag(Ix, Iy, Ix)``,
* ``Ibar = I + m Jcwh^T Jcwh``,
* ``N_phi = (phid I3 - e1 phidot^T / 2) I'(phi) phidot``,
* ``Jtilde = psid hat(e3) Jcwh + phid Jcwh'``, ``Jcwh' = -hat(c_h') Jwh - hat(c_h) Jwh'``,
* ``Nbar = N_phi + m Jcwh^T Jtilde phidot``, ``Gbar = m g c2 e1``,
* ``Bbar = [[0, sin th_st], [1, 0], [s, cos th_st c]]``,

and solves ``Ibar phi_ddot = Bbar u - Nbar - Gbar`` with a dense solve. The
derivatives I'(phi) and Jwh'(phi) are taken analytically from the matrices
above, and c_h' from the profile identity ``c_h' = (0, rho - c3, c2)`` (eq. (2)).
Slow (numpy on 3x3 matrices); for tests and analysis only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from torus_fmu.core.dynamics import TorusModel

__all__ = ["hat", "matrices", "accelerations", "contact_force"]


def hat(v: np.ndarray) -> np.ndarray:
    """Skew matrix with ``hat(v) @ w == cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def matrices(model: TorusModel, phi: float, phidot: np.ndarray) -> dict[str, np.ndarray]:
    """All the matrices of (6) at roll ``phi`` and Euler-angle rates ``phidot``."""
    p = model.params
    rho, c2, c3 = p.profile.geometry(phi)
    s, c = np.sin(phi), np.cos(phi)
    ch = np.array([0.0, c2, c3])
    dch = np.array([0.0, rho - c3, c2])
    jwh = np.array([[1.0, 0.0, 0.0], [0.0, c, 0.0], [0.0, s, 1.0]])
    djwh = np.array([[0.0, 0.0, 0.0], [0.0, -s, 0.0], [0.0, c, 0.0]])
    ib = np.diag([p.Ix, p.Iy, p.Ix])
    rx = _rx(phi)
    inertia = jwh.T @ rx @ ib @ rx.T @ jwh
    # I'(phi) by the product rule on Jwh^T Rx Ib Rx^T Jwh
    drx = np.array([[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])
    inner = rx @ ib @ rx.T
    dinner = drx @ ib @ rx.T + rx @ ib @ drx.T
    dinertia = djwh.T @ inner @ jwh + jwh.T @ dinner @ jwh + jwh.T @ inner @ djwh
    jc = -hat(ch) @ jwh
    djc = -hat(dch) @ jwh - hat(ch) @ djwh
    e1 = np.array([1.0, 0.0, 0.0])
    e3 = np.array([0.0, 0.0, 1.0])
    phid, psid = phidot[0], phidot[2]
    jtilde = psid * hat(e3) @ jc + phid * djc
    n_phi = (phid * np.eye(3) - 0.5 * np.outer(e1, phidot)) @ dinertia @ phidot
    ibar = inertia + p.m * jc.T @ jc
    nbar = n_phi + p.m * jc.T @ jtilde @ phidot
    gbar = p.m * p.g * c2 * e1
    st = p.castor_angle
    bbar = np.array([[0.0, np.sin(st)], [1.0, 0.0], [s, np.cos(st) * c]])
    return {"I": inertia, "dI": dinertia, "Jc": jc, "Jtilde": jtilde, "Ibar": ibar,
            "Nbar": nbar, "Gbar": gbar, "Bbar": bbar}


def accelerations(model: TorusModel, phi: float, phidot: Sequence[float],
                  u: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """``phi_ddot`` (3-vector) from a dense solve of (6)."""
    phidot = np.asarray(phidot, dtype=float)
    mats = matrices(model, phi, phidot)
    rhs = mats["Bbar"] @ np.asarray(u, dtype=float) - mats["Nbar"] - mats["Gbar"]
    return np.linalg.solve(mats["Ibar"], rhs)


def contact_force(model: TorusModel, phi: float, phidot: Sequence[float],
                  u: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """``f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phidot)`` (N, heading frame)."""
    phidot = np.asarray(phidot, dtype=float)
    mats = matrices(model, phi, phidot)
    phidd = accelerations(model, phi, phidot, u)
    p = model.params
    return p.m * p.g * np.array([0.0, 0.0, 1.0]) + p.m * (mats["Jc"] @ phidd
                                                           + mats["Jtilde"] @ phidot)
