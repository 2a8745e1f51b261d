"""The robustness study's case through the native FMUs: the steady-turn controller, designed
for the paper's wheel, holds the flagship turn on wheels of other radii (issue 34, item 4).

The corners of the ``--size large`` box in the radii (r, rho each x 0.7 and x 1.3; castor
+-10 deg; m x 1.3), +1 deg roll kick, the criterion of the study unchanged (inside
18 +- 0.2 deg from 5 s on, speed within 1 % at 6 s). Measured with the law that fed back
``theta_dot - theta_dot*`` (the design wheel's pitch rate at the reference speed): four of
these eight missed the turn on the speed, 5.6 % off at 6 s (r, rho x 0.7) and 1.3 % (x 1.3);
with the pitch rate measured through the speed every one is within 4.4e-4 of the
reference speed, its roll error after 5 s at most 0.008 deg.
"""

from __future__ import annotations

import itertools

import pytest

from torus_fmu.cosim.sweep.runtime import FMUSet, env_for
from torus_fmu.cosim.sweep.studies import turn_recovery

CORNERS = [{"r_scale": r, "rho_scale": rho, "castor_deg": castor, "m_scale": 1.3,
            "roll_kick_deg": 1.0}
           for r, rho, castor in itertools.product((0.7, 1.3), (0.7, 1.3), (-10.0, 10.0))]


@pytest.fixture(scope="module")
def native_env(fmu_dir):
    return env_for(FMUSet.from_dir(fmu_dir / "native" / "fmi2",
                                   ("RollingTorus", "SteeringController")))


@pytest.mark.parametrize("case", CORNERS, ids=lambda c: "r{r_scale}-rho{rho_scale}-castor"
                         "{castor_deg:+g}".format(**c))
def test_the_turn_is_held_on_wheels_of_other_radii(native_env, case):
    m = turn_recovery(case, native_env)
    assert not m["fell"] and m["recovered"] and m["holds_turn"], m
    assert m["final_speed_error_rel"] < 1e-3, m
    assert m["max_roll_error_after_5s_deg"] <= 0.06, m  # the roll margin of the study
