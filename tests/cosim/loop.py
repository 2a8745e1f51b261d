"""A two-FMU loop with a closed-form trajectory, built with pythonfmu for the master tests.

``Integrator`` (``x' = u``, exact for a held ``u``; Discard when ``|x| > x_max``) and
``Gain`` (``y = -g x``): the sampled trajectories are known exactly for each step
ordering, so the ordering, the initialization exchange, input signals, Discard handling
and the engines' agreement are checked against exact numbers.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from torus_fmu.cosim import Unit

INTEGRATOR = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class Integrator(Fmi2Slave):
    """x' = u, exact for a held u; Discard when |x| > x_max."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 1.0
        self.x_max = 1e300
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("x_max", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def do_step(self, current_time, step_size):
        self.x += step_size * self.u
        return abs(self.x) <= self.x_max
'''

GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Gain(Fmi2Slave):
    """y = -g x, computed when initialization ends and at the end of each step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.g = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("g", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.y = -self.g * self.x

    def do_step(self, current_time, step_size):
        self.y = -self.g * self.x
        return True
'''

H = 0.1
X0 = 1.0
G = 2.0




def build_loop_fmus(dest: Path) -> dict[str, Path]:
    """Integrator.fmu and Gain.fmu built with pythonfmu into ``dest``."""
    from pythonfmu.builder import FmuBuilder

    out = {}
    for name, code in (("Integrator", INTEGRATOR), ("Gain", GAIN)):
        script = dest / f"{name}.py"
        script.write_text(textwrap.dedent(code))
        out[name] = Path(FmuBuilder.build_FMU(script, dest=dest))
    return out


def loop(fmus: dict[str, Path], x0: float = X0, g: float = G, **plant: float
         ) -> tuple[list[Unit], list[tuple[str, str]]]:
    units = [Unit("plant", fmus["Integrator"], {"x": x0, **plant}),
             Unit("ctrl", fmus["Gain"], {"g": g})]
    return units, [("plant.x", "ctrl.x"), ("ctrl.y", "plant.u")]


def jacobi_reference(n: int, x0: float = X0, g: float = G, h: float = H) -> np.ndarray:
    """x_{k+1} = x_k - g h x_{k-1} (the controller's output lags one step), x_{-1} = x_0."""
    x = [x0, x0 - g * h * x0]
    while len(x) < n + 1:
        x.append(x[-1] - g * h * x[-2])
    return np.array(x[: n + 1])
