"""Reliability: long runs, many lifecycles, independent instances, isolation.

The long parts (10^6 steps, 200 lifecycles) are marked ``slow`` (``pytest -m slow``) and
also run by ``python bench/stress.py``; a reduced version of each runs by default. The
measuring code is :mod:`torus_fmu.apps.bench.stress` (one implementation for the script and
the tests).

Memory bounds (measured numbers in the issue report): a long run must not grow the
Python heap (tracemalloc, after a warm-up) by more than 1 MB per 10^6 steps; a lifecycle
may keep at most 4 kB of Python heap -- pythonfmu 0.7.0's C wrapper keeps about 1.5 kB
per instantiation that the FMU cannot release (see torus_fmu/fmu/base.py; before the
work-around in base.py it was about 60 kB of heap and 40 kB of RSS per instantiation).
"""

from __future__ import annotations

import ast
import json
import math
import os
import re
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from torus_fmu.apps.bench import stress
from torus_fmu.cosim.fmi_driver import DISCARD, ERROR, OK, Slave, extracted

ROOT = Path(__file__).resolve().parents[2]
MODELS = ["RollingTorus", "SteeringController"]


@pytest.fixture(scope="module")
def fmus(built_fmus):
    return {name: r.fmu for name, r in built_fmus.items()}


def _need(fmus, model):
    if model not in fmus:
        pytest.skip(f"{model} is not built")


# ---------------------------------------------------------------------- long runs
def _check_long_run(r, steps):
    bound = 2**20 * steps / 1e6  # 1 MB per 10^6 steps
    assert r["py_growth"] is not None and r["py_growth"] <= bound, r
    assert r["rss_growth"] <= max(bound, 2**20), r
    assert abs(r["final"]["phi"]) < 0.05  # still rolling upright (stable)
    assert abs(r["final"]["energy_rel_change"]) <= 1e-5  # no input: energy conserved


def test_long_run_reduced_no_memory_growth(fmus):
    """2 x 10^4 steps in one instance (the second half under tracemalloc)."""
    r = stress.long_run(fmus["RollingTorus"], 10_000, trace_steps=10_000, warmup=2000)
    _check_long_run(r, 20_000)


@pytest.mark.slow
def test_a_million_steps_without_memory_growth_or_slowing_down(fmus):
    r = stress.long_run(fmus["RollingTorus"], 1_000_000, trace_steps=100_000)
    _check_long_run(r, 1_000_000)
    assert r["rss_growth"] <= 2**20 and r["rss_max_growth"] <= 2**20, r
    assert r["drift"] <= 1.25, r["us_per_step_deciles"]  # last 10 % vs first 10 %


# ---------------------------------------------------------------------- lifecycles
def _check_lifecycles(c):
    assert c["fatal"] == 0
    assert c["unexpected"] == []
    kinds = {k.split("/")[1] for k in c["counts"]}
    assert kinds == set(("normal", "fall", "nan_input", "bad_step", "invalid_parameter",
                         "state_reset"))
    assert c["py_growth"] <= 4 * 1024 * c["cycles"], c


def test_lifecycles_reduced_including_failed_steps(fmus):
    c = stress.lifecycles(fmus, 24)
    if c["py_growth"] > 4 * 1024 * c["cycles"]:
        # tracemalloc counts every thread of the process: in the full suite a thread an
        # earlier test left (once 3.9 MB during the 24 cycles, never alone nor in 200
        # cycles) can allocate meanwhile. A leak of the FMUs grows in a second run too.
        c = stress.lifecycles(fmus, 24)
    _check_lifecycles(c)
    assert sum(c["counts"].values()) == 2 * 24


@pytest.mark.slow
def test_200_lifecycles_in_one_process_including_failures(fmus):
    c = stress.lifecycles(fmus, 200)
    _check_lifecycles(c)
    assert c["rss_growth"] <= 8 * 1024 * 200, c  # measured ~5.6 kB per cycle


def test_reinstantiation_keeps_sys_path_and_the_slave_module_namespace(fmus):
    """pythonfmu 0.7.0's wrapper inserts the resources folder into sys.path and
    Py_DECREFs the slave module's namespace once per instantiation (see base.py): the
    FMU must keep sys.path from growing and the namespace alive (a freed namespace
    crashes the host)."""
    for model in MODELS:
        _need(fmus, model)
        d, _ = extracted(fmus[model])
        Slave(fmus[model], "first").close()
        module = (Path(d) / "resources" / "slavemodule.txt").read_text().split()[0]
        mod = sys.modules[module]
        res = next(p for p in sys.path if Path(p).resolve() == (Path(d) / "resources").resolve())
        refs0 = sys.getrefcount(mod.__dict__)
        n0 = sys.path.count(res)
        for _ in range(30):
            s = Slave(fmus[model], "again")
            s.initialize()
            s.close()
        assert sys.path.count(res) == n0 == 1
        assert sys.getrefcount(mod.__dict__) >= refs0


