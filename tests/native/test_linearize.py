"""torus_fmu.linearize and ``torus-fmu linearize`` on the native FMUs: A, B, C, D from the
FMU's directional derivatives against the physics core, the central-difference path,
the steady-turn trim, Fig. 3 from the FMU's Jacobian against ``analysis``'s chart (the
eigenvalues, the stability class, the paper's critical speeds at 18 deg), the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from torus_fmu import analysis, steady
from torus_fmu.cli import main
from torus_fmu.dynamics import paper_wheel
from torus_fmu.linearize import (
    REDUCED,
    FMULinearizer,
    critical_speeds,
    linearize,
    stability_chart,
)

PHI = math.radians(18.0)
THD = -math.radians(135.0)


@pytest.fixture(scope="module")
def wheel():
    return paper_wheel()


@pytest.mark.parametrize("version", [2, 3])
def test_flagship_turn_matches_the_core(native_fmu, wheel, version):
    with FMULinearizer(native_fmu("RollingTorus", version)) as lin:
        assert lin.directional
        turn = lin.steady_turn(PHI, theta_dot=THD)
        green, _ = steady.steady_yaw_rates(wheel, PHI, THD)
        assert turn["psi_dot"] == pytest.approx(green, rel=1e-13)
        res = lin.linearize({n: turn[n] for n in REDUCED})
    assert res.method == "directional derivatives" and res.step is None
    assert res.states[:3] == ("phi", "theta", "psi") and res.inputs == ("tau_drive",
                                                                        "tau_steer")
    assert np.abs(res.dx[[0, 5, 6, 7]]).max() < 1e-12  # an equilibrium of (6)
    red = res.select(states=REDUCED)
    a, b = analysis.linearize(wheel, (PHI, 0.0, THD, turn["psi_dot"]))
    assert np.abs(red.A - a).max() <= 1e-9 * np.abs(a).max()
    assert np.abs(red.B - b).max() <= 1e-9 * np.abs(b).max()
    lam = max(red.eigenvalues(), key=lambda v: v.real)
    ref = max(np.linalg.eigvals(a), key=lambda v: v.real)
    assert abs(lam - ref) <= 1e-9 * abs(ref) and lam.real > 0.0  # the turn is unstable
    sys = red.to_statespace()  # python-control, with the names
    assert sys.state_labels == list(REDUCED) and sys.input_labels == ["tau_drive",
                                                                     "tau_steer"]


def test_central_differences_agree_and_say_so(native_fmu):
    path = native_fmu("RollingTorus", 2)
    x = {"phi": 0.2, "phi_dot": 0.3, "theta_dot": -2.0, "psi_dot": 1.0}
    u = {"tau_drive": 0.4, "tau_steer": -0.2}
    exact = linearize(path, x, u)
    fd = linearize(path, x, u, method="differences", step=1e-6)
    assert fd.method == "central differences" and fd.step == 1e-6
    for m in "ABCD":
        e, f = getattr(exact, m), getattr(fd, m)
        assert np.abs(e - f).max() <= 1e-6 * max(np.abs(e).max(), 1.0), m


def test_an_fmu_without_directional_derivatives(native_fmu):
    """The native SteeringController declares none: central differences, with names."""
    path = native_fmu("SteeringController", 2)
    with pytest.raises(ValueError, match="does not provide"):
        linearize(path, method="directional")
    res = linearize(path)
    assert res.method == "central differences"
    assert res.A.shape == (len(res.states), len(res.states))
    assert res.D.shape == (len(res.outputs), len(res.inputs))
    assert "tau_steer" in res.outputs and np.isfinite(res.D).all()


def test_fig3_from_the_fmu_agrees_with_the_core(native_fmu, wheel):
    chart = stability_chart(native_fmu("RollingTorus", 2), n_speeds=40)
    core = analysis.stability_chart(wheel, n_speeds=40)
    for b in ("green", "blue"):
        f, c = chart.frequency[b], core.frequency[b]
        assert np.array_equal(np.isfinite(f), np.isfinite(c)), b
        ok = np.isfinite(c)
        assert ok.sum() > 300
        assert (np.abs(f[ok] - c[ok]) <= 1e-9 * np.abs(c[ok])).all(), b
        assert (np.sign(f[ok]) == np.sign(c[ok])).all(), b  # the stability class
    assert np.allclose(chart.critical[:, 0], core.critical[:, 0], rtol=1e-12,
                       equal_nan=True)


def test_the_papers_critical_speeds_at_18_deg(native_fmu, wheel):
    got = [math.degrees(s) for s in critical_speeds(native_fmu("RollingTorus", 3), PHI)]
    assert [round(s, 2) for s in got] == [106.82, 118.17, 152.37]
    ref = [steady.critical_pitch_rate(wheel, PHI), *analysis.stability_boundaries(wheel, PHI)]
    assert np.allclose(got, np.degrees(ref), rtol=1e-10)


def test_trim_at_a_forward_speed(native_fmu, wheel):
    with FMULinearizer(native_fmu("RollingTorus", 2)) as lin:
        turn = lin.steady_turn(PHI, speed=2.0, branch="green")
        assert wheel.speed(PHI, turn["theta_dot"], turn["psi_dot"]) == pytest.approx(2.0,
                                                                                    rel=1e-12)
        blue = lin.steady_turn(PHI, theta_dot=THD, branch="blue")
        assert blue["psi_dot"] == pytest.approx(steady.steady_yaw_rates(wheel, PHI, THD)[1],
                                                rel=1e-12)
        with pytest.raises(ValueError, match="no steady turn"):
            lin.steady_turn(PHI, theta_dot=-math.radians(50.0))


def test_cli(native_fmu, tmp_path, capsys):
    dist = native_fmu("RollingTorus", 2).parents[2]
    out = tmp_path / "lin"
    assert main(["linearize", "--dist", str(dist), "--phi", "18deg", "--speed", "135deg/s",
                 "--reduced", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "directional derivatives" in text and "eigenvalues" in text
    data = json.loads((out / "linearization.json").read_text())
    assert data["states"] == list(REDUCED)
    lam = max(abs(complex(*e["eigenvalue"])) for e in data["eigenvalues"])
    assert lam == pytest.approx(1.114066, rel=1e-6)
    assert (out / "linearization_A.csv").read_text().splitlines()[0] == "," + ",".join(
        REDUCED)
    assert main(["linearize", "--dist", str(dist), "--phi", "18deg"]) == 2
    assert "both --phi and --speed" in capsys.readouterr().err
    assert main(["linearize", "--dist", str(dist), "--phi", "18deg", "--speed",
                 "50deg/s"]) == 2
    assert "no steady turn" in capsys.readouterr().err
