"""libFuzzer targets over the native FMUs (sources in this folder; see docs/robustness.md).

:func:`build_target` compiles one target with clang ``-fsanitize=fuzzer,address,undefined``
against the FMU's own C sources (staged as :func:`torus_fmu.native.make.build_native_fmu`
stages them, with the generated ``config.h``); :func:`run_target` runs it for a bounded
time on a seed corpus and returns libFuzzer's statistics. The :data:`CHECKS` are the same
harness built as a deterministic program (``-DFUZZ_FORGE``, ASan and UBSan without
libFuzzer): every counter and flag field of a state forged at its type's extremes with a
valid checksum (:func:`run_check`); :func:`state_layout` says where those fields sit in a
serialized state, for the tests that forge them through fmpy as a host would.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .. import generate as gen
from .. import make as nb

__all__ = ["CHECKS", "FUZZ_DIR", "TARGETS", "FuzzRun", "StateLayout", "build_target",
           "build_targets", "clang", "run_check", "run_target", "state_layout"]

FUZZ_DIR = Path(__file__).resolve().parent

#: target -> (harness, model, FMI version, extra defines)
TARGETS: dict[str, tuple[str, str, int, tuple[str, ...]]] = {
    "fmi2_RollingTorus": ("fuzz_fmi.c", "RollingTorus", 2, ()),
    "fmi3_RollingTorus": ("fuzz_fmi.c", "RollingTorus", 3, ()),
    "fmi2_SteeringController": ("fuzz_fmi.c", "SteeringController", 2, ()),
    "fmi3_SteeringController": ("fuzz_fmi.c", "SteeringController", 3, ()),
    "state_RollingTorus": ("fuzz_fmi.c", "RollingTorus", 2, ("-DFUZZ_STATE",)),
    "state_SteeringController": ("fuzz_fmi.c", "SteeringController", 3, ("-DFUZZ_STATE",)),
    "schedule": ("fuzz_schedule.c", "SteeringController", 2, ()),
}

#: name -> (harness, model, FMI version, extra defines): deterministic programs
CHECKS: dict[str, tuple[str, str, int, tuple[str, ...]]] = {
    f"forge_fmi{v}_{m}": ("fuzz_fmi.c", m, v, ("-DFUZZ_FORGE", f"-DFUZZ_MODEL_{m}"))
    for m in ("RollingTorus", "SteeringController") for v in (2, 3)
}

SANITIZE = ("-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=undefined")
CHECK_SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=undefined")


def clang() -> str | None:
    """Debian's clang (libFuzzer and the sanitizers), when installed."""
    return shutil.which(os.environ.get("FUZZ_CC", "clang"))


def _stage(model_name: str, version: int, stage: Path) -> list[Path]:
    """Write the FMU's C sources (with its generated ``config.h``) and its resources into
    ``stage``, as the native build stages them; return the C files."""
    model = nb.models()[model_name]
    shutil.rmtree(stage, ignore_errors=True)
    (stage / "resources").mkdir(parents=True)
    nvars = gen.native_variables(model)
    srcs = nb.sources(model, version)
    token = gen.instantiation_token(model, nvars, b"fuzz")
    srcs["config.h"] = gen.config_h(model, nvars, token).encode()
    for fname, data in {**srcs, **nb.fmi_headers(version)}.items():
        (stage / fname).write_bytes(data)
    for fname, data in nb.resources(model).items():
        (stage / "resources" / fname).write_bytes(data)
    return sorted(stage.glob("*.c"))


def _compile(cmd: list[str], name: str) -> None:
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"building {name} failed:\n{' '.join(cmd)}\n{res.stderr}")


def build_target(name: str, dest: str | Path) -> Path:
    """Compile the target ``name`` of :data:`TARGETS` (or the program of :data:`CHECKS`)
    into ``dest/name/fuzz`` (its staged sources and, for the controller, its resources
    folder beside it)."""
    cc = clang()
    if cc is None:
        raise RuntimeError("clang not found (apt-get install clang): the fuzz targets need "
                           "libFuzzer")
    harness, model_name, version, defines = TARGETS[name] if name in TARGETS else CHECKS[name]
    sanitize = SANITIZE if name in TARGETS else CHECK_SANITIZE
    stage = Path(dest) / name
    c_files = _stage(model_name, version, stage)
    if harness == "fuzz_schedule.c":
        c_files = [stage / "schedule.c"]
    elif nb.resources(nb.models()[model_name]):
        res = str((stage / "resources").resolve())
        defines = (*defines, f'-DFUZZ_RESOURCES="{res}"')
    out = stage / "fuzz"
    _compile([cc, "-g", "-O1", "-std=c99", *sanitize, f"-DFMI_VERSION={version}", *defines,
              "-I", str(stage), str(FUZZ_DIR / harness), *map(str, c_files), "-lm", "-o",
              str(out)], f"fuzz target {name}")
    return out


