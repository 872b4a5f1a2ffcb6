"""Form finding: spring sets from the net's topology (springs), equilibrium with Newton,
dynamic relaxation or RK4 (equilibrium, solvers), and the stage ``form_find`` (stage)."""

from .stage import (
    DEFAULT_MAX_ITER,
    DEFAULT_TOL,
    GRAVITY,
    METHODS,
    Equilibrium,
    FormFound,
    check_mechanism,
    default_areal_density,
    form_find,
    lumped_masses,
    negative_modes,
    solve_equilibrium,
)

__all__ = ["DEFAULT_MAX_ITER", "DEFAULT_TOL", "GRAVITY", "METHODS", "Equilibrium", "FormFound",
           "check_mechanism", "default_areal_density", "form_find", "lumped_masses", "negative_modes", "solve_equilibrium"]