# ---------------------------------------------------------------------- independence
def _torus_run(inst, k0, n, scale):
    rows = []
    for k in range(k0, k0 + n):
        inst.set(tau_drive=scale * math.sin(0.3 * k), tau_steer=0.2 * scale)
        assert inst.call("doStep", k * 0.01, 0.01)[0] == OK
        rows.append(inst.get("phi", "theta", "psi", "x", "y", "speed", "F_normal"))
    return rows


def _ctrl_run(inst, k0, n, scale):
    rows = []
    for k in range(k0, k0 + n):
        inst.set(phi=0.02 * scale * math.sin(0.5 * k), speed=3.0 - 0.01 * k, phi_ref=0.1 * scale)
        rows.append(inst.get("tau_steer", "tau_drive", "phi_ref_filtered"))
        assert inst.call("doStep", k * 0.01, 0.01)[0] == OK
    return rows


RUNS = {"RollingTorus": (_torus_run, {"phi_start": 0.05}, {"phi_start": -0.03, "m": 10.0}),
        "SteeringController": (_ctrl_run, {}, {"roll_ref_omega": 3.0})}


@pytest.mark.parametrize("model", MODELS)
def test_two_instances_of_one_fmu_stay_independent(fmus, model):
    _need(fmus, model)
    run, start_a, start_b = RUNS[model]
    fmu = fmus[model]
    with Slave(fmu, "alone_a") as a:
        a.initialize(**start_a)
        ref_a = run(a, 0, 60, 1.0)
    with Slave(fmu, "alone_b") as b:
        b.initialize(**start_b)
        ref_b = run(b, 0, 60, -2.0)
    assert ref_a != ref_b
    a, b = Slave(fmu, "a"), Slave(fmu, "b")
    try:
        a.initialize(**start_a)
        b.initialize(**start_b)
        rows_a, rows_b = [], []
        for k in range(0, 40, 4):  # interleaved, with state round trips on b
            rows_a += run(a, k, 4, 1.0)
            state = b.slave.getFMUstate()
            run(b, k, 4, 5.0)  # a discarded trial of b
            b.slave.setFMUstate(state)
            b.slave.freeFMUstate(state)
            rows_b += run(b, k, 4, -2.0)
        # an error in b (refused NaN input, refused step) is b's only
        n_a = len(a.messages)
        name = "tau_drive" if model == "RollingTorus" else "phi"
        b.set(**{name: math.nan})
        assert b.call("doStep", 0.4, 0.01)[0] == DISCARD
        assert b.errors() and not [m for s, _, m in a.messages[n_a:] if s >= ERROR]
        # b ends (terminate, free) in the middle of a's run; a goes on undisturbed
        b.close()
        rows_a += run(a, 40, 20, 1.0)
        rows_b += ref_b[40:]  # (b is gone; compare the part it ran)
    finally:
        a.close()
        b.close()
    assert rows_a == ref_a
    assert rows_b[:40] == ref_b[:40]


# ---------------------------------------------------------------------- isolation
FAKE = {
    "__init__.py": "FAKE = True\n",
    "fmu/__init__.py": "",
    "core/__init__.py": "",
    "analysis/__init__.py": "raise ImportError('the fake torus_fmu.analysis was imported')\n",
    "cosim/__init__.py": "raise ImportError('the fake torus_fmu.cosim was imported')\n",
    **{f"core/{m}.py": f"raise ImportError('the fake torus_fmu.core.{m} was imported')\n"
       for m in ("defaults", "dynamics", "integrator", "profiles", "control_law",
                 "control_design", "steady")},
    "fmu/base.py": "raise ImportError('the fake torus_fmu.fmu.base was imported')\n",
    "fmu/rolling_torus.py": "raise ImportError('fake')\n",
    "fmu/steering_controller.py": "raise ImportError('fake')\n",
}

HOST = """
import json, sys
sys.path.insert(0, {fake!r})
import torus_fmu
assert getattr(torus_fmu, "FAKE", False), torus_fmu.__file__
import fmpy
out = {{}}
for name, (unzipdir, start, outputs) in {runs!r}.items():
    res = fmpy.simulate_fmu(unzipdir, stop_time=0.5, output_interval=0.01,
                            start_values=start, output=outputs)
    out[name] = [[float(res[n][i]) for n in outputs] for i in range(len(res))]
out["core"] = sorted(m for m in sys.modules if m.startswith("_tfcore_"))
out["host"] = torus_fmu.__file__
print(json.dumps(out))
sys.exit(0)
"""

