"""A C master with no Python (host/closed_loop.c, written against the FMI 2.0 headers)
runs the closed loop of the two native FMUs: it holds the flagship unstable turn
(18 deg, 135 deg/s, +1 deg kick) within 0.2 deg after 5 s, and loads and exits cleanly
with an empty environment (env -i) 100 times out of 100. The flagship SSP with the native
FMUs runs in libcosim's C library from a C program under env -i (no libpython)."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.cosim.native_loop import build_host


@pytest.fixture(scope="module")
def host(native_fmu, tmp_path_factory):
    from scenarios.stabilized_turn import PHI, THETA_DOT, operating_point

    d = tmp_path_factory.mktemp("c_host")
    exe = build_host(d / "bin")
    dirs = []
    for name in ("RollingTorus", "SteeringController"):
        target = d / name
        shutil.unpack_archive(str(native_fmu(name, 2)), target, "zip")
        dirs.append(str(target))
    op = operating_point()
    args = [str(exe), *dirs, repr(PHI + math.radians(1.0)), repr(THETA_DOT),
            repr(op["psi_dot"]), repr(PHI), repr(op["speed"])]
    return args


def _parse(line: str) -> dict[str, float]:
    return {k: float(v) for k, v in (kv.split("=") for kv in line.split())}


def test_c_host_holds_the_unstable_turn(host):
    res = subprocess.run(["env", "-i", *host, "6.0", "0.005", "5.0"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = _parse(res.stdout)
    assert out["ok"] == 1 and out["end_time"] == pytest.approx(6.0)
    assert out["max_roll_error_deg"] < 0.2
    assert res.stderr == ""


def test_c_host_env_i_100_of_100(host):
    cmd = " ".join(["env", "-i", *(f"'{a}'" for a in host), "5.0", "0.005", "5.0"])
    script = (f"n=0; for i in $(seq 100); do {cmd} > /dev/null 2>> err.txt || exit 1; "
              "n=$((n+1)); done; echo $n")
    res = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=300,
                         cwd=host[1])
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "100"
    with open(f"{host[1]}/err.txt") as f:
        assert f.read() == ""


def test_flagship_ssp_with_native_fmus_in_libcosim_c_library(native_fmu, built_fmus,
                                                             tmp_path):
    """Issue 12's SSP tool of another kind, with the native FMUs: the project's flagship
    SSP (scenarios.stabilized_turn.write_flagship_ssp) with the native FMI 2.0 FMUs in
    place of the pythonfmu ones, run through libcosim's C library by the C program
    tests/cosim/ssp_host.c under ``env -i`` -- no libpython preload, no PYTHONHOME, no
    environment at all. It holds the turn and follows the pythonfmu FMUs in the project's
    master."""
    libcosimpy = pytest.importorskip("libcosimpy")
    from fmpy import read_model_description

    from scenarios.stabilized_turn import write_flagship_ssp
    from tests.cosim.test_flagship import BAND_DEG, STOP, roll_error_after_5s_deg
    from torus_fmu.cosim import run_ssp_master
    from torus_fmu.native.make import compiler

    libdir = Path(libcosimpy.__file__).parent / "libcosimc"
    exe = tmp_path / "ssp_host"
    subprocess.run([compiler(), "-O1", "-Wall", "-Werror", "-o", str(exe),
                    str(Path(__file__).parents[1] / "cosim" / "ssp_host.c"), f"-L{libdir}",
                    "-l:libcosimc.so", f"-Wl,-rpath,{libdir}"], check=True)
    native_dir = native_fmu("RollingTorus", 2).parent
    ssp = write_flagship_ssp(tmp_path / "native.ssp", native_dir, stop_time=STOP)
    vr = read_model_description(str(native_dir / "RollingTorus.fmu")).modelVariables
    phi_vr = next(v.valueReference for v in vr if v.name == "phi")
    n = int(round(STOP / 0.005))
    out = subprocess.run(["env", "-i", str(exe), str(ssp), str(n), "torus", str(phi_vr)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = np.array([[float(x) for x in ln.split(",")] for ln in out.stdout.splitlines()[1:]])
    assert len(rows) == n
    assert roll_error_after_5s_deg(rows[:, 0], rows[:, 1]) < BAND_DEG
    # the same SSP with the pythonfmu FMUs in the project's master
    py_ssp = write_flagship_ssp(tmp_path / "pythonfmu.ssp",
                                built_fmus["RollingTorus"].fmu.parent, stop_time=STOP)
    master = run_ssp_master(py_ssp, record=["torus.phi"])
    final_diff_deg = math.degrees(abs(rows[-1, 1] - master["torus.phi"][-1]))
    assert final_diff_deg < 1e-6
    np.testing.assert_allclose(rows[:, 1], master["torus.phi"][1:], rtol=0, atol=1e-9)
