"""Windows binaries of the native FMUs (issue 13): when Debian's mingw-w64 cross compiler
is installed (``.ci/run`` installs it), every native FMU carries ``binaries/win64``
(FMI 2.0) or ``binaries/x86_64-windows`` (FMI 3.0) with a PE32+ x86-64 DLL that exports
every FMI function its modelDescription promises (the standard header's common functions
plus those of each interface it declares), nothing else, and needs only Windows' own
DLLs. Checked with ``x86_64-w64-mingw32-objdump -p`` (no Windows and no wine here)."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from torus_fmu.native.make import NATIVE_MODELS, PLATFORMS, VERSIONS, fmi_headers

OBJDUMP = shutil.which("x86_64-w64-mingw32-objdump")
#: what a DLL built by the project may import (Windows system DLLs only)
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll"}


def promised_functions(version: int, interfaces: set[str]) -> set[str]:
    """The FMI functions of the standard header ``fmi<version>Functions.h`` that an FMU
    with these interfaces ("ModelExchange", "CoSimulation") must export: the header's
    "Common Functions" and the sections of those interfaces."""
    header = fmi_headers(version)[f"fmi{version}Functions.h"].decode()
    wanted = {"Common Functions"} | {{"ModelExchange": "Model Exchange",
                                       "CoSimulation": "Co-Simulation"}[i] for i in interfaces}
    out, section = set(), None
    for line in header.splitlines():
        title = re.match(r"^(Common Functions|Functions for (?:FMI2 for )?(.+))\s*$", line)
        if title:
            section = "Common Functions" if title.group(1).startswith("Common") \
                else title.group(2).strip()
            continue
        m = re.match(rf"^FMI{version}_Export\s+\w+TYPE\s+(fmi{version}\w+);", line.strip())
        if m and section in wanted:
            out.add(m.group(1))
    return out


@pytest.mark.parametrize("name", NATIVE_MODELS)
@pytest.mark.parametrize("version", VERSIONS)
def test_windows_dll_exports_every_promised_function(native_fmu, name, version, tmp_path):
    if shutil.which("x86_64-w64-mingw32-gcc") is None or OBJDUMP is None:
        pytest.skip("x86_64-w64-mingw32-gcc/objdump not found: the build made no Windows "
                    "binaries (apt-get install gcc-mingw-w64-x86-64-win32; .ci/run does)")
    fmu = native_fmu(name, version)
    md = read_model_description(str(fmu))
    interfaces = {k for k, v in (("ModelExchange", md.modelExchange),
                                 ("CoSimulation", md.coSimulation)) if v is not None}
    assert interfaces == {"ModelExchange", "CoSimulation"}
    ident = md.coSimulation.modelIdentifier
    arc = f"binaries/{PLATFORMS[version][1]}/{ident}.dll"
    with zipfile.ZipFile(fmu) as z:
        assert arc in z.namelist(), f"{fmu} has no {arc}"
        dll = tmp_path / Path(arc).name
        dll.write_bytes(z.read(arc))
    out = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True,
                         check=True).stdout
    assert "file format pei-x86-64" in out
    assert re.search(r"^Magic\s+020b\s+\(PE32\+\)", out, re.M)
    characteristics = out.split("Characteristics", 1)[1].split("\n\n", 1)[0]
    assert "DLL" in characteristics.split()
    table = out.split("[Ordinal/Name Pointer] Table", 1)[1]
    exported = set(re.findall(r"^\s*\[\s*\d+\]\s+(\w+)\s*$", table, re.M))
    promised = promised_functions(version, interfaces)
    assert len(promised) > 30
    assert promised <= exported, sorted(promised - exported)
    # nothing but the standard's functions (the model's internals stay hidden)
    assert all(f.startswith(f"fmi{version}") for f in exported), sorted(exported)
    imported = {d.lower() for d in re.findall(r"DLL Name: (\S+)", out)}
    assert imported <= SYSTEM_DLLS, imported  # no libgcc/libwinpthread to ship
