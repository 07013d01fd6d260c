"""The design LP for one fixed horizon (paper §II, ../shared/DESIGN.md §§2-3).

With ``N`` input samples of step ``T`` (s), inputs ``u(1..N)`` (N·m) held by a
zero-order hold and the design model ``x(j+1) = Ad x(j) + Bd (u(j) - fc)``
from rest ``x(1) = 0``, the LP asks for

* terminal rest at the target: ``x(N+1) = [theta_f, theta_f, 0, 0]``, and,
  when robust, the vibration sensitivity states zero at ``N+1`` (see
  :class:`DesignProblem`);
* positive velocity ``omega1(j) >= eps`` for ``j = 2..N`` and ``u(1) >= fs``
  (eq. 7), so that friction is the known bias ``fc``;
* ``umin <= u(j) <= umax`` (eq. 8).

Two transcriptions of the same LP are provided:

``highs`` (fast path)
    States kept as variables, so the constraint matrix is banded (O(N)
    non-zeros) and the velocity and terminal conditions are plain bounds.
    Inputs are scaled by ``umax`` and states by their natural size, then
    the LP goes to HiGHS through :func:`scipy.optimize.linprog`.
``cvxpy`` (reference path)
    The same constraints written plainly in cvxpy, solved by any installed
    solver (Clarabel by default, an interior-point method independent of
    HiGHS).

Besides the design LP there is the *reach* LP: with the terminal angle free,
the largest rest-to-rest distance ``D(N, T)`` (rad) that the constraints
allow.  ``theta_f`` is reachable only if ``D >= theta_f``; the minimum-time
search uses ``D`` both to predict the horizon and to certify infeasibility.

The package's modules are the steps: :mod:`~twomass.design.lp.problem` (what a move must
achieve, the sub-grid and friction margins), :mod:`~twomass.design.lp.assembly` (the banded
sparse LP), :mod:`~twomass.design.lp.solvers` (HiGHS, Clarabel, the cvxpy reference and the
condensed LP), :mod:`~twomass.design.lp.checks` (the plain re-check of a design against
acceptance in physical units) and :mod:`~twomass.design.lp.refinement` (an answer the solver left
short of it, corrected on its free samples, or refused).
"""

from twomass.core.lazy import lazy_attributes
from twomass.design.lp.problem import (
    DEFAULT_EPS,
    DEFAULT_INTERSAMPLE_STEP,
    OBJECTIVES,
    DesignProblem,
    SubGrid,
    check_horizon,
    discrete_system,
    friction_error_bound,
    friction_response,
    landing_samples,
    simulate_discrete,
    sub_grid,
    velocity_floors,
)

#: Names of the solver and check modules, loaded when first used (PEP 562): the problem's own
#: checks run without SciPy's optimisers (the command line refuses bad values before they load).
_LAZY = {
    "Check": "checks",
    "verify": "checks",
    "acceptance": "checks",
    "accept": "refinement",
    "repair": "refinement",
    "REFUSED": "refinement",
    "ENGINES": "solvers",
    "LPResult": "solvers",
    "peak": "solvers",
    "reach": "solvers",
    "solve": "solvers",
    "solve_condensed": "solvers",
}

__all__ = [
    "OBJECTIVES",
    "DesignProblem",
    "LPResult",
    "Check",
    "solve",
    "reach",
    "peak",
    "verify",
    "discrete_system",
    "simulate_discrete",
    "SubGrid",
    "sub_grid",
    "check_horizon",
    "velocity_floors",
    "landing_samples",
    "friction_response",
    "friction_error_bound",
    "DEFAULT_EPS",
    "DEFAULT_INTERSAMPLE_STEP",
    "acceptance",
    "accept",
    "repair",
    "REFUSED",
    "ENGINES",
    "solve_condensed",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
