"""``python -m torus_fmu.cosim FILE.ssp``: run an SSP in several engines and compare them."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .engines import ENGINES, compare_engines


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m torus_fmu.cosim SSP [--stop-time S] [--step S] [--engines a,b,c]``:
    run an SSP in several engines and print their largest differences to the first."""
    p = argparse.ArgumentParser(prog="python -m torus_fmu.cosim",
                                description="Run an SSP in several co-simulation engines "
                                "and compare them")
    p.add_argument("ssp")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step", type=float, default=None, help="communication step (s)")
    p.add_argument("--engines", default="master,libcosim,fmpy.ssp",
                   help=f"comma-separated, the first is the reference: {', '.join(ENGINES)}")
    a = p.parse_args(argv)
    out = compare_engines(a.ssp, a.stop_time, a.step, engines=a.engines.split(","))
    for name, res in out["results"].items():
        print(f"{name}: {res.status} {res.steps} steps in {res.wall_time:.2f} s"
              + (f" ({res.message})" if res.message else ""))
    for name, d in out["diff"].items():
        worst = max((k for k in d if not k.startswith("_")), key=lambda k: d[k], default=None)
        print(f"{name} vs {out['reference']}: max |diff| {out['max_diff'][name]:.3e}"
              + (f" ({worst})" if worst else "") + f" over {int(d['_rows'])} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
