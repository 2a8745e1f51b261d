"""The pieces every command line of the project shares (``torus-fmu``, its subcommands, the
scenarios): one-line errors, argument types, ``NAME=VALUE`` assignments checked against an
FMU's variables, and the optional extras named with the line that installs them.

Kept free of heavy imports (``torus-fmu --help`` imports this module).
:mod:`torus_fmu.apps.cli.main`
and :mod:`torus_fmu.apps.cli.animate_command` both import from here; neither imports the other.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

__all__ = [
    "EXTRAS",
    "ArgumentParser",
    "Assignment",
    "CLIError",
    "assignment",
    "assignments",
    "count",
    "finite",
    "install_line",
    "missing_modules",
    "number_with_unit",
    "positive",
    "progress",
    "require_extra",
    "steady_turn_at",
    "value_for",
]


class CLIError(Exception):
    """A user error: printed as one line without a traceback, exit status 2."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: MESSAGE (see PROG --help)`` on stderr
    and exit status 2, instead of the whole usage block before the message."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def progress(msg: str) -> None:
    """A progress line on stderr (results go to stdout)."""
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------- argument types
def finite(text: str) -> float:
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number")
    return value


def positive(text: str) -> float:
    """An argparse type: a finite number > 0 (also used by the scenarios' parsers)."""
    value = finite(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be a positive number")
    return value


def count(minimum: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text} must be at least {minimum}")
        return value

    return parse


def assignment(option: str) -> Callable[[str], str]:
    """An argparse type for ``option NAME=VALUE``: refuses, while the command line is
    parsed, an item without ``=`` (``--start phi_start 0.1``: the space) with the
    spelling to use."""
    def parse(text: str) -> str:
        if "=" not in text:
            raise argparse.ArgumentTypeError(
                f"'{text}' is not NAME=VALUE: write it as one word, "
                f"{option} {text.strip() or 'NAME'}=VALUE")
        return text

    return parse


# --------------------------------------------------------------------- NAME=VALUE
class Assignment(NamedTuple):
    """One ``NAME=VALUE`` item: the name, the value's text, the item as given."""

    name: str
    text: str
    item: str


def assignments(items: Sequence[str] | None, what: str) -> dict[str, Assignment]:
    """``NAME=VALUE`` items by name; refused (:class:`CLIError`): an item without ``=`` or
    without a name, and a name given twice (nothing is silently overridden)."""
    out: dict[str, Assignment] = {}
    for item in items or ():
        if "=" not in item:
            raise CLIError(f"{what} '{item}' is not of the form NAME=VALUE")
        name, _, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not name:
            raise CLIError(f"{what} '{item}' has no name before '=' (NAME=VALUE)")
        if name in out:
            raise CLIError(f"{what} {name} is given twice ('{out[name].item}' and '{item}'): "
                           "give each name once")
        out[name] = Assignment(name, text, item)
    return out


#: a number, optionally followed by a unit (``5``, ``-1e-3``, ``5deg``, ``-600 deg/s``)
_VALUE = re.compile(r"^([-+]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|nan))\s*(.*)$",
                    re.IGNORECASE)
_BOOLEANS = {"true": True, "false": False, "1": True, "0": False}


def number_with_unit(what: str, a: Assignment) -> tuple[float, str]:
    """The finite number of ``a`` and the unit text after it (``5deg`` -> (5.0, 'deg'))."""
    m = _VALUE.match(a.text)
    if not m:
        raise CLIError(f"{what} '{a.item}': '{a.text}' is not a number")
    value = float(m.group(1))
    if not math.isfinite(value):
        raise CLIError(f"{what} '{a.item}': the value must be finite")
    return value, m.group(2).strip()


def value_for(what: str, a: Assignment, var: Any, md: Any) -> float | int | bool:
    """The value ``a`` gives the FMU variable ``var`` (an fmpy ``ScalarVariable`` of the
    model description ``md``), in the variable's type: ``true``/``false`` (or 1/0) for a
    Boolean, a whole number for an Integer, a number with an optional unit for a Real
    (the variable's own unit or one of its display units, ``deg`` on ``rad``, converted
    by the display unit's factor and offset: display = factor * value + offset)."""
    kind = getattr(var, "type", "Real")
    if kind == "Boolean":
        value = _BOOLEANS.get(a.text.lower())
        if value is None:
            raise CLIError(f"{what} '{a.item}': {var.name} is a Boolean: give true or false")
        return value
    if kind in ("Integer", "Enumeration"):
        try:
            return int(a.text)
        except ValueError:
            raise CLIError(f"{what} '{a.item}': {var.name} is an {kind}: give a whole "
                           "number") from None
    if a.text.lower() in ("true", "false"):
        raise CLIError(f"{what} '{a.item}': {var.name} is a Real: give a number, not "
                       f"'{a.text}'")
    value, unit_text = number_with_unit(what, a)
    if not unit_text:
        return value
    unit = getattr(var, "unit", None) or ""
    if unit_text == unit:
        return value
    displays = []
    for u in getattr(md, "unitDefinitions", None) or ():
        if u.name == unit:
            displays = list(u.displayUnits)
    for d in displays:
        if d.name == unit_text:
            return (value - (d.offset or 0.0)) / d.factor
    accepted = " or ".join(f"'{x}'" for x in [unit] + [d.name for d in displays] if x)
    raise CLIError(f"{what} '{a.item}': {var.name} is in {unit or 'no unit'}, so "
                   f"'{unit_text}' does not apply"
                   + (f" (give a plain number, or {accepted})" if accepted else
                      " (give a plain number)"))


def steady_turn_at(phi_text: str, speed_text: str) -> tuple[float, dict[str, float]]:
    """``--phi`` and ``--speed`` of a steady turn (``torus-fmu linearize``, ``torus-fmu
    plan``): the roll angle in rad (``18deg``; rad without a unit) and how the speed is
    given, ``{"theta_dot": -|rate|}`` for ``135deg/s`` or ``2.4rad/s`` (the pitch rate's
    magnitude; forward rolling has theta_dot < 0) or ``{"speed": v}`` for a plain number
    or ``m/s`` (forward speed). Raises :class:`CLIError` (one line)."""
    phi, unit = number_with_unit("--phi", Assignment("--phi", phi_text.strip(), phi_text))
    if unit not in ("", "rad", "deg"):
        raise CLIError(f"--phi '{phi_text}': give rad or deg")
    phi = math.radians(phi) if unit == "deg" else phi
    value, unit = number_with_unit("--speed", Assignment("--speed", speed_text.strip(),
                                                         speed_text))
    if unit in ("deg/s", "rad/s"):
        return phi, {"theta_dot": -abs(math.radians(value) if unit == "deg/s" else value)}
    if unit in ("", "m/s"):
        return phi, {"speed": value}
    raise CLIError(f"--speed '{speed_text}': m/s, deg/s or rad/s")


# --------------------------------------------------------------------- the extras
#: the optional extras of ``pyproject.toml`` by name: the modules (import names) each
#: capability needs
EXTRAS: dict[str, tuple[str, ...]] = {
    "viewer": ("plotly", "imageio", "imageio_ffmpeg"),
    "sweep": ("distributed", "pandas", "pyarrow", "tqdm"),
    "docs": ("sphinx", "myst_nb", "furo", "ipykernel"),
    "plan": ("casadi",),
}


def missing_modules(modules: Sequence[str]) -> list[str]:
    """The import names of ``modules`` that are not installed."""
    return [m for m in modules if importlib.util.find_spec(m) is None]


def install_line(extra: str) -> str:
    """The command that installs ``extra``: ``pip install -e '.[extra]'`` for the clone this
    package runs from (the clone's path when it is not the working directory), else
    ``pip install 'torus-fmu[extra]'``."""
    root = Path(__file__).resolve().parents[3]
    if (root / "pyproject.toml").is_file():
        here = root == Path.cwd().resolve()
        return f"pip install -e '{'.' if here else root}[{extra}]'"
    return f"pip install 'torus-fmu[{extra}]'"


def require_extra(extra: str, what: str, modules: Sequence[str] | None = None) -> None:
    """Raise :class:`CLIError` (one line, exit 2) when ``what`` cannot run because modules
    of the ``extra`` (default: all of them) are not installed, naming the line that installs
    them: ``the MP4 needs imageio_ffmpeg (the 'viewer' extra): pip install -e '.[viewer]'``."""
    missing = missing_modules(EXTRAS[extra] if modules is None else modules)
    if missing:
        raise CLIError(f"{what} needs {', '.join(missing)} (the '{extra}' extra): "
                       f"{install_line(extra)}")
