"""Optimal torque trajectories of the rolling torus with CasADi and IPOPT (``torus-fmu plan``).

A plan is solved through a Model Exchange FMU (:func:`fmu_model`, by default the native
FMI 2.0 RollingTorus: first derivatives exact from its directional derivatives) or through
the physics core traced as CasADi expressions (:func:`symbolic_model`, the cross-check), by
direct multiple shooting over RK4 (:func:`solve`). See docs/plan.md.
"""

from __future__ import annotations

from .model import FORCES, INPUTS, PlanModel, fmu_model
from .problems import PROBLEMS, Problem, problem, steady_turn
from .symbolic import symbolic_model
from .transcription import HESSIANS, Plan, solve

__all__ = ["FORCES", "HESSIANS", "INPUTS", "PROBLEMS", "Plan", "PlanModel", "Problem",
           "fmu_model", "problem", "solve", "steady_turn", "symbolic_model"]
