"""torus_fmu: the driven rolling torus of Hauser & Saccon (IFAC 2007).

The physics core (``profiles``, ``dynamics``, ``integrator``) uses only the
standard library so that the FMUs can carry a copy of it; ``matrix_form``,
``analysis`` and ``simulate`` use numpy/scipy for analysis and reference runs.
"""

from .dynamics import TorusModel, TorusParameters, paper_wheel
from .profiles import PolynomialProfile, Profile, ProfileError, StandardTorus, TabulatedProfile

__version__ = "0.1.0"

__all__ = [
    "PolynomialProfile",
    "Profile",
    "ProfileError",
    "StandardTorus",
    "TabulatedProfile",
    "TorusModel",
    "TorusParameters",
    "paper_wheel",
    "__version__",
]
