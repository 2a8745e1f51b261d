"""Run the benchmarks: ``python bench/run.py [--size tiny|full]`` (same as ``torus-fmu bench``)."""

from torus_fmu.bench import main
from torus_fmu.process import exit_process

if __name__ == "__main__":
    exit_process(main())  # not sys.exit: see torus_fmu.process
