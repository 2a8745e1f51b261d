"""Run the benchmarks: ``python bench/run.py [--size tiny|full]`` (same as ``torus-fmu bench``)."""

import sys

from torus_fmu.apps.bench.suite import main

if __name__ == "__main__":
    sys.exit(main())
