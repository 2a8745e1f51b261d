"""Scenario 4 -- a lean manoeuvre in closed loop: roll-reference steps (or a slalom).

RollingTorus + SteeringController (Gauss-Seidel, 5 ms). The wheel starts upright running
straight at ``speed`` (default 1.5 m/s); the roll reference is an input signal of the
co-simulation (``controller.phi_ref``), the speed reference a constant start value.

* ``pattern="steps"`` (default): 0 -> 15 -> -15 -> 0 deg at t = 1, 6, 11 s (issue 5's
  manoeuvre); per step the settling time into a band of 2 % of the step, the overshoot
  (:func:`torus_fmu.analysis.controller_check.step_metrics`), and the largest speed error;
* ``pattern="slalom"``: ``phi_ref = 15 deg sin(2 pi t / period)`` after 1 s; the roll
  tracking error (largest, and RMS after the first period) and the speed error.

The ground track (centre of mass and contact path) shows the S-shaped path.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from torus_fmu import paper_wheel
from torus_fmu.analysis import controller_check as control
from torus_fmu.core import steady

from . import _common as C

NAME = "lean_manoeuvre"
DEG = math.pi / 180.0
#: (time s, roll reference deg) of the step pattern
STEPS = ((0.0, 0.0), (1.0, 15.0), (6.0, -15.0), (11.0, 0.0))


def roll_reference(pattern: str, amplitude: float, period: float,
                   duration: float) -> tuple[Callable[[float], float], list[tuple[float, float]]]:
    """``(phi_ref(t), levels)``; ``levels`` are the step times/levels (rad) for ``steps``."""
    if pattern == "steps":
        scale = amplitude / (15.0 * DEG)
        levels = [(t, lv * DEG * scale) for t, lv in STEPS if t < duration]

        def ref(t: float) -> float:
            val = 0.0
            for ts, lv in levels:
                if t >= ts - 1e-12:
                    val = lv
            return val

        return ref, levels
    if pattern == "slalom":
        def ref(t: float) -> float:
            return amplitude * math.sin(2.0 * math.pi * (t - 1.0) / period) if t >= 1.0 else 0.0

        return ref, []
    raise ValueError(f"pattern must be 'steps' or 'slalom', got {pattern!r}")


def _settle(step: dict[str, Any], prefix: str = "") -> str:
    """The settling time in words (a step cut by the end of the run has none)."""
    t = step["settling_time_2pct_s"]
    return f"{prefix}{t:.3f} s" if math.isfinite(t) else "not within the run"


def _tracked_levels(res: Any, levels: list[tuple[float, float]], duration: float
                    ) -> list[tuple[float, float]]:
    """The step levels the controller tracks: each asked level, or where the controller
    clamped it into its scheduled region (the value its filtered reference settles at
    before the next step; the controller warns when it clamps)."""
    if "controller.phi_ref_filtered" not in res.names:
        return levels
    t, filt = res.time, res["controller.phi_ref_filtered"]
    out = []
    for i, (ts, lv) in enumerate(levels):
        t_next = levels[i + 1][0] if i + 1 < len(levels) else duration
        k = int(np.searchsorted(t, t_next - 1e-9)) - 1
        held = float(filt[k]) if k >= 0 else lv
        # clamped: the filtered reference settled short of the level, towards zero
        clamped = abs(held) < abs(lv) - 1e-3 and abs(held - lv) > 1e-3
        out.append((ts, held if clamped else lv))
    return out


def _step_words(s: dict[str, Any]) -> str:
    """``+0->+30 deg (+80 asked, clamped)`` or ``+0->+15 deg``."""
    text = f"{s['from_deg']:+.0f}->{s['to_deg']:+.0f} deg"
    if abs(s.get("asked_to_deg", s["to_deg"]) - s["to_deg"]) > 0.05:
        text += f" ({s['asked_to_deg']:+.0f} asked, clamped)"
    return text


def run(out_dir: str | os.PathLike = "results", fmu_dir: str | os.PathLike = "dist",
        duration: float = 16.0, step_size: float = 0.005, speed: float = 1.5,
        pattern: str = "steps", amplitude: float = 15.0 * DEG, period: float = 4.0,
        quiet: bool = False) -> dict[str, Any]:
    """Run the manoeuvre; write ``lean_manoeuvre.csv`` and ``.png``; return the summary."""
    ref, levels = roll_reference(pattern, amplitude, period, duration)
    thd0 = steady.steady_turn_at_speed(paper_wheel(), 0.0, speed)[0]
    torus = C.torus_unit(fmu_dir, theta_dot_start=thd0)
    ctrl = C.controller_unit(fmu_dir, phi_ref=0.0, speed_ref=speed)
    res = C.run([torus, ctrl], C.closed_loop(torus, ctrl), duration, step_size,
                inputs={"controller.phi_ref": ref})
    end = C.describe_end(res, duration)
    t, phi = res.time, res["torus.phi"]
    speed_err = np.abs(res["torus.speed"] - speed) / speed
    summary: dict[str, Any] = {
        "scenario": NAME, "pattern": pattern, "speed_ref_m_s": speed,
        "step_size_s": step_size, "status": end["status"], "message": end["message"],
        "t_end_s": float(t[-1]), "max_speed_error_rel": float(speed_err.max()),
        "peak_tau_steer_Nm": float(np.abs(res["controller.tau_steer"]).max()),
        "peak_tau_drive_Nm": float(np.abs(res["controller.tau_drive"]).max())}
    steps = []
    if pattern == "steps":
        tracked = _tracked_levels(res, levels, duration)
        for (_, a), (tb, b), (_, asked) in zip(tracked[:-1], tracked[1:], levels[1:]):
            nxt = [ts for ts, _ in levels if ts > tb]
            t_end = min(nxt[0] if nxt else duration, duration)
            met = control.step_metrics(t, phi, tb, t_end, a, b, 0.02 * abs(b - a))
            steps.append({"from_deg": math.degrees(a), "to_deg": math.degrees(b), "at_s": tb,
                          "asked_to_deg": math.degrees(asked),
                          "settling_time_2pct_s": met["settling_time"],
                          "overshoot_pct": 100.0 * met["overshoot"],
                          "final_error_deg": math.degrees(met["final_error"])})
        summary["steps"] = steps
    else:
        ref_v = np.array([ref(x) for x in t])
        err = np.abs(phi - ref_v)
        late = t >= 1.0 + period
        summary["max_roll_error_deg"] = float(np.degrees(err.max()))
        summary["rms_roll_error_after_first_period_deg"] = (
            float(np.degrees(np.sqrt(np.mean(err[late] ** 2)))) if late.any() else math.nan)
        if "controller.phi_ref_filtered" in res.names:
            # the part of the error that is not the controller's reference filter's lag
            summary["max_roll_error_vs_filtered_ref_deg"] = float(
                np.degrees(np.max(np.abs(phi - res["controller.phi_ref_filtered"]))))

    csv = C.write_result(res, out_dir, NAME, [torus, ctrl], duration, model="LeanManoeuvre",
                         inputs={"controller.phi_ref": f"{pattern} (see the scenario)"})
    fig, ax = C.figure(2, 2, figsize=(12, 8))
    asked = C.deg(res["controller.phi_ref"])
    filtered = (C.deg(res["controller.phi_ref_filtered"])
                if "controller.phi_ref_filtered" in res.names else None)
    clamped = filtered is not None and np.max(np.abs(asked)) > np.max(np.abs(filtered)) + 0.5
    ax[0, 0].plot(t, asked, "k--", lw=0.9,
                  label="phi_ref as given (the controller clamps it to its scheduled region)"
                  if clamped else "phi_ref")
    ax[0, 0].plot(t, C.deg(phi), lw=3.0, alpha=0.45, label="phi")
    if filtered is not None:  # on top of phi, which follows it closely
        ax[0, 0].plot(t, filtered, ":", color="tab:red", lw=1.6, zorder=3,
                      label="phi_ref after the controller's clamp and reference filter"
                      if clamped else "phi_ref after the controller's reference filter")
    ax[0, 0].set_ylabel("roll (deg)")
    ax[0, 0].legend(fontsize=7)
    if steps:
        import textwrap

        ax[0, 0].set_title(textwrap.fill("settling (2 %), overshoot: " + "; ".join(
            f"{_step_words(s)}: {_settle(s)}, {s['overshoot_pct']:.1f} %" for s in steps),
            100), fontsize=8)
    if not steps and "max_roll_error_vs_filtered_ref_deg" in summary:
        ax[0, 0].set_title(f"|phi - filtered reference| <= "
                           f"{summary['max_roll_error_vs_filtered_ref_deg']:.3f} deg; the lag "
                           "behind phi_ref is the reference filter's", fontsize=8)
    ax[1, 0].plot(t, 100.0 * (res["torus.speed"] - speed) / speed)
    ax[1, 0].set_ylabel("speed error (% of speed_ref)")
    ax[1, 0].set_title(f"speed_ref = {speed:g} m/s, max |error| "
                       f"{100 * summary['max_speed_error_rel']:.3f} %", fontsize=8)
    C.torque_panel(ax[0, 1], res)
    C.time_axes(ax[0, 0], ax[1, 0], ax[0, 1])
    C.ground_track(ax[1, 1], res)
    ax[1, 1].set_title("ground track", fontsize=9)
    fig.suptitle(f"Lean manoeuvre ({pattern}) at {speed:g} m/s: RollingTorus + "
                 "SteeringController", fontsize=10)
    png = C.save_figure(fig, out_dir, NAME)
    summary["csv"] = str(csv)
    summary["png"] = [str(png)]
    if not quiet:
        if steps:
            body = "; ".join(f"{_step_words(s)} settles (2 %) "
                             f"{_settle(s, 'in ')}, overshoot {s['overshoot_pct']:.2f} %"
                             for s in steps)
        else:
            body = (f"slalom +-{math.degrees(amplitude):.0f} deg, period {period:g} s: max roll "
                    f"error {summary['max_roll_error_deg']:.2f} deg, RMS after the first period "
                    f"{summary['rms_roll_error_after_first_period_deg']:.2f} deg (against the "
                    f"controller's filtered reference: max "
                    f"{summary.get('max_roll_error_vs_filtered_ref_deg', math.nan):.3f} deg)")
        print(f"[{NAME}] at {speed:g} m/s: {body}; max speed error "
              f"{100 * summary['max_speed_error_rel']:.3f} %")
        C.say_end(NAME, "the run", end)
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line: ``python -m scenarios.lean_manoeuvre [--pattern steps|slalom] ...``."""
    p = C.arg_parser(__doc__, duration=16.0, step=0.005, prog=prog)
    p.add_argument("--speed", type=C.positive, default=1.5, help="speed reference in m/s (1.5)")
    p.add_argument("--pattern", choices=("steps", "slalom"), default="steps",
                   help="roll reference: steps 0 -> A -> -A -> 0, or a slalom (steps)")
    p.add_argument("--amplitude", type=C.positive, default=15.0,
                   help="roll reference amplitude A in deg (15)")
    p.add_argument("--period", type=C.positive, default=4.0,
                   help="slalom period in s (4)")
    a = p.parse_args(argv)
    return C.execute(p, run, args=a, out_dir=a.out, fmu_dir=a.dist, duration=a.duration,
                     step_size=a.step_size, speed=a.speed, pattern=a.pattern,
                     amplitude=a.amplitude * DEG, period=a.period)


if __name__ == "__main__":
    sys.exit(main())