RUN_SPEC = {
    "RollingTorus": ({"phi_start": 0.05, "tau_drive": 0.5, "tau_steer": 0.2},
                     ["phi", "theta", "psi", "x", "y", "speed", "energy"]),
    "SteeringController": ({"phi": 0.02, "phi_ref": 0.1},
                           ["tau_steer", "tau_drive", "phi_ref_filtered"]),
}


def _tree(root: Path) -> dict[str, tuple]:
    """Every file and folder below ``root``: relative path -> (size, mtime_ns)."""
    out = {}
    if not root.exists():
        return out
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size if n in filenames else -1,
                                             st.st_mtime_ns)
    return out


_WRITE = re.compile(r'^\d+\s+(openat|open|creat|mkdir|mkdirat|rename|renameat2?|unlink|'
                    r'unlinkat|rmdir|symlink|symlinkat|link|linkat|truncate|chmod|fchmodat|'
                    r'utimensat)\((.*)\)\s+=\s+(-?\d+)')


def _written_paths(trace: str, cwd: Path) -> list[str]:
    """Paths that the traced process created, wrote, renamed or removed, or tried to (a
    failed attempt counts: on another machine the folder may exist)."""
    out = []
    for line in trace.splitlines():
        m = _WRITE.match(line)
        if not m:
            continue
        call, args = m.group(1), m.group(2)
        if call in ("openat", "open") and not re.search(r"O_WRONLY|O_RDWR|O_CREAT|O_TRUNC",
                                                        args):
            continue
        for path in re.findall(r'"((?:[^"\\]|\\.)*)"', args):
            p = Path(path)
            out.append(str(p if p.is_absolute() else cwd / p))
    return out


@pytest.fixture(scope="module")
def reference_runs(fmus):
    import fmpy

    out = {}
    for name, (start, outputs) in RUN_SPEC.items():
        if name in fmus:
            res = fmpy.simulate_fmu(str(fmus[name]), stop_time=0.5, output_interval=0.01,
                                    start_values=start, output=outputs)
            out[name] = [[float(res[n][i]) for n in outputs] for i in range(len(res))]
    return out


@pytest.mark.parametrize("cwd_kind", ["read-only", "elsewhere"])
def test_both_fmus_in_a_foreign_host_write_nothing_outside_their_folder(
        fmus, built_fmus, reference_runs, tmp_path, cwd_kind):
    """A host that imported a different torus_fmu, with a read-only (or other) working
    directory, its own HOME and TMPDIR: same numbers as here, the FMUs' own vendored core,
    and no file created or changed anywhere but in the folder the FMU was unzipped to.
    Root ignores the read-only bit, hence the listings (and strace, when available)."""
    fake = tmp_path / "fake"
    for rel, text in FAKE.items():
        (fake / "torus_fmu" / rel).parent.mkdir(parents=True, exist_ok=True)
        (fake / "torus_fmu" / rel).write_text(text)
    unzip, runs = {}, {}
    for name, (start, outputs) in RUN_SPEC.items():
        if name in fmus:
            unzip[name] = tmp_path / f"unzip_{name}"
            with zipfile.ZipFile(fmus[name]) as z:
                z.extractall(unzip[name])
            runs[name] = (str(unzip[name]), start, outputs)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    if cwd_kind == "elsewhere":  # a working directory full of decoys
        (cwd / "torus_fmu").mkdir()
        (cwd / "torus_fmu" / "__init__.py").write_text("raise ImportError('cwd decoy')\n")
        (cwd / "slavemodule.txt").write_text("decoy\n")
    home, tmpdir = tmp_path / "home", tmp_path / "tmpdir"
    home.mkdir()
    tmpdir.mkdir()
    watched = {"cwd": cwd, "home": home, "tmpdir": tmpdir}
    before = {k: _tree(v) for k, v in watched.items()}
    unzip_before = {k: _tree(v) for k, v in unzip.items()}
    if cwd_kind == "read-only":
        cwd.chmod(stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP)
    env = dict(os.environ, HOME=str(home), TMPDIR=str(tmpdir), TMP=str(tmpdir),
               TEMP=str(tmpdir))
    env.pop("PYTHONPATH", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an ordinary host writes byte code
    cmd = [sys.executable, "-c", HOST.format(fake=str(fake), runs=runs)]
    trace_file = tmp_path / "strace.txt"
    strace = shutil.which("strace")
    if strace:
        cmd = [strace, "-f", "-qq", "-o", str(trace_file), "-e",
               "trace=open,openat,creat,mkdir,mkdirat,rename,renameat,renameat2,unlink,"
               "unlinkat,rmdir,symlink,symlinkat,link,linkat,truncate,chmod,fchmodat,"
               "utimensat"] + cmd
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env,
                             check=False, timeout=120)
    finally:
        cwd.chmod(0o755)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["host"].startswith(str(fake))
    packages = {r.package for r in built_fmus.values()}
    assert {m.split(".")[0] for m in got["core"]} == packages
    for name in runs:
        assert got[name] == reference_runs[name], name  # bit for bit
    after = {k: _tree(v) for k, v in watched.items()}
    assert after == before  # cwd, HOME, TMPDIR: untouched
    for name, d in unzip.items():  # inside its own folder: only Python's byte code
        new = set(_tree(d)) - set(unzip_before[name])
        assert all("__pycache__" in p for p in new), new
    if strace and trace_file.exists():
        # the FMU's folder; the host's own imports (byte code of its fake package)
        allowed = [str(d) for d in unzip.values()] + ["/dev/", str(fake)]
        written = _written_paths(trace_file.read_text(), cwd)
        assert any("__pycache__" in p for p in written)  # the trace does see writes
        outside = [p for p in written if not any(p.startswith(a) for a in allowed)]
        assert outside == [], outside[:20]


