"""``python -m torus_fmu.cosim FILE.ssp`` (torus_fmu.cosim.__main__)."""

from __future__ import annotations

from torus_fmu.cosim import write_ssp
from torus_fmu.cosim.__main__ import main

from .loop import H, loop


def test_command_line_compares_engines(loop_fmus, tmp_path, capsys):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    assert main([str(ssp), "--engines", "master,libcosim"]) == 0
    out = capsys.readouterr().out
    assert "libcosim: ok 10 steps" in out and "libcosim vs master: max |diff|" in out


