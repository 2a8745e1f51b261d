"""Long runs (``pytest -m slow``): many lifecycles in one process, 10^6 communication steps."""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from .helpers import open_fmu

pytestmark = pytest.mark.slow


def test_200_lifecycles_in_one_process_including_failures(torus_fmu):
    for i in range(200):
        inst = open_fmu(torus_fmu, instance_name=f"life{i}", logging=i % 2 == 0)
        kind = i % 4
        try:
            if kind == 0:  # normal run
                inst.initialize(phi=0.02)
                for k in range(20):
                    inst.slave.doStep(k * 0.01, 0.01)
            elif kind == 1:  # falls over
                inst.initialize(phi=0.3, theta_dot=0.0)
                with pytest.raises(FMICallException):
                    for k in range(1000):
                        inst.slave.doStep(k * 0.01, 0.01)
            elif kind == 2:  # invalid parameters
                inst.initialize(m=-1.0)
                with pytest.raises(FMICallException):
                    inst.slave.doStep(0.0, 0.01)
            else:  # bad input, then state round trip and reset
                inst.initialize()
                inst.set(tau_drive=math.nan)
                with pytest.raises(FMICallException):
                    inst.slave.doStep(0.0, 0.01)
                inst.set(tau_drive=0.1)
                state = inst.slave.getFMUstate()
                inst.slave.doStep(0.0, 0.01)
                inst.slave.setFMUstate(state)
                inst.slave.freeFMUstate(state)
                inst.slave.reset()
                inst.initialize()
                inst.slave.doStep(0.0, 0.01)
        finally:
            inst.close()


def test_a_million_steps_conserve_energy_without_input(torus_fmu):
    inst = open_fmu(torus_fmu, logging=False)
    try:
        inst.initialize(phi=0.01)
        e0 = inst.get("energy")[0]
        s, h = inst.slave, 1e-3
        for k in range(1_000_000):
            s.doStep(k * h, h)
        phi, energy = inst.get("phi", "energy")
        assert abs(phi) < 0.05
        assert abs(energy - e0) <= 1e-5 * e0
    finally:
        inst.close()