def _vendored_sources(fmu: Path) -> dict[str, str]:
    with zipfile.ZipFile(fmu) as z:
        return {n: z.read(n).decode("utf-8") for n in z.namelist() if n.endswith(".py")}


DANGEROUS = {"eval", "exec", "compile", "__import__", "execfile", "input", "breakpoint"}
#: the one module allowed ctypes and os: the exit-time fix dlopens the FMU binary that is
#: already loaded (RTLD_NOLOAD) and reads /proc/self/maps (torus_fmu.fmu.pythonfmu_compat)
EXIT_FIX_MODULE = "/fmu/pythonfmu_compat.py"
EXIT_FIX_IMPORTS = {"ctypes", "os"}


@pytest.mark.parametrize("model", MODELS)
def test_the_fmu_never_evaluates_strings(fmus, model):
    """No eval/exec/compile/__import__ anywhere in the FMU's Python code (the vendored core,
    the slave module and the bundled pythonfmu package), and no importlib/pickle/
    subprocess/json-free ``loads`` in the project's own part, nor ctypes/os outside the
    exit-time fix (EXIT_FIX_MODULE); no String variables (so
    no string from a parameter can reach code at all), fmi2SetString is refused and a
    payload string set through it has no effect."""
    _need(fmus, model)
    sources = _vendored_sources(fmus[model])
    assert any(n.startswith("resources/_tfcore_") for n in sources)
    found, exit_fix = [], set()
    for name, src in sources.items():
        ours = not name.startswith("resources/pythonfmu/")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Call):
                f = node.func
                fname = f.id if isinstance(f, ast.Name) else (
                    f.attr if isinstance(f, ast.Attribute) else "")
                if fname in DANGEROUS:
                    found.append(f"{name}:{node.lineno}: {fname}")
                elif ours and fname in {"import_module", "system", "popen", "loads"} and \
                        not (fname == "loads" and isinstance(f, ast.Attribute)
                             and isinstance(f.value, ast.Name) and f.value.id == "json"):
                    found.append(f"{name}:{node.lineno}: {fname}")
            if ours and isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""]
                for mod in mods:
                    top = mod.split(".")[0]
                    if top in {"pickle", "marshal", "subprocess", "importlib", "ctypes",
                               "shelve", "os"}:
                        if top in EXIT_FIX_IMPORTS and name.endswith(EXIT_FIX_MODULE):
                            exit_fix.add(top)
                        else:
                            found.append(f"{name}:{node.lineno}: import {mod}")
    assert found == []
    assert exit_fix == EXIT_FIX_IMPORTS  # the exit-time fix is there, and only there
    with zipfile.ZipFile(fmus[model]) as z:
        md = z.read("modelDescription.xml").decode()
    assert "<String" not in md
    canary = Path(extracted(fmus[model])[0]) / "canary_from_set_string"
    payload = f"__import__('pathlib').Path({str(canary)!r}).write_text('x')"
    with Slave(fmus[model], "strings") as inst:
        inst.slave.setString([0, 1], [payload, payload])
        assert inst.call("getString", [0])[0] == OK
        inst.initialize()
        assert inst.call("doStep", 0.0, 0.01)[0] == OK
        assert any("fmi2SetString: no String variable" in m for m in inst.errors())
    assert not canary.exists()



def test_the_base_initializes_what_fmi2slave_initializes():
    """FmuSlaveBase replaces Fmi2Slave.__init__ (to avoid uuid1's clock-file write, see
    base.py): it must set every attribute pythonfmu's own __init__ sets."""
    from pythonfmu import Fmi2Slave

    from torus_fmu.fmu.rolling_torus import RollingTorus

    class Plain(Fmi2Slave):
        def do_step(self, current_time, step_size):
            return True

    plain = Plain(instance_name="plain", resources=None)
    ours = RollingTorus(instance_name="ours", resources=None)
    missing = set(vars(plain)) - set(vars(ours))
    assert missing == set()
    assert str(ours.guid) != str(RollingTorus(instance_name="other").guid)
