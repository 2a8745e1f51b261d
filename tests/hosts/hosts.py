"""The FMI hosts of this machine as the tests drive them, and the Python core's answers.

Each runner drives one host the way its users do (a command line with an empty
environment, or the host's Python API) and returns what it recorded; the reference for
every figure is the physics core (:func:`torus_fmu.analysis.reference.simulate`, DOP853 at 1e-12).
The same runners serve the focused tests and the compatibility matrix
(:mod:`tests.hosts.matrix`).

The external tools (``fmusim``, ``fmuCheck.linux64``) are found by tests/external_tools.py
(``$TORUS_FMUSIM``, ``$TORUS_FMUCHECK``, else ``shared/tools`` beside the repository or a
folder above it).
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import external_tools
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: the manoeuvre every host runs: a leaning wheel, rolling and turning (it stays up 3 s)
TURN = {"phi_start": 0.3, "theta_dot_start": -10.0, "psi_dot_start": 1.0}
TURN_STOP = 3.0
#: the fall: leaning, not rolling; the terminal event |phi| = phi_max at about 0.495 s
FALL = {"phi_start": 0.3, "theta_dot_start": 0.0}
FALL_STOP = 2.0
INTERVAL = 0.01
ANGLES = ("phi", "theta", "psi")


def tool(name: str) -> Path | None:
    """``fmusim`` or ``fmuCheck.linux64`` (tests/external_tools.py finds them)."""
    return external_tools.tool(name)


def why_no_tool(name: str) -> str:
    return external_tools.missing(name)


@dataclass
class Run:
    """What a host recorded: exit status, columns by name, its log."""

    returncode: int
    data: dict[str, np.ndarray] = field(default_factory=dict)
    log: str = ""


def read_csv(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file() or path.stat().st_size == 0:
        return {}
    arr = np.genfromtxt(path, delimiter=",", names=True, deletechars="", ndmin=1)
    return {n.strip('"'): np.asarray(arr[n], dtype=float) for n in arr.dtype.names}


def fmusim(fmu: Path, kind: str, start: dict[str, float], stop: float, out_dir: Path, *,
           extra: tuple[str, ...] = (), tolerance: float | None = None) -> Run:
    """Reference-FMUs' fmusim under ``env -i``; ``kind`` "cs" or "me" (CVODE)."""
    exe = tool("fmusim")
    assert exe is not None, why_no_tool("fmusim")
    out = out_dir / f"fmusim_{fmu.parent.name}_{fmu.stem}_{kind}.csv"
    cmd = ["env", "-i", str(exe), "--interface-type", kind, "--stop-time", repr(stop),
           "--output-interval", repr(INTERVAL), "--output-file", str(out)]
    if kind == "me":
        cmd += ["--solver", "cvode", "--tolerance", repr(tolerance or 1e-10)]
    for k, v in start.items():
        cmd += ["--start-value", k, repr(v)]
    res = subprocess.run([*cmd, *extra, str(fmu)], capture_output=True, text=True,
                         timeout=300)
    return Run(res.returncode, read_csv(out), res.stdout + res.stderr)


def fmu_check(fmu: Path, kind: str, stop: float, out_dir: Path, step: float = 1e-3,
              preload: str | None = None) -> Run:
    """The FMU Compliance Checker under ``env -i`` (it sets no start values: defaults);
    ``preload``: a library put in LD_PRELOAD (the checker is not linked to libm)."""
    exe = tool("fmuCheck.linux64")
    assert exe is not None, why_no_tool("fmuCheck.linux64")
    out = out_dir / f"check_{fmu.parent.name}_{fmu.stem}_{kind}.csv"
    log = out_dir / f"check_{fmu.parent.name}_{fmu.stem}_{kind}.txt"
    env = [f"LD_PRELOAD={preload}"] if preload else []
    res = subprocess.run(["env", "-i", *env, str(exe), "-k", kind, "-s", repr(stop), "-h",
                          repr(step), "-o", str(out), "-e", str(log), str(fmu)],
                         capture_output=True, text=True, timeout=300)
    return Run(res.returncode, read_csv(out), (log.read_text() if log.is_file() else "")
               + res.stdout + res.stderr)


def fmpy_run(fmu: Path, kind: str, start: dict[str, float], stop: float, **kw) -> Run:
    """fmpy.simulate_fmu: "cs" (CoSimulation) or "me" (ModelExchange, CVODE at 1e-10)."""
    import fmpy

    if kind == "me":
        kw = dict(fmi_type="ModelExchange", relative_tolerance=1e-10, **kw)
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=INTERVAL,
                            start_values=start, **kw)
    return Run(0, {n: np.asarray(res[n], dtype=float) for n in res.dtype.names})


def _initial_state(start: dict[str, float]) -> list[float]:
    from torus_fmu.cosim.fmi_driver import STATE_NAMES
    from torus_fmu.fmu.rolling_torus import RollingTorus

    defaults = {v.name: v.start for v in RollingTorus.VARIABLES}
    return [start.get(f"{n}_start", defaults[f"{n}_start"]) for n in STATE_NAMES]


@lru_cache(maxsize=32)
def _core(start: tuple, times: tuple):
    from torus_fmu import paper_wheel
    from torus_fmu.analysis.reference import simulate

    t = np.asarray(times)
    return simulate(paper_wheel(), _initial_state(dict(start)), (0.0, float(t[-1])),
                    rtol=1e-12, atol=1e-14, t_eval=t)


def core_error(run: Run, start: dict[str, float], stop: float) -> float:
    """Largest |angle - Python core| (rad) over the angles the run recorded (of phi,
    theta, psi) at its own times up to ``stop``; inf when it recorded too little."""
    t = run.data.get("time")
    if t is None or len(t) < 2 or t[-1] < stop - 1e-9:
        return float("inf")
    keep = t <= stop + 1e-9
    ref = _core(tuple(sorted(start.items())), tuple(float(x) for x in t[keep]))
    errors = [float(np.max(np.abs(run.data[name][keep] - ref.y[i])))
              for i, name in enumerate(ANGLES) if name in run.data]
    return max(errors) if errors else float("inf")


@lru_cache(maxsize=1)
def core_fall_time() -> float:
    """When |phi| reaches phi_max in the Python core (the FMUs' terminal event), FALL."""
    from torus_fmu import paper_wheel
    from torus_fmu.analysis.reference import simulate
    from torus_fmu.fmu.rolling_torus import RollingTorus

    phi_max = next(v.start for v in RollingTorus.VARIABLES if v.name == "phi_max")

    def fall(t, y):
        return phi_max - abs(y[0])
    fall.terminal = True
    res = simulate(paper_wheel(), _initial_state(FALL), (0.0, FALL_STOP), rtol=1e-12,
                   atol=1e-14, events=[fall])
    return float(res.t_events[0][0])


def magnitude(x: float) -> str:
    """An error as the power of ten above it ("<= 1e-9"), stable across machines."""
    if not np.isfinite(x):
        return "no result"
    if x == 0.0:
        return "0 (exact)"
    return f"<= 1e{int(np.ceil(np.log10(x)))}"
