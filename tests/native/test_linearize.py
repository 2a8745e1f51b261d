"""torus_fmu.cosim.linearization and ``torus-fmu linearize`` on the native FMUs: A, B, C, D from the
FMU's directional derivatives against the physics core, the central-difference path,
the steady-turn trim, Fig. 3 from the FMU's Jacobian against ``analysis``'s chart (the
eigenvalues, the stability class, the paper's critical speeds at 18 deg), the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from torus_fmu.analysis import stability as analysis
from torus_fmu.apps.cli.main import main
from torus_fmu.core import steady
from torus_fmu.core.dynamics import paper_wheel
from torus_fmu.cosim.linearization import (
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
    a, b = analysis.jacobians(wheel, (PHI, 0.0, THD, turn["psi_dot"]))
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


def test_an_fmu_without_directional_derivatives(native_fmu, tmp_path):
    """An ME FMU that declares none (the benchmark's trivial native FMU, dx/dt = u - x,
    y = x): central differences, with names, and the method and step said."""
    from torus_fmu.native.make import build_native_fmu

    native_fmu("RollingTorus", 2)  # (skips without a C compiler)
    path = build_native_fmu("BenchTrivial", 2, tmp_path, windows=False)
    with pytest.raises(ValueError, match="does not provide"):
        linearize(path, method="directional")
    res = linearize(path, u={"u": 0.5})
    assert res.method == "central differences" and res.step == 1e-6
    assert res.states == ("x",) and res.inputs == ("u",) and res.outputs == ("x",)
    for m, ref in (("A", -1.0), ("B", 1.0), ("C", 1.0), ("D", 0.0)):
        assert getattr(res, m) == pytest.approx(np.array([[ref]]), abs=1e-9), m


def test_the_controller_by_its_directional_derivatives(native_fmu):
    """The native SteeringController provides them too: the same A, B, C, D as central
    differences give, to their accuracy."""
    path = native_fmu("SteeringController", 2)
    meas = {"phi": 0.25, "phi_dot": 0.01, "theta_dot": -11.0, "psi_dot": 3.0, "speed": 2.4,
            "phi_ref": 0.3, "speed_ref": 2.5}
    exact = linearize(path, None, meas, parameters={"phi_ref": 0.3, "speed_ref": 2.5})
    fd = linearize(path, None, meas, parameters={"phi_ref": 0.3, "speed_ref": 2.5},
                   method="differences")
    assert exact.method == "directional derivatives" and fd.method == "central differences"
    assert exact.states == fd.states and "tau_steer" in exact.outputs
    for m in "ABCD":
        e, f = getattr(exact, m), getattr(fd, m)
        assert np.abs(e - f).max() <= 1e-6 * max(np.abs(e).max(), 1.0), m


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


@pytest.mark.parametrize("version", [2, 3])
def test_cli_a_roll_angle_in_rad_beyond_90_deg_asks_for_deg(native_fmu, capsys, version,
                                                             tmp_path):
    """``--phi 18`` is 18 rad: the reason (no roll angle of a rolling wheel) and the hint
    ``18deg``, not "below the critical pitch rate" (issue 32); FMI 3.0 as FMI 2.0."""
    fmu = native_fmu("RollingTorus", version)
    assert main(["linearize", str(fmu), "--phi", "18", "--speed", "135deg/s",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("torus-fmu linearize: error: --phi 18: 18 rad = 1031.32 deg is no roll "
                   "angle of a steady turn (below 90 deg in magnitude); a number without a "
                   "unit is in rad: for degrees write --phi 18deg"), err
    assert "critical" not in err
    with FMULinearizer(fmu) as lin, pytest.raises(ValueError, match="below 90 deg"):
        lin.steady_turn(18.0, theta_dot=THD)
    # the help counts the states of (6)
    with pytest.raises(SystemExit):
        main(["linearize", "--help"])
    assert "four states of the paper's reduced dynamics, eq. (6)" in " ".join(
        capsys.readouterr().out.split())


def test_closed_loop_from_the_two_fmus_is_the_design(native_fmu, wheel):
    """torus + SteeringController at the flagship turn, each linearized through its FMU
    (both by their exact directional derivatives) and connected by name: the loop's
    eigenvalues are the design's LQR poles (A_a - B_a K, K the schedule's gains there),
    the reference filters' triple poles and four zeros (theta, psi, x, y are not fed
    back)."""
    from torus_fmu.core import control_design
    from torus_fmu.core.control_design import lqr_problem
    from torus_fmu.core.control_law import GainSchedule
    from torus_fmu.core.defaults import ROLL_OMEGA, SPEED_OMEGA
    from torus_fmu.cosim.linearization import interconnect
    from torus_fmu.cosim.systems import FLAGSHIP_TURN, green_turn

    phi, thd = FLAGSHIP_TURN
    op = green_turn(phi, thd)
    x = {"phi": phi, "phi_dot": 0.0, "theta_dot": thd, "psi_dot": op["psi_dot"]}
    plant = linearize(native_fmu("RollingTorus", 2), x)
    refs = {"phi_ref": phi, "speed_ref": op["speed"]}
    meas = {**x, "speed": op["speed"], **refs}
    ctrl = linearize(native_fmu("SteeringController", 2), None, meas, parameters=refs,
                     outputs=["tau_steer", "tau_drive"])
    assert ctrl.method == "directional derivatives"
    assert np.abs(ctrl.dx).max() < 1e-12  # the controller is at rest at the turn
    loop = interconnect(plant, ctrl)
    assert loop.inputs == ("phi_ref", "speed_ref")
    ev = list(np.linalg.eigvals(loop.A))
    data = json.loads((Path(control_design.__file__).parent / "gain_schedule.json")
                      .read_text())
    _, _, K, _ = GainSchedule(data).lookup(phi, op["speed"])
    Aa, Ba, _, _ = lqr_problem(wheel, (phi, 0.0, thd, op["psi_dot"]), data["weights"])
    design = np.linalg.eigvals(np.array(Aa) - np.array(Ba) @ np.array(K))
    assert (design.real < 0).all()
    for lam in design:
        j = int(np.argmin([abs(e - lam) for e in ev]))
        assert abs(ev[j] - lam) <= 1e-8 * abs(lam), (lam, ev[j])
        ev.pop(j)
    ev = np.array(ev)
    assert np.sum(np.abs(ev) < 1e-9) == 4
    # the reference filters: their states are driven by nothing else, and their block of
    # the loop's A is the companion matrix of (s + omega)^3, exactly
    f = [loop.states.index(n) for n in ("phi_f", "phi_dot_f", "phi_ddot_f", "v_f",
                                        "v_dot_f", "v_ddot_f")]
    others = [k for k in range(len(loop.states)) if k not in f]
    assert not loop.A[np.ix_(f, others)].any()
    for block, w in ((f[:3], ROLL_OMEGA), (f[3:], SPEED_OMEGA)):
        np.testing.assert_allclose(np.poly(loop.A[np.ix_(block, block)]),
                                   [1.0, 3 * w, 3 * w * w, w ** 3], rtol=1e-14)
        # a triple eigenvalue: the eigensolver's own round-off moves each of the three by
        # ~(eps |A|)^(1/3) (~5e-5 for the 3x3 companion matrix alone), their mean by
        # ~eps: the well-conditioned figure is the mean
        triple = ev[np.abs(ev + w) < 0.1 * w]
        assert len(triple) == 3
        assert abs(triple.mean() + w) <= 1e-12 * w, triple
        assert np.abs(triple + w).max() <= 1e-4 * w, triple


def test_the_docs_example_runs(native_fmu, docs_block):
    code = docs_block("linearize.md", "linearize-example")
    path = native_fmu("RollingTorus", 2)
    assert "dist/native/fmi2/RollingTorus.fmu" in code
    env: dict = {}
    exec(code.replace("dist/native/fmi2/RollingTorus.fmu", str(path)), env)
    assert env["result"].method == "directional derivatives"
    assert max(env["reduced"].eigenvalues().real) == pytest.approx(1.114066484, rel=1e-8)
