"""Reliability stress run: ``python bench/stress.py [--steps N] [--cycles N]`` (see
:mod:`torus_fmu.stress`)."""

from torus_fmu.process import exit_process
from torus_fmu.stress import main

if __name__ == "__main__":
    exit_process(main())  # not sys.exit: see torus_fmu.process
