"""The physics core: what goes inside the FMUs, standard library only.

The model of the paper (:mod:`.profiles`, :mod:`.dynamics`), the integrator
(:mod:`.integrator`), the steady turns (:mod:`.steady`), the steering law and its design
(:mod:`.control_law`, :mod:`.control_design`, the packaged ``gain_schedule.json``) and
every default (:mod:`.defaults`). Both pythonfmu FMUs carry a copy of the modules they
import (``torus_fmu.fmu.build`` vendors them), so nothing here may import anything but the
standard library and each other (``tests/test_architecture.py``). This ``__init__`` imports
nothing: the FMUs get their own.
"""
