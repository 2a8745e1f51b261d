"""Reliability stress run: ``python bench/stress.py [--steps N] [--cycles N]`` (see
:mod:`torus_fmu.apps.bench.stress`)."""

import sys

from torus_fmu.apps.bench.stress import main

if __name__ == "__main__":
    sys.exit(main())
