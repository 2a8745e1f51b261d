"""The native FMUs' Windows binaries (win64 / x86_64-windows) run under wine in a small C
host built with mingw-w64 (LoadLibrary), for FMI 2.0 and 3.0 Co-Simulation, the wheel
alone and the closed loop of both FMUs, and agree with the Linux binaries driven by the
same host to 1e-12 of each signal's scale (measured: about 5e-14, the two C libraries'
last bits)."""

from __future__ import annotations

import math
import shutil

import pytest

from .hosts import TURN, TURN_STOP
from .wine import build, relative_difference, run, server, why_no_wine

pytestmark = pytest.mark.skipif(why_no_wine() is not None, reason=str(why_no_wine()))


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    built = build(tmp_path_factory.mktemp("cs_host"))
    with server():
        yield built


@pytest.fixture(scope="module")
def extracted(fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("wine_fmus")

    def get(version: int, name: str):
        target = d / f"{name}{version}"
        if not target.exists():
            shutil.unpack_archive(str(fmus(f"fmi{version}", name)), target, "zip")
        return target
    return get


def flagship_start() -> dict[str, float]:
    from scenarios.stabilized_turn import PHI, THETA_DOT, operating_point

    op = operating_point()
    return {"phi_start": PHI + math.radians(1.0), "theta_dot_start": THETA_DOT,
            "psi_dot_start": op["psi_dot"], "c:phi_ref": PHI, "c:speed_ref": op["speed"]}


@pytest.mark.parametrize("version", [2, 3])
def test_the_wheel_alone_under_wine_agrees_with_linux(hosts, extracted, version):
    linux, windows = hosts
    torus = extracted(version, "RollingTorus")
    a = run(linux, version, TURN_STOP, 0.01, torus, None, TURN)
    b = run(windows, version, TURN_STOP, 0.01, torus, None, TURN)
    assert a[0] == 0 and b[0] == 0, a[2] + b[2]
    assert len(a[1]) == round(TURN_STOP / 0.01) + 1
    assert relative_difference(a[1], b[1]) <= 1e-12


@pytest.mark.parametrize("version", [2, 3])
def test_the_closed_loop_under_wine_agrees_with_linux_and_holds_the_turn(hosts, extracted,
                                                                         version):
    from scenarios.stabilized_turn import PHI

    linux, windows = hosts
    dirs = extracted(version, "RollingTorus"), extracted(version, "SteeringController")
    a = run(linux, version, 6.0, 0.005, *dirs, flagship_start())
    b = run(windows, version, 6.0, 0.005, *dirs, flagship_start())
    assert a[0] == 0 and b[0] == 0, a[2] + b[2]
    assert relative_difference(a[1], b[1]) <= 1e-12
    held = b[1][b[1][:, 0] >= 5.0 - 1e-9, 1]
    assert len(held) > 100 and math.degrees(max(abs(held - PHI))) < 0.2
