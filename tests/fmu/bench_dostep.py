"""Cost of one doStep through fmpy: RollingTorus vs an empty pythonfmu slave (same run).

Not a test (no timing assertions in tests): ``python -m tests.fmu.bench_dostep`` from the
repository root, or ``python tests/fmu/bench_dostep.py``. Builds RollingTorus and an empty
slave with the same inputs/state outputs into a temp dir, then times, interleaved and
repeated (the minimum over 9 repetitions is reported), ``setReal(2 inputs); doStep(1 ms);
getReal(...)`` per communication step.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fmu.helpers import STATE_NAMES, open_fmu  # noqa: E402

EMPTY_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class EmptySlave(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for n in ("tau_drive", "tau_steer"):
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        for n in {outputs!r}:
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''

DERIVED = ("z", "speed", "x_contact", "y_contact", "F_long", "F_lat", "F_normal",
           "mu_required", "energy", "power")


def time_steps(fmu: Path, reads: tuple[str, ...], n: int = 5000, h: float = 1e-3) -> float:
    """Mean µs per (setReal, doStep, getReal) over n steps after a warm-up."""
    inst = open_fmu(fmu, logging=False)
    try:
        inst.initialize()
        s = inst.slave
        vin = [inst.vr["tau_drive"], inst.vr["tau_steer"]]
        vout = [inst.vr[k] for k in reads]
        k = 0
        for k in range(300):
            s.setReal(vin, [0.5, 0.1])
            s.doStep(k * h, h)
            s.getReal(vout)
        k0 = k + 1
        t0 = time.perf_counter()
        for k in range(k0, k0 + n):
            s.setReal(vin, [0.5, 0.1])
            s.doStep(k * h, h)
            s.getReal(vout)
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        inst.close()


def main() -> None:
    from pythonfmu.builder import FmuBuilder

    from torus_fmu.fmu.build import build_all

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        torus = build_all(tmp, names=["RollingTorus"], cross_check=False)[0].fmu
        src = tmp / "EmptySlave.py"
        src.write_text(EMPTY_SLAVE.format(outputs=STATE_NAMES + DERIVED))
        empty = FmuBuilder.build_FMU(src, dest=tmp)
        for label, reads in (("8 state outputs", STATE_NAMES),
                             ("all 18 outputs", STATE_NAMES + DERIVED)):
            e, r = [], []
            for _ in range(9):
                e.append(time_steps(empty, reads))
                r.append(time_steps(torus, reads))
            me, mr = min(e), min(r)  # least disturbed repetition (the machine is shared)
            print(f"{label}: empty slave {me:.1f} us/step, RollingTorus {mr:.1f} us/step, "
                  f"ratio {mr / me:.2f}")


if __name__ == "__main__":
    main()
