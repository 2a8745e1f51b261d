"""Regenerate the README's GIFs of the flagship scenario (docs/stabilized_turn_*.gif).

The unstable steady turn at 18 deg roll, 135 deg/s (scenarios.stabilized_turn) after a
-1 deg roll disturbance: closed loop (RollingTorus + SteeringController) holds the turn;
open loop (RollingTorus alone) falls at about 1.6 s. Run from the repository root after
``torus-fmu build``::

    python docs/make_gifs.py [--dist dist] [--out docs]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from scenarios import _common as C
from scenarios import stabilized_turn as S
from torus_fmu.apps.viewer.data import load_run
from torus_fmu.apps.viewer.video import Options, render_video

SIZE = (400, 300)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dist", default="dist")
    p.add_argument("--out", default="docs")
    a = p.parse_args(argv)
    op = S.operating_point()
    phi0 = S.PHI - math.radians(1.0)
    start = dict(phi=phi0, theta_dot=S.THETA_DOT, psi_dot=op["psi_dot"])
    out = Path(a.out)
    with tempfile.TemporaryDirectory() as tmp:
        torus = C.torus_unit(a.dist, **start)
        ctrl = C.controller_unit(a.dist, phi_ref=S.PHI, speed_ref=op["speed"])
        closed = C.run([torus, ctrl], C.closed_loop(torus, ctrl), 6.0, 0.005)
        opened = C.run([C.torus_unit(a.dist, **start)], [], 6.0, 0.005)
        for res, name, opts in (
                (closed, "closed_loop", Options(fps=12.0, width=SIZE[0], height=SIZE[1],
                                                camera="fixed", gif=True, hold=0.5)),
                (opened, "open_loop", Options(fps=12.0, speed=0.5, width=SIZE[0],
                                              height=SIZE[1], camera="fixed", gif=True,
                                              hold=2.0))):
            csv = C.write_result(res, tmp, f"stabilized_turn_{name}")
            info = render_video(load_run(csv), out / f"stabilized_turn_{name}.gif", opts)
            print(f"{info['path']}: {info['frames']} frames, {info['bytes'] / 1e6:.2f} MB, "
                  f"run status {res.status}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
