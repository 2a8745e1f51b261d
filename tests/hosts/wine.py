"""The C host of the tests (cs_host.c) built for Linux and, with mingw-w64, for Windows,
and run under wine: the native FMUs' Windows binaries against their Linux ones.

Wine keeps its configuration in a prefix; creating one costs about 25 s here, so the
tests share one per user (``$TORUS_FMU_WINEPREFIX``, else
``~/.cache/torus_fmu/wine-prefix``) with wine's debug output off and its Mono/Gecko
installers disabled.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from torus_fmu.native.make import compiler, fmi_headers, mingw_compiler

SOURCE = Path(__file__).resolve().with_name("cs_host.c")
#: the flagship turn (18 deg, 135 deg/s, +1 deg kick) for the closed loop
COLUMNS = ("time", "phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "tau_steer",
           "tau_drive")


def wine() -> str | None:
    """Debian's wine64 loader (``wine64``/``wine`` on the PATH, else /usr/lib/wine)."""
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    return "/usr/lib/wine/wine64" if os.access("/usr/lib/wine/wine64", os.X_OK) else None


def why_no_wine() -> str | None:
    if mingw_compiler() is None:
        return ("x86_64-w64-mingw32-gcc not found: no Windows binaries or host (apt-get "
                "install gcc-mingw-w64-x86-64-win32; .ci/run does)")
    if wine() is None:
        return "wine not found (apt-get install --no-install-recommends wine64; .ci/run does)"
    if compiler() is None:
        return "no C compiler for the Linux host"
    return None


def wine_env() -> dict[str, str]:
    prefix = os.environ.get("TORUS_FMU_WINEPREFIX") or str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        / "torus_fmu" / "wine-prefix")
    Path(prefix).parent.mkdir(parents=True, exist_ok=True)
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(Path.home()),
            "WINEPREFIX": prefix, "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}


@contextlib.contextmanager
def server():
    """A persistent wineserver for the prefix while the block runs (each wine run would
    otherwise start one and wait for it to linger and exit), stopped at the end."""
    exe = shutil.which("wineserver") or "/usr/lib/wine/wineserver"
    env = wine_env()
    subprocess.run([exe, "-p"], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=120)
    try:
        yield
    finally:
        subprocess.run([exe, "-k"], env=env, stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=60)


def build(out_dir: Path) -> tuple[Path, Path]:
    """(Linux host, Windows host .exe) compiled from cs_host.c."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for v in (2, 3):
        for name, data in fmi_headers(v).items():
            (out_dir / name).write_bytes(data)
    linux, windows = out_dir / "cs_host", out_dir / "cs_host.exe"
    flags = ["-O2", "-std=c99", "-Wall", "-Werror", "-I", str(out_dir), str(SOURCE)]
    for cmd in ([compiler(), *flags, "-ldl", "-lm", "-o", str(linux)],
                [mingw_compiler(), *flags, "-static-libgcc", "-o", str(windows)]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stderr}"
    return linux, windows


def run(exe: Path, version: int, stop: float, step: float, torus: Path,
        controller: Path | None, start: dict[str, float]) -> tuple[int, np.ndarray, str]:
    """(exit status, rows of COLUMNS, stderr): the Linux host directly, the .exe under
    wine with the directories as Z: paths."""
    windows = exe.suffix == ".exe"

    def where(p: Path | None) -> str:
        return "-" if p is None else (f"Z:{p}" if windows else str(p))
    args = [str(exe), str(version), repr(stop), repr(step), where(torus), where(controller),
            *(f"{k}={v!r}" for k, v in start.items())]
    if windows:
        cmd, env = [wine(), *args], wine_env()
    else:
        cmd, env = ["env", "-i", *args], None
    # output to files, not pipes: wine's own processes (services.exe, winedevice.exe)
    # inherit the first run's descriptors and live as long as the wineserver
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        code = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                              timeout=600, env=env).returncode
        out.seek(0)
        err.seek(0)
        rows = np.array([[float(x) for x in ln.split()] for ln in out.read().splitlines()])
        return code, rows.reshape(-1, len(COLUMNS)), err.read()


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| of a column over that column's largest |a| (its scale), over all
    columns; inf when the runs differ in length."""
    if a.shape != b.shape or not len(a):
        return float("inf")
    scale = np.max(np.abs(a), axis=0)
    return float(np.max(np.max(np.abs(a - b), axis=0) / np.where(scale > 0, scale, 1.0)))
