"""The result plot of ``torus-fmu simulate``: time histories by quantity (degrees for
angles), the torques, the ground track, under a title that says what was run.

Any FMU's result: a panel of :data:`PANELS` shows the variables of the FMU it has
(RollingTorus or SteeringController); any other variable gets a panel of its own in its
unit. matplotlib is imported when a plot is drawn (``torus_fmu.analysis.plotting``).
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported where it is used (fast --help)
    import numpy

__all__ = ["PANELS", "format_value", "plot_result", "title"]


def format_value(name: str, value: object, variables: dict) -> str:
    """``phi = 5 deg`` (angles in degrees), ``theta_dot = -12 rad/s``, ``tau: table x``."""
    if isinstance(value, bool):
        return f"{name} = {str(value).lower()}"
    if isinstance(value, int):
        return f"{name} = {value}"
    if not isinstance(value, float):
        return f"{name}: {value}"
    unit = getattr(variables.get(name), "unit", "") or ""
    if unit in ("rad", "rad/s"):
        return f"{name} = {math.degrees(value):.4g} {unit.replace('rad', 'deg')}"
    unit = unit.replace(".", " ")  # N.m -> N m
    return f"{name} = {value:.4g}" + (f" {unit}" if unit and unit != "1" else "")


def title(model: str, start: dict, inputs: dict, end: object, variables: dict,
          initial: dict[str, str]) -> str:
    """The plot's title: the model, the start values and inputs used (the initial state
    the FMU's defaults supply included: ``initial`` maps each state output to the variable
    that sets its initial value), how the run ended."""
    def line(d: dict) -> str:
        return ", ".join(format_value(n, v, variables) for n, v in d.items())

    defaults = {}
    for state, name in initial.items():
        v = variables[name]
        if name not in start and v.start is not None and float(v.start) != 0.0:
            defaults[state] = float(v.start)
    given = line(start) if start else "the defaults"
    if defaults:
        given += f" (default: {line(defaults)})"
    parts = [f"{model}, start: {given}", f"inputs: {line(inputs) if inputs else 'none'}"]
    if end.status != "completed":
        parts.append(f"run {end.sentence}")
    return "\n".join(textwrap.fill(p, 140) for p in parts)


#: plot panels of ``simulate``: (title, variables, unit label, scale from SI); a panel
#: shows the variables of the FMU it has (RollingTorus or SteeringController)
PANELS = (
    ("roll angle and heading", ("phi", "phi_ref", "phi_ref_filtered", "psi"), "deg",
     180.0 / math.pi),
    ("roll and yaw rate", ("phi_dot", "psi_dot"), "deg/s", 180.0 / math.pi),
    ("pitch rate", ("theta_dot",), "deg/s", 180.0 / math.pi),
    ("speed", ("speed", "speed_ref", "speed_ref_filtered"), "m/s", 1.0),
    ("drive and steer torque", ("tau_drive", "tau_steer"), "N m", 1.0),
    ("contact force (tire on road)", ("F_long", "F_lat", "F_normal"), "N", 1.0),
    ("energy", ("energy",), "J", 1.0),
    ("supplied power", ("power",), "W", 1.0),
    ("friction needed", ("mu_required",), "1", 1.0),
)


def plot_result(result: numpy.ndarray, png: Path, title: str, variables: dict) -> None:
    """Time histories by quantity (degrees for angles), the torques, the ground track."""
    from torus_fmu.analysis import plotting

    names = set(result.dtype.names) - {"time"}
    panels = [(t, [n for n in vs if n in names], unit, scale)
              for t, vs, unit, scale in PANELS if any(n in names for n in vs)]
    known = {n for _, vs, _, _ in PANELS for n in vs} | {"x", "y", "x_contact", "y_contact",
                                                          "theta", "z"}
    for n in sorted(names - known):  # anything else, in its own unit (degrees for angles)
        unit = getattr(variables.get(n), "unit", "") or ""
        if unit in ("rad", "rad/s"):
            panels.append((n, [n], unit.replace("rad", "deg"), 180.0 / math.pi))
        else:
            panels.append((n, [n], unit, 1.0))
    has_track = {"x", "y"} <= names
    n_plots = len(panels) + (1 if has_track else 0)
    nrows = max(1, (n_plots + 1) // 2)
    fig, axes = plotting.figure(nrows, 2, figsize=(11, 2.6 * nrows + 0.8), squeeze=False)
    flat = [ax for row in axes for ax in row]
    t = result["time"]
    for ax, (name, vs, unit, scale) in zip(flat, panels):
        if all(getattr(variables.get(n), "type", "") == "Boolean" for n in vs):
            for n in vs:  # a Boolean: false/true steps, not a number near 1
                ax.step(t, result[n].astype(float), where="post", label=n)
            ax.set_ylim(-0.15, 1.15)
            ax.set_yticks([0.0, 1.0], ["false", "true"])
            ax.set_title(name)
            ax.set_xlabel("time (s)")
            continue
        for n in vs:
            causality = getattr(variables.get(n), "causality", "")
            ax.plot(t, result[n] * scale,
                    label=f"{n} (input)" if causality == "input" else n)
        plotting.flat_band(ax, *(result[n] * scale for n in vs))
        ax.set_title("roll angle" if name == "roll angle and heading" and "psi" not in vs
                     else name)
        ax.set_xlabel("time (s)")
        if unit:
            ax.set_ylabel(unit)
        if len(vs) > 1 or getattr(variables.get(vs[0]), "causality", "") == "input":
            ax.legend()
    used = len(panels)
    if has_track:
        ax = flat[used]
        used += 1
        ax.plot(result["y"], result["x"], label="centre of mass")
        if {"x_contact", "y_contact"} <= names:
            ax.plot(result["y_contact"], result["x_contact"], "--", label="contact path")
        ax.plot(result["y"][:1], result["x"][:1], "ko", ms=4, label="start")
        ax.set_title("ground track")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend()
    for ax in flat[used:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    plotting.save(fig, png, dpi=100)
