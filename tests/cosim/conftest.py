"""Fixtures of the co-simulation tests: the two-FMU loop of :mod:`tests.cosim.loop`."""

from __future__ import annotations

import pytest

from .loop import build_loop_fmus


@pytest.fixture(scope="session")
def loop_fmus(tmp_path_factory):
    """Integrator.fmu and Gain.fmu (name -> path), built once per session."""
    return build_loop_fmus(tmp_path_factory.mktemp("loop"))
