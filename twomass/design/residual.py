"""The shortest design whose residual vibration over a range of plants stays under a bound, checked by
the exact stick–slip simulation (``design --residual-max R --over k=0.1``).

The minimax LP (:mod:`twomass.design.minimax`) bounds, for every sampled plant, the spring deflection
``theta1 - theta2`` and the relative velocity over the model's frequency at tf by ``beta`` (rad). What
a user measures is different: theta2 peak to peak after the move, while inertia 1 is held by
static friction (:func:`twomass.design.shapers.played`). Inertia 2 then swings at ``w2 = sqrt(k /
J2)`` about a held inertia 1, with an amplitude of at most ``beta sqrt(1 + (w_m / w2)^2)``; so the
search starts from the ``beta`` whose peak to peak is ``R`` by that bound, plays each answer on a
finer grid of plants (:data:`CHECK_POINTS` per axis, the range's ends included) by the exact
simulation, and moves ``beta`` by the secant ``beta R / worst`` (under :data:`SECANT_MARGIN`) for
at most :data:`ROUNDS` rounds. The answer is the shortest horizon among the rounds whose exact
worst residual is within ``R``; every round is in ``history``. Each round's horizon is certified
by the minimax search (one sample shorter fails for its ``beta``); the answer is the shortest over
the bounds tried, not over every bound.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from twomass.design.lp.problem import DesignProblem
from twomass.plant.model import natural_frequencies

__all__ = ["ResidualDesign", "min_time_residual", "residual_over", "CHECK_POINTS", "ROUNDS"]

#: Plants per range axis the exact simulation checks (odd: the nominal is one of them).
CHECK_POINTS = 9
#: Rounds of the bound's secant.
ROUNDS = 4
#: Each secant step aims this fraction under the bound.
SECANT_MARGIN = 0.97


def residual_over(params, u, T: float, theta_f: float, over: dict, points: int = CHECK_POINTS) -> list[dict]:
    """The profile ``u`` (N·m per sample of ``T`` s) played by the exact stick–slip simulation on a grid
    of plants over the relative ranges ``over`` (``{"k": 0.1}``: k within ±10 %), ``points`` per axis.

    Returns one dict per plant: ``errors`` (relative, per field), ``final_error`` (rad, theta1 at rest
    less ``theta_f``) and ``residual`` (rad, theta2 peak to peak after the move)."""
    from twomass.design.shapers import played

    grids = [np.linspace(-r, r, points) for r in over.values()]
    out = []
    for combo in itertools.product(*grids):
        errors = dict(zip(over, (float(e) for e in combo), strict=True))
        plant = params.replace(**{f: getattr(params, f) * (1 + e) for f, e in errors.items()})
        final, residual = played(plant, u, T, theta_f)
        out.append({"errors": errors, "final_error": final, "residual": residual})
    return out


@dataclass
class ResidualDesign:
    """The shortest residual-bounded design found (:func:`min_time_residual`).

    Attributes
    ----------
    feasible : bool
        A round met the bound on every checked plant.
    N, T : int, float
        Samples and step, s, of the answer (of the last round when none met the bound).
    u : ndarray or None
        Its torque profile, N·m.
    residual_max : float
        The bound, rad (theta2 peak to peak).
    over : dict
        The relative ranges checked (``{"k": 0.1}``).
    beta : float or None
        The minimax LP's bound on the deflection and scaled relative velocity at tf of the answer, rad.
    checked : list of dict
        The exact simulation on every checked plant (:func:`residual_over`).
    history : list of dict
        Each round: ``beta`` (rad), ``N``, ``worst`` (rad, exact), ``passes``, ``seconds``.
    seconds : float
        Wall time of the search, s.
    status : str
        Why there is no answer, when ``feasible`` is False.
    """

    feasible: bool
    N: int
    T: float
    u: np.ndarray | None
    residual_max: float
    over: dict
    beta: float | None = None
    checked: list = field(default_factory=list)
    history: list = field(default_factory=list)
    seconds: float = 0.0
    status: str = ""

    @property
    def tf(self) -> float:
        """Move time, s."""
        return self.N * self.T

    @property
    def worst(self) -> float:
        """Worst residual over the checked plants, rad (nan when none was checked)."""
        return max((c["residual"] for c in self.checked), default=math.nan)

    @property
    def kind(self) -> str:
        ranges = ", ".join(f"{k} ±{r:g}" for k, r in self.over.items())
        return f"residual under {self.residual_max:g} rad over {ranges}"

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "feasible": self.feasible,
            "status": self.status,
            "tf": self.tf,
            "N": self.N,
            "T": self.T,
            "residual_max": self.residual_max,
            "over": self.over,
            "beta": self.beta,
            "worst_residual": self.worst,
            "checked": self.checked,
            "history": self.history,
            "seconds": self.seconds,
            "u": None if self.u is None else [float(v) for v in self.u],
        }


def _first_beta(params, residual_max: float) -> float:
    """The minimax bound (rad) whose peak to peak after the move is ``residual_max`` by the
    held-inertia bound ``2 beta sqrt(1 + (w_m / w2)^2)``."""
    w_m = float(natural_frequencies(params)[1])
    w2 = math.sqrt(params.k / params.J2)
    return residual_max / (2 * math.sqrt(1 + (w_m / w2) ** 2))


def min_time_residual(
    problem: DesignProblem,
    T: float,
    over: dict,
    residual_max: float,
    *,
    points: int = CHECK_POINTS,
    rounds: int = ROUNDS,
) -> ResidualDesign:
    """The shortest move of step ``T`` (s) whose residual vibration (theta2 peak to peak, rad) stays
    under ``residual_max`` on every plant of the relative ranges ``over`` (``{"k": 0.1}``), by the
    exact stick–slip simulation on ``points`` plants per axis (see the module's notes).

    ``problem`` is the nominal problem (no ``robust`` parameters: the range is the robustness);
    its friction band and spring torque cap hold for every sampled plant, as in the minimax LP."""
    from twomass.design.minimax import min_time_minimax

    if problem.robust:
        raise ValueError("a residual-bounded design takes the nominal problem: the range replaces robust")
    if not (isinstance(residual_max, int | float) and math.isfinite(residual_max) and residual_max > 0):
        raise ValueError(f"residual_max must be a positive peak-to-peak residual (rad), got {residual_max!r}")
    if not over:
        raise ValueError("over is empty: give the range the residual is bounded on, e.g. {'k': 0.1}")
    if isinstance(points, bool) or not (isinstance(points, int) and 3 <= points <= 41 and points % 2):
        raise ValueError(f"points must be an odd whole number from 3 to 41, got {points!r}")
    t0 = time.perf_counter()
    beta, best, last, history = _first_beta(problem.params, residual_max), None, None, []
    failed = 0  # the longest horizon that was played and failed
    for _ in range(rounds):
        t1 = time.perf_counter()
        res = min_time_minimax(problem, T, over, beta)
        if not res.feasible:
            history.append({"beta": beta, "N": None, "worst": None, "passes": False,
                            "seconds": time.perf_counter() - t1, "why": res.status})
            break  # a smaller bound cannot be reached where this one is not
        checked = residual_over(problem.params, res.u, T, problem.theta_f, over, points)
        worst = max(c["residual"] for c in checked)
        passes = worst <= residual_max
        history.append({"beta": beta, "N": res.N, "worst": worst, "passes": passes,
                        "seconds": time.perf_counter() - t1})
        last = (res, checked, beta)
        if passes and (best is None or res.N < best[0].N):
            best = last
        if not passes:
            failed = max(failed, res.N)
        if best is not None and failed >= best[0].N - 1:
            break  # the horizon one sample shorter was played and failed: nothing shorter to find
        step = beta * SECANT_MARGIN * residual_max / max(worst, 1e-300)
        if abs(step - beta) <= 1e-3 * beta:
            break
        beta = step
    return _result(best or last, best is not None, problem, T, over, residual_max, history, t0)


def _result(found, passes, problem, T, over, residual_max, history, t0) -> ResidualDesign:
    """The :class:`ResidualDesign` of the rounds' answer (or why there is none)."""
    seconds = time.perf_counter() - t0
    if found is None:
        return ResidualDesign(False, 0, T, None, residual_max, over, history=history, seconds=seconds,
                              status="no round found a horizon that keeps every sampled plant sliding")
    res, checked, beta = found
    status = "" if passes else (
        f"no round met the bound: the least worst residual was "
        f"{min(h['worst'] for h in history if h['worst'] is not None):.3g} rad against {residual_max:g} rad"
    )
    return ResidualDesign(passes, res.N, T, res.u if passes else None, residual_max, over, beta=beta,
                          checked=checked, history=history, seconds=seconds, status=status)
