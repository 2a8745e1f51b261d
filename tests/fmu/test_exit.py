"""Hosts that load the FMUs end cleanly: a user's plain script and non-Python hosts.

pythonfmu 0.7.0's binary releases an already destroyed global at process exit (a use
after free that glibc sometimes turns into an abort of a finished script); the FMUs
register the binary's own ``finalizePythonInterpreter`` as an exit handler so that it
cannot happen (:mod:`torus_fmu.fmu.pythonfmu_compat`, item 6). Checked as users meet it:
a plain fmpy + scipy script under valgrind and many times over, the FMU Compliance
Checker and a small C host (libpython preloaded). The default run repeats each host a
few times (in parallel) and runs valgrind on the C host; ``-m slow`` runs the full
counts (50 script runs, 20 per non-Python host and FMU) and valgrind on the script.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from external_tools import FMU_CHECK_MISSING, fmu_check

from torus_fmu.cosim.fmi_driver import Slave

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCRIPT = HERE / "exit_user_script.py"
HOST_C = HERE / "exit_host.c"
MODELS = ("RollingTorus", "SteeringController")


def _libpython() -> Path | None:
    lib = Path(sysconfig.get_config_var("LIBDIR") or "") / (
        sysconfig.get_config_var("INSTSONAME") or "")
    return lib if lib.is_file() and ".so" in lib.name else None


def _checker() -> Path | None:
    """The FMU Compliance Checker (``$TORUS_FMUCHECK`` or ``../shared/tools``)."""
    return fmu_check()


def _foreign_env() -> dict[str, str]:
    lib = _libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython to preload")
    return dict(os.environ, LD_PRELOAD=str(lib), PYTHONHOME=sys.base_prefix)


def _parallel(cmds: list[list[str]], env=None, cwd=None, timeout=180) -> list:
    """Run the commands two at a time; a hang fails (timeout), it cannot block."""
    def run(cmd):
        return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd,
                              timeout=timeout, check=False)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(run, cmds))


def _repeats(request, default: int, full: int) -> int:
    return full if "slow" in (request.config.getoption("-m") or "") else default


@pytest.fixture(scope="module")
def fmus(built_fmus):
    missing = [m for m in MODELS if m not in built_fmus]
    if missing:
        pytest.skip(f"not built: {missing}")
    return [str(built_fmus[m].fmu) for m in MODELS]


def invalid_accesses(log: str) -> list[str]:
    """The valgrind error blocks (invalid read, write or free) with a frame in an FMU
    binary (``.../binaries/linux64/*.so``)."""
    blocks = re.split(r"\n==\d+== \n", log)
    return [b for b in blocks if re.search(r"Invalid (read|write|free)", b)
            and "/binaries/linux64/" in b]


def _valgrind(cmd: list[str], env=None, timeout=600) -> tuple[int, str, str]:
    vg = shutil.which("valgrind")
    if vg is None:
        pytest.skip("valgrind is not installed: sudo apt-get install valgrind (.ci/run does)")
    out = subprocess.run([vg, "--undef-value-errors=no", "--error-exitcode=99", *cmd],
                         capture_output=True, text=True, env=env, timeout=timeout,
                         check=False)
    return out.returncode, out.stdout, out.stderr


# ---------------------------------------------------------------------- a user's script
@pytest.mark.slow  # about 60 s of CPU (CPython, numpy and scipy under valgrind); the
# default run has the same valgrind check on the C host below (both FMU binaries)
def test_a_plain_user_script_has_no_invalid_access_in_the_fmu_binaries(fmus, tmp_path):
    """valgrind on the script: no invalid read or write in either FMU binary at exit
    (before the fix: one invalid read in finalizePythonInterpreter per binary, every
    run); the script ends with its own status 0."""
    code, out, err = _valgrind([sys.executable, str(SCRIPT), *fmus, "3"])
    assert invalid_accesses(err) == [], invalid_accesses(err)[:2]
    assert len(out.splitlines()) == 3, out + err[-2000:]
    assert code in (0, 99), err[-2000:]  # 99: valgrind errors elsewhere (ld.so, CPython)


def test_a_plain_user_script_exits_0_every_time(fmus, request):
    n = _repeats(request, 10, 50)
    results = _parallel([[sys.executable, str(SCRIPT), *fmus]] * n)
    codes = [r.returncode for r in results]
    assert codes == [0] * n, [r.stderr[-500:] for r in results if r.returncode][:2]
    assert all(len(r.stdout.splitlines()) == 3 for r in results)


def test_the_exit_handler_is_registered_once_per_loaded_binary(fmus):
    """Several instances of each FMU in this process: one registration per binary."""
    slaves = [Slave(f, f"exit{i}") for f in fmus for i in range(3)]
    try:
        for f in fmus:
            d = Path([s for s in slaves if s.md.coSimulation.modelIdentifier in f][0]
                     .slave.unzipDirectory)
            module = (d / "resources" / "slavemodule.txt").read_text().split()[0]
            package = sys.modules[module].FmuSlaveBase.__module__.split(".")[0]
            compat = sys.modules[f"{package}.fmu.pythonfmu_compat"]
            # pythonfmu's binary, behind our loader (torus_fmu.fmu.loader)
            binary = d / "binaries" / "linux64" / compat.PYTHONFMU_BINARY
            st = binary.stat()
            assert (st.st_dev, st.st_ino) in compat._EXIT_FIXED
            model = next(s for s in slaves if s.slave.unzipDirectory == str(d)).md \
                .coSimulation.modelIdentifier
            assert compat.install_exit_fix(str(d / "resources"),
                                           model) is True  # again: a no-op
            mine = [k for k in compat._EXIT_FIXED if k == (st.st_dev, st.st_ino)]
            assert len(mine) == 1
    finally:
        for s in slaves:
            s.close()


# ---------------------------------------------------------------------- non-Python hosts
@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler: sudo apt-get install gcc libc6-dev (.ci/run does)")
    exe = tmp_path_factory.mktemp("host") / "exit_host"
    subprocess.run([cc, "-O1", "-o", str(exe), str(HOST_C), "-ldl"], check=True,
                   capture_output=True)
    return exe


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    """(binary, resources URI, GUID, instances) per FMU, for the C host."""
    args = []
    for f, n in zip(fmus, (3, 2)):
        args += _unzip(Path(f), tmp_path_factory.mktemp("unzipped"), n)
    return args


def test_the_fmus_in_a_c_host_exit_0_and_valgrind_finds_no_invalid_access(
        c_host, unzipped, request):
    env = _foreign_env()
    n = _repeats(request, 3, 20)
    results = _parallel([[str(c_host), "20", *unzipped]] * n, env=env)
    assert [r.returncode for r in results] == [0] * n, [r.stderr[-800:] for r in results]
    assert all("done, 0 failed calls" in r.stdout for r in results)
    code, out, err = _valgrind([str(c_host), "5", *unzipped], env=env)
    assert "done, 0 failed calls" in out, err[-2000:]
    assert invalid_accesses(err) == [], invalid_accesses(err)[:2]


def _unzip(fmu: Path, dest: Path, instances: int) -> list[str]:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
        guid = re.search(r'guid="([^"]+)"', z.read("modelDescription.xml").decode())[1]
    binary = next((dest / "binaries" / "linux64").glob("*.so"))
    return [str(binary), (dest / "resources").as_uri(), guid, str(instances)]


@pytest.mark.slow  # ~40 s under valgrind; the default run checks that the floor registers
# the fix (tests/apps/test_bench.py), the same code path the C-host test above checks
def test_the_benchmark_floor_in_a_c_host_has_no_invalid_access(c_host, tmp_path):
    """torus-fmu bench's empty slave is pythonfmu's binary too: built on CompatSlave, it
    carries the exit-time fix (before: the invalid read in finalizePythonInterpreter)."""
    from torus_fmu.apps.bench.suite import build_empty_slave

    args = _unzip(build_empty_slave(tmp_path / "fmu"), tmp_path / "unzipped", 2)
    code, out, err = _valgrind([str(c_host), "5", *args], env=_foreign_env())
    assert "done, 0 failed calls" in out, err[-2000:]
    assert invalid_accesses(err) == [], invalid_accesses(err)[:2]


@pytest.mark.parametrize("model", MODELS)
def test_the_fmus_in_the_compliance_checker_exit_0(fmus, model, tmp_path, request):
    checker = _checker()
    if checker is None:
        pytest.skip(FMU_CHECK_MISSING)
    env = _foreign_env()
    fmu = fmus[MODELS.index(model)]
    n = _repeats(request, 3, 20)
    cmds = []
    for i in range(n):
        d = tmp_path / f"run{i}"
        d.mkdir()
        cmds.append([str(checker), "-k", "cs", "-s", "1", "-h", "0.01", "-o",
                     str(d / "out.csv"), "-e", str(d / "log.txt"), "-t", str(d), fmu])
    results = _parallel(cmds, env=env)
    assert [r.returncode for r in results] == [0] * n, [r.stdout[-800:] for r in results]
    for i in range(n):
        log = (tmp_path / f"run{i}" / "log.txt").read_text()
        assert "0 Error(s)" in log
        rows = (tmp_path / f"run{i}" / "out.csv").read_text().splitlines()
        assert len(rows) >= 100  # it really simulated 1 s at 10 ms
