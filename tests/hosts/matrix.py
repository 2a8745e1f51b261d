"""The compatibility matrix: every FMU kind of the project in every FMI host of this
machine, each cell the result and its figure, rendered into ``docs/compatibility.md``.

Rows are the FMU kinds (the pythonfmu FMI 2.0 FMU, the native FMI 2.0 and 3.0 FMUs in
Co-Simulation and Model Exchange, the flagship SSP), columns the hosts; :func:`compute`
runs every cell once (``tests/hosts/test_matrix.py`` calls it, checks each cell and that
the page is current, and rewrites the page when ``TORUS_FMU_WRITE_MATRIX=1``). A cell's
figure is its largest angle error against the Python core (phi, theta, psi of the turn,
:data:`~tests.hosts.hosts.TURN`), the fall time of the terminal event, or for the SSP the
largest roll error after 5 s; a cell that cannot run here says why.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import casadi_host as CA
from . import hosts as H
from . import wine as W

ROWS = ("pythonfmu FMI 2.0 CS", "native FMI 2.0 CS", "native FMI 2.0 ME",
        "native FMI 3.0 CS", "native FMI 3.0 ME", "flagship SSP")
COLUMNS = ("fmpy", "fmusim", "FMU Compliance Checker", "libcosim C library", "libcosimpy",
           "fmpy.ssp", "project master", "C host under wine", "CasADi")
#: the rows' FMU: (session build kind, interface)
KINDS = {"pythonfmu FMI 2.0 CS": ("pythonfmu", "cs"), "native FMI 2.0 CS": ("fmi2", "cs"),
         "native FMI 2.0 ME": ("fmi2", "me"), "native FMI 3.0 CS": ("fmi3", "cs"),
         "native FMI 3.0 ME": ("fmi3", "me")}
PAGE = H.ROOT / "docs" / "compatibility.md"
BEGIN, END = "<!-- matrix: begin -->", "<!-- matrix: end -->"
SSP_STOP, SSP_STEP = 6.0, 0.005


@dataclass
class Cell:
    result: str          # "pass", "FAIL" or "n/a"
    figure: str          # the figure, or why the cell cannot run

    def text(self) -> str:
        return f"**{self.result}** {self.figure}" if self.result != "n/a" else \
            f"n/a: {self.figure}"


def na(why: str) -> Cell:
    return Cell("n/a", why)


def error_cell(run: H.Run, limit: float, start=H.TURN, stop=H.TURN_STOP, what="turn") -> Cell:
    """pass when the run ended normally and its angles are within ``limit`` of the core."""
    err = H.core_error(run, start, stop)
    ok = run.returncode == 0 and err <= limit
    return Cell("pass" if ok else "FAIL",
                f"{what}: {H.magnitude(err)} rad vs core" + ("" if ok else
                                                              f" (exit {run.returncode})"))


def _result(res, names=("phi", "theta", "psi"), unit: str = "torus") -> H.Run:
    return H.Run(0, {"time": np.asarray(res.time, dtype=float),
                     **{n: np.asarray(res[f"{unit}.{n}"], dtype=float) for n in names}})


class Context:
    """What the cells share: the session's FMUs, a work directory, built hosts."""

    def __init__(self, fmus: Callable[..., Path], work: Path, flagship: Path) -> None:
        self.fmus, self.work, self.flagship = fmus, work, flagship
        self._built: dict[str, object] = {}

    def once(self, key: str, make: Callable[[], object]) -> object:
        if key not in self._built:
            self._built[key] = make()
        return self._built[key]

    def single_ssp(self, kind: str) -> Path:
        """The wheel alone as an SSP (the turn's start values, 10 ms, TURN_STOP)."""
        from torus_fmu.cosim import Unit, write_ssp

        def make():
            return write_ssp(self.work / f"single_{kind}.ssp",
                             [Unit("torus", self.fmus(kind), {**H.TURN, "tau_drive": 0.0,
                                                               "tau_steer": 0.0})], [],
                             H.INTERVAL, stop_time=H.TURN_STOP, system_name="Turn",
                             outputs=[f"torus.{a}" for a in H.ANGLES])
        return self.once(f"ssp_{kind}", make)

    def ssp_host(self) -> Path | None:
        def make():
            import libcosimpy

            from torus_fmu.native.make import compiler

            if compiler() is None:
                return None
            libdir = Path(libcosimpy.__file__).parent / "libcosimc"
            exe = self.work / "ssp_host"
            subprocess.run([compiler(), "-O1", "-Wall", "-o", str(exe),
                            str(H.ROOT / "tests" / "cosim" / "ssp_host.c"), f"-L{libdir}",
                            "-l:libcosimc.so", f"-Wl,-rpath,{libdir}"], check=True)
            return exe
        return self.once("ssp_host", make)

    def run_ssp_host(self, ssp: Path, n_steps: int, variables: list[tuple[str, str]]
                     ) -> H.Run:
        """libcosim's C library under ``env -i``: (slave, variable) columns by name."""
        from fmpy import read_model_description

        from torus_fmu.cosim import read_ssp

        c = read_ssp(ssp, self.work / f"x_{ssp.stem}")
        fmus = {u.name: u.fmu for u in c.units}
        args = []
        for slave, name in variables:
            vrs = {v.name: v.valueReference for v in read_model_description(
                str(fmus[slave])).modelVariables}
            args += [slave, str(vrs[name])]
        res = subprocess.run(["env", "-i", str(self.ssp_host()), str(ssp), str(n_steps),
                              *args], capture_output=True, text=True, timeout=600)
        rows = np.array([[float(x) for x in ln.split(",")]
                         for ln in res.stdout.splitlines()[1:]]).reshape(-1, len(args) // 2 + 1)
        data = {"time": rows[:, 0], **{n: rows[:, i + 1] for i, (_, n) in enumerate(variables)}}
        return H.Run(res.returncode, data, res.stderr)

    def wine_hosts(self) -> tuple[Path, Path]:
        return self.once("wine", lambda: W.build(self.work / "cs_host"))

    def extracted(self, kind: str, name: str = "RollingTorus") -> Path:
        def make():
            target = self.work / f"x_{kind}_{name}"
            shutil.unpack_archive(str(self.fmus(kind, name)), target, "zip")
            return target
        return self.once(f"x_{kind}_{name}", make)


# ----------------------------------------------------------------------------- the cells
FMI3_NOT_IN_CHECKER = "the Compliance Checker covers FMI 1.0/2.0 only"
NOT_LIBCOSIM = "libcosim (libcosimpy 0.0.6) loads FMI 1.0/2.0 Co-Simulation only"
CS_ENGINE = "a Co-Simulation engine (the row is Model Exchange)"


def casadi_cell(ctx: Context, row: str) -> Cell:
    """CasADi's DaeBuilder on a Model Exchange row: f(x, u) and its Jacobian from the
    FMU's directional derivatives against the core (tests/hosts/casadi_host.py)."""
    if row == "flagship SSP":
        return na("not an SSP engine (the FMU rows)")
    kind, iface = KINDS[row]
    if iface == "cs":
        return na("CasADi imports Model Exchange FMUs (DaeBuilder)" + (
            ": this FMU is Co-Simulation only" if kind == "pythonfmu" else
            ": the same FMU's ME row"))
    if CA.why_no_casadi():
        return na(CA.why_no_casadi())
    c = CA.check_me(ctx.fmus(kind), ctx.work)
    ok = c.f_error <= 1e-12 and c.jac_core <= 1e-9 and c.jac_fd <= 1e-8 and c.inputs == [
        "tau_drive", "tau_steer"] and len(c.states) == 8
    return Cell("pass" if ok else "FAIL",
                f"f(x, u): {H.magnitude(c.f_error)} vs core; its Jacobian (directional "
                f"derivatives): {H.magnitude(c.jac_core)} vs the core's (6), "
                f"{H.magnitude(c.jac_fd)} vs central differences ({c.n} random points)")


def fmu_cell(ctx: Context, row: str, col: str) -> Cell:
    if col == "CasADi":
        return casadi_cell(ctx, row)
    kind, iface = KINDS[row]
    fmu = ctx.fmus(kind)
    if col == "fmpy":
        run = H.fmpy_run(fmu, iface, H.TURN, H.TURN_STOP)
        return error_cell(run, 1e-6)
    if col == "fmusim":
        run = H.fmusim(fmu, iface, H.TURN, H.TURN_STOP, ctx.work)
        cell = error_cell(run, 1e-6)
        if kind == "fmi3" and cell.result == "pass":
            fall = H.fmusim(fmu, iface, H.FALL, H.FALL_STOP, ctx.work,
                            extra=("--early-return-allowed",) if iface == "cs" else ())
            t = fall.data["time"][-1] if fall.returncode == 0 and fall.data else math.nan
            ok = abs(t - H.core_fall_time()) < 1e-6
            return Cell("pass" if ok else "FAIL", f"{cell.figure}; fall at {t:.6f} s "
                        + ("(early return)" if iface == "cs" else "(CVODE event)"))
        return cell
    if col == "FMU Compliance Checker":
        if kind == "fmi3":
            return na(FMI3_NOT_IN_CHECKER)
        run = H.fmu_check(fmu, iface, 1.0, ctx.work)
        clean = "0 Warning(s)" in run.log and "0 Error(s)" in run.log
        # it sets no start values (defaults: upright rolling); ME with its explicit Euler
        cell = error_cell(run, 1e-2 if iface == "me" else 1e-6, start={}, stop=1.0,
                          what="defaults, 0 warnings, 0 errors" if clean else "defaults")
        if not clean:
            cell.result = "FAIL"
        if iface == "me":
            cell.figure += " (its explicit Euler, h = 1 ms)"
        return cell
    if iface == "me":
        return na(CS_ENGINE) if col != "C host under wine" else na(
            "the test host drives Co-Simulation")
    if kind == "fmi3" and col in ("libcosim C library", "libcosimpy"):
        return na(NOT_LIBCOSIM)
    if col == "libcosim C library":
        if ctx.ssp_host() is None:
            return na("no C compiler")
        n = round(H.TURN_STOP / H.INTERVAL)
        run = ctx.run_ssp_host(ctx.single_ssp(kind), n, [("torus", a) for a in H.ANGLES])
        return error_cell(run, 1e-6, what="turn (SSP of the wheel, env -i)")
    if col == "libcosimpy":
        from torus_fmu.cosim import run_ssp_libcosim

        res = run_ssp_libcosim(ctx.single_ssp(kind), record=[f"torus.{a}" for a in H.ANGLES])
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if kind == "fmi3" and col == "fmpy.ssp":
        return na("fmpy.ssp instantiates FMI 1.0/2.0 only")
    if col == "fmpy.ssp":
        from torus_fmu.cosim import run_ssp_fmpy

        res = run_ssp_fmpy(ctx.single_ssp(kind))
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if col == "project master":
        if kind == "fmi3":
            return na("the master runs FMI 2.0")
        from torus_fmu.cosim import run_ssp_master

        res = run_ssp_master(ctx.single_ssp(kind), record=[f"torus.{a}" for a in H.ANGLES])
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if col == "C host under wine":
        if W.why_no_wine():
            return na(W.why_no_wine())
        if kind == "pythonfmu":
            return na("its win64 binary is pythonfmu's and needs a Windows CPython, which "
                      "wine here does not have")
        version = 2 if kind == "fmi2" else 3
        linux, windows = ctx.wine_hosts()
        torus = ctx.extracted(kind)
        with W.server():
            code, rows, err = W.run(windows, version, H.TURN_STOP, H.INTERVAL, torus, None,
                                    H.TURN)
            _, lin, _ = W.run(linux, version, H.TURN_STOP, H.INTERVAL, torus, None, H.TURN)
        run = H.Run(code, {c: rows[:, i] for i, c in enumerate(W.COLUMNS)}, err)
        cell = error_cell(run, 1e-6, what="turn (Windows binary)")
        rel = W.relative_difference(lin, rows)
        if rel > 1e-12:
            cell.result = "FAIL"
        cell.figure += f"; vs Linux binary {H.magnitude(rel)} relative"
        return cell
    raise KeyError(col)


def ssp_cell(ctx: Context, col: str) -> Cell:
    from scenarios.stabilized_turn import PHI

    if col == "CasADi":
        return casadi_cell(ctx, "flagship SSP")

    def held(t, phi) -> Cell:
        sel = np.asarray(t) >= 5.0 - 1e-9
        err = float(np.degrees(np.max(np.abs(np.asarray(phi)[sel] - PHI)))) if sel.any() \
            else math.inf
        ok = err < 0.2 and np.asarray(t)[-1] >= SSP_STOP - 1e-6
        return Cell("pass" if ok else "FAIL", f"holds the turn: {err:.3f} deg after 5 s")

    if col in ("fmpy", "fmusim", "FMU Compliance Checker"):
        return na("not an SSP engine (the FMU rows)")
    if col == "libcosim C library":
        if ctx.ssp_host() is None:
            return na("no C compiler")
        run = ctx.run_ssp_host(ctx.flagship, round(SSP_STOP / SSP_STEP), [("torus", "phi")])
        cell = held(run.data["time"], run.data["phi"])
        if run.returncode:
            cell.result = "FAIL"
        cell.figure += " (env -i)"
        return cell
    if col == "libcosimpy":
        from torus_fmu.cosim import run_ssp_libcosim

        res = run_ssp_libcosim(ctx.flagship, record=["torus.phi"])
        return held(res.time, res["torus.phi"])
    if col == "fmpy.ssp":
        from torus_fmu.cosim import run_ssp_fmpy

        res = run_ssp_fmpy(ctx.flagship)
        return held(res.time, res["torus.phi"])
    if col == "project master":
        from torus_fmu.cosim import run_ssp_master

        full = run_ssp_master(ctx.flagship, record=["torus.phi"])
        named = run_ssp_master(ctx.flagship, record=["torus.phi"],
                               parameter_set="StabilizedTurn")
        cell = held(full.time, full["torus.phi"])
        if not np.array_equal(full["torus.phi"], named["torus.phi"]):
            cell.result = "FAIL"
        cell.figure += "; the same with the component sets of StabilizedTurn alone"
        return cell
    if col == "C host under wine":
        return na("the host runs FMUs, not SSP files: the closed loop of the native "
                  "Windows binaries holds the turn in tests/hosts/test_wine.py")
    raise KeyError(col)


def compute(ctx: Context) -> dict[tuple[str, str], Cell]:
    cells = {}
    for row in ROWS:
        for col in COLUMNS:
            cells[row, col] = ssp_cell(ctx, col) if row == "flagship SSP" \
                else fmu_cell(ctx, row, col)
    return cells


def render(cells: dict[tuple[str, str], Cell]) -> str:
    """The matrix as a Markdown table: one row per FMU kind, one column per host."""
    lines = ["| FMU \\ host | " + " | ".join(COLUMNS) + " |",
             "|---" * (len(COLUMNS) + 1) + "|"]
    for row in ROWS:
        lines.append(f"| {row} | " + " | ".join(cells[row, c].text() for c in COLUMNS)
                     + " |")
    return "\n".join(lines)


def page_table(text: str) -> str:
    """The table between the markers of docs/compatibility.md."""
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[a:b].strip()


def write_page(cells: dict[tuple[str, str], Cell], page: Path = PAGE) -> None:
    text = page.read_text()
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    page.write_text(text[:a] + "\n" + render(cells) + "\n" + text[b:])
