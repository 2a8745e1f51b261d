"""A C master with no Python (host/closed_loop.c, written against the FMI 2.0 headers)
runs the closed loop of the two native FMUs: it holds the flagship unstable turn
(18 deg, 135 deg/s, +1 deg kick) within 0.2 deg after 5 s, and loads and exits cleanly
with an empty environment (env -i) 100 times out of 100."""

from __future__ import annotations

import math
import shutil
import subprocess

import pytest

from torus_fmu.native.build import build_host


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