@dataclass
class StateLayout:
    """Where the fields of a native FMU's serialized state are (this machine's C layout)."""
    serialized: int                   # bytes of a serialized state
    state: int                        # bytes of its FmuState, which ends it
    fields: dict[str, tuple[int, int, str]]  # name -> (offset in the FmuState, size, type)

    def offset(self, name: str) -> int:
        """The byte offset of the field ``name`` in the serialized state."""
        return self.serialized - self.state + self.fields[name][0]


def state_layout(model_name: str, version: int, dest: str | Path) -> StateLayout:
    """The layout of ``model_name``'s FMU state (FMI ``version``), printed by the harness's
    ``FUZZ_LAYOUT`` program built with this machine's C compiler (the one the native FMUs
    are built with): the fields ``forge_main`` forges, for tests that forge them through a
    host's serialize and deserialize calls."""
    cc = nb.compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC or install gcc)")
    stage = Path(dest) / f"layout_fmi{version}_{model_name}"
    c_files = _stage(model_name, version, stage)
    out = stage / "layout"
    _compile([cc, "-std=c99", f"-DFMI_VERSION={version}", "-DFUZZ_LAYOUT",
              f"-DFUZZ_MODEL_{model_name}", "-I", str(stage), str(FUZZ_DIR / "fuzz_fmi.c"),
              *map(str, c_files), "-lm", "-o", str(out)], f"the state layout of {model_name}")
    lines = subprocess.run([str(out)], capture_output=True, text=True,
                           check=True).stdout.splitlines()
    fields = {}
    for line in lines[:-2]:
        name, offset, size, kind = line.split()
        fields[name] = (int(offset), int(size), kind)
    return StateLayout(int(lines[-1].split()[-1]), int(lines[-2].split()[-1]), fields)


def build_targets(names, dest: str | Path, jobs: int = 2) -> dict[str, Path]:
    """:func:`build_target` for each of ``names``, ``jobs`` compilers at a time."""
    from concurrent.futures import ThreadPoolExecutor

    names = list(names)
    with ThreadPoolExecutor(jobs) as pool:
        return dict(zip(names, pool.map(lambda n: build_target(n, dest), names)))


@dataclass
class FuzzRun:
    returncode: int
    executions: int
    coverage: int        # libFuzzer's "cov": edges of the instrumented code reached
    features: int        # libFuzzer's "ft"
    seconds: float
    output: str          # the end of libFuzzer's log (the finding, when there is one)


def run_target(binary: str | Path, corpus: str | Path, seconds: int, work: str | Path,
               jobs: int = 1) -> FuzzRun:
    """Run ``binary`` for ``seconds`` on the seed ``corpus`` (read only; new inputs go to
    ``work/corpus``, a finding to ``work/``). An input must finish within 30 s of wall
    time (``-timeout``: a hang; a program of up to 64 calls, each bounded -- the harness
    aborts on a DoStep over 2 s of CPU -- on a loaded machine) and allocate at most
    256 MB at once (``-malloc_limit_mb``)."""
    work = Path(work)
    (work / "corpus").mkdir(parents=True, exist_ok=True)
    cmd = [str(binary), str(work / "corpus"), str(corpus), f"-max_total_time={seconds}",
           "-timeout=30", "-rss_limit_mb=2048", "-malloc_limit_mb=256",
           "-print_final_stats=1", f"-artifact_prefix={work}/", "-max_len=4096"]
    if jobs > 1:
        cmd += [f"-fork={jobs}"]
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env,
                         timeout=seconds + 120)
    log = res.stderr
    execs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
    cov = re.findall(r"cov: (\d+) ft: (\d+)", log)
    secs = re.findall(r"Done \d+ runs in (\d+) second", log)
    return FuzzRun(res.returncode, int(execs[-1]) if execs else 0,
                   int(cov[-1][0]) if cov else 0, int(cov[-1][1]) if cov else 0,
                   float(secs[-1]) if secs else float(seconds), log[-4000:])


def run_check(binary: str | Path, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run a program of :data:`CHECKS` (exit 0: every forged case refused with a message,
    or accepted and stepped without a sanitizer report, its rollback intact; one line per
    case on stdout)."""
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    return subprocess.run([str(binary)], capture_output=True, text=True, env=env,
                          timeout=timeout)
