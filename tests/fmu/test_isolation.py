"""The FMU runs on its own copy of the core: a different torus_fmu in the host, another build
of the FMU, or the project's other FMU in the same process change nothing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.cosim.fmi_driver import STATE_NAMES, Slave
from torus_fmu.fmu.build import FmuSpec, build_fmu

from .reference import run_steps as _run

ROOT = Path(__file__).resolve().parents[2]

FAKE_FILES = {
    "__init__.py": "FAKE = True\n",
    "core/__init__.py": "",
    "core/dynamics.py": "raise ImportError('the fake torus_fmu.core.dynamics was imported')\n",
    "core/integrator.py": "raise ImportError('the fake torus_fmu.core.integrator was imported')\n",
    "core/profiles.py": "raise ImportError('the fake torus_fmu.core.profiles was imported')\n",
    "fmu/__init__.py": "",
    "fmu/base.py": "raise ImportError('the fake torus_fmu.fmu.base was imported')\n",
}

SCRIPT = """
import json, sys
sys.path.insert(0, {fake!r})
import torus_fmu
assert getattr(torus_fmu, "FAKE", False), torus_fmu.__file__
import fmpy
res = fmpy.simulate_fmu({fmu!r}, stop_time=1.0, output_interval=0.01,
                        start_values={{"phi_start": 0.05, "tau_drive": 0.5, "tau_steer": 0.2}},
                        output={names!r})
print(json.dumps({{"final": [float(res[n][-1]) for n in {names!r}], "n": len(res),
                  "host": torus_fmu.__file__,
                  "core": sorted(m for m in sys.modules if m.startswith("_tfcore_"))}}))
sys.exit(0)  # a normal end (the FMUs make it safe, see torus_fmu.fmu.pythonfmu_compat)
"""


def test_a_different_torus_fmu_in_the_host_changes_nothing(torus_build, tmp_path):
    fake = tmp_path / "fake"
    for rel, text in FAKE_FILES.items():
        path = fake / "torus_fmu" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    script = SCRIPT.format(fake=str(fake), fmu=str(torus_build.fmu), names=list(STATE_NAMES))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["host"].startswith(str(fake))
    assert got["core"] == [torus_build.package] + [
        f"{torus_build.package}.{m}"
        for m in ("core", "core.defaults", "core.dynamics", "core.integrator",
                  "core.profiles", "fmu", "fmu.base", "fmu.lifecycle",
                  "fmu.pythonfmu_compat", "fmu.variables")]
    import fmpy

    res = fmpy.simulate_fmu(str(torus_build.fmu), stop_time=1.0, output_interval=0.01,
                            start_values={"phi_start": 0.05, "tau_drive": 0.5, "tau_steer": 0.2},
                            output=list(STATE_NAMES))
    assert got["n"] == len(res) == 101
    assert got["final"] == [float(res[n][-1]) for n in STATE_NAMES]


@pytest.fixture(scope="module")
def modified_build(tmp_path_factory):
    """RollingTorus built from a modified slave (drive torque doubled): same names, new code."""
    tmp = tmp_path_factory.mktemp("modified")
    src = (ROOT / "torus_fmu/fmu/rolling_torus.py").read_text()
    old = "args = (self.tau_drive, self.tau_steer)\n        if args != st.solver.args"
    assert src.count(old) == 1
    path = tmp / "rolling_torus.py"
    path.write_text(src.replace(old, old.replace("(self.tau_drive", "(2.0 * self.tau_drive")))
    return build_fmu(FmuSpec("RollingTorus", "torus_fmu.fmu.rolling_torus", source=path),
                     tmp / "dist", cross_check=False)


def test_two_builds_of_the_fmu_side_by_side_keep_their_own_code(torus_build, modified_build):
    assert modified_build.package != torus_build.package
    assert modified_build.module != torus_build.module

    def alone(fmu):
        inst = Slave(fmu)
        try:
            inst.initialize(phi_start=0.05)
            return _run(inst, 0, 40)
        finally:
            inst.close()

    ref_a = alone(torus_build.fmu)
    ref_b = alone(modified_build.fmu)
    assert ref_a != ref_b
    a = Slave(torus_build.fmu, "a")
    b = Slave(modified_build.fmu, "b")
    try:
        a.initialize(phi_start=0.05)
        b.initialize(phi_start=0.05)
        rows_a, rows_b = [], []
        for k in range(40):  # interleaved in one process
            rows_a += _run(a, k, 1)
            rows_b += _run(b, k, 1)
    finally:
        a.close()
        b.close()
    assert rows_a == ref_a
    assert rows_b == ref_b


def test_beside_the_steering_controller_fmu(built_fmus, torus_build):
    if "SteeringController" not in built_fmus:
        pytest.skip("SteeringController is not registered/built yet")
    inst = Slave(torus_build.fmu)
    try:
        inst.initialize(phi_start=0.05)
        ref = _run(inst, 0, 40)
    finally:
        inst.close()
    ctrl = Slave(built_fmus["SteeringController"].fmu, "controller")
    torus = Slave(torus_build.fmu, "torus")
    try:
        ctrl.initialize()
        torus.initialize(phi_start=0.05)
        rows = []
        for k in range(40):
            ctrl.slave.doStep(k * 0.01, 0.01)
            rows += _run(torus, k, 1)
    finally:
        ctrl.close()
        torus.close()
    assert rows == ref
    assert np.isfinite(np.array(rows)).all()
