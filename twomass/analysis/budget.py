"""The final error's spread of a run set, split: the drawn friction alone, and what model error adds.

>>> b = error_budget(load("runs/robust"))   # doctest: +SKIP
>>> print(b)                                # doctest: +SKIP

Each run's recorded draw (its friction levels and warp phase, ``run.meta["friction"]``: the
virtual rig and ``twomass simulate`` record it) is replayed by the exact stick–slip simulation on
the model the set was played for (its ``params``), under the set's profile. That gives the final
error that friction alone produces. The recorded final errors then hold the rest: the plant's
error against the model (a drawn ``k``, ``J1`` or ``J2`` differs from it), quantisation and
timing.

While inertia 1 slides, a friction deviation ``d`` moves every state by ``-d G(t)``, ``G`` the
plant's response to a unit torque, the same for every input (DESIGN.md §3). So the friction part
of the spread is set by the move's duration and the friction's scatter, not by the profile: no
open-loop profile of that duration narrows it. The budget says so when that part dominates.

A set played with a feedback law (its metadata's ``feedback``) is replayed with the same law: the
closed loop on the model, its encoders read in whole counts, with the run's drawn friction. Its
friction part is then what the law leaves of the friction's effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twomass.plant.model import Parameters
from twomass.storage.runs import RunSet

__all__ = ["ErrorBudget", "error_budget", "friction_alone"]

#: The friction alone is "most" of the spread when it carries at least this share of the variance.
MOSTLY = 0.5


@dataclass(frozen=True)
class ErrorBudget:
    """The spread (standard deviation over the runs) of inertia 1's final error, % of theta_f.

    Attributes
    ----------
    name : str
    runs : int
        Runs with a recorded draw.
    total : float
        Std of the recorded final errors.
    friction : float
        Std of the final errors that the runs' drawn friction gives on the set's model alone.
    model : float
        Std of the recorded minus the friction-alone errors: what model error, quantisation
        and timing add.
    closed_loop : bool
        The set was played with a feedback law, and the friction alone was replayed with it.
    interaction : float
        ``2 cov(friction alone, recorded - friction alone)``, (% of theta_f)²: with it the parts
        add up to what was measured, ``total² = friction² + model² + interaction``.
    """

    name: str
    runs: int
    total: float
    friction: float
    model: float
    closed_loop: bool = False

    interaction: float = 0.0

    @property
    def friction_share(self) -> float:
        """The friction-alone variance as a share of the total variance (may exceed 1 when model
        error happens to cancel part of it: :attr:`interaction_share` is then negative)."""
        return self.friction**2 / self.total**2 if self.total else math.nan

    @property
    def model_share(self) -> float:
        """The variance of what model error, quantisation and timing add, as a share of the total."""
        return self.model**2 / self.total**2 if self.total else math.nan

    @property
    def interaction_share(self) -> float:
        """``2 cov(friction alone, the rest)`` as a share of the total variance: the three shares
        add up to 1 exactly (negative: the two parts partly cancel; positive: they add)."""
        return self.interaction / self.total**2 if self.total else math.nan

    def shares_text(self) -> str:
        """The variance split in words: the three shares, adding up to 100 %."""
        return (f"of the variance, friction alone {100 * self.friction_share:.0f} %, the rest "
                f"{100 * self.model_share:.0f} %, their interaction {100 * self.interaction_share:+.0f} % "
                f"(2 cov of the two; the three add up to 100 %)")

    def statement(self) -> str:
        """The budget in words, with the plain conclusion about open-loop profiles."""
        from twomass.core.quantity import fmt

        parts = (
            f"{self.name}: final-error spread {fmt(self.total, '% of theta_f', 3)} (std over {self.runs} runs); "
            f"the drawn friction alone gives {fmt(self.friction, '%', 3)} on the model, model error and "
            f"quantisation add {fmt(self.model, '%', 3)} (std of the difference)"
        )
        parts += f"; {self.shares_text()}"
        share = f"{100 * self.friction_share:.0f} %"
        if self.closed_loop:
            parts = parts.replace("alone gives", "alone gives, with the law,", 1)
            if self.friction_share >= MOSTLY:
                return parts + f". Friction alone gives {share} of the measured variance: it is what the law leaves of it"
            return parts + (". Most of it is model error: the law and the profile were designed on the model "
                            "(identify, then redesign both)")
        if self.friction_share >= MOSTLY:
            return (
                parts + f". Friction alone gives {share} of the measured variance: "
                "while inertia 1 slides its effect does not depend on the input, so no open-loop profile "
                "of this duration can narrow it (feedback can)"
            )
        return parts + ". Most of it is model error: a better model (identify, then redesign) can narrow it"

    def __str__(self) -> str:
        return self.statement()

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "runs": self.runs,
            "total_std_pct": self.total,
            "friction_std_pct": self.friction,
            "model_std_pct": self.model,
            "interaction_var_pct2": self.interaction,
            "friction_share": self.friction_share,
            "model_share": self.model_share,
            "interaction_share": self.interaction_share,
            "closed_loop": self.closed_loop,
            "statement": self.statement(),
        }


def error_budget(runset: RunSet, theta_f: float | None = None) -> ErrorBudget | None:
    """The budget of ``runset`` (complete runs with a recorded draw); None when fewer than two
    runs record their draw (a real rig records none). A set played with a feedback law is replayed
    with that law (:func:`friction_alone`)."""
    theta_f = runset.theta_f if theta_f is None else theta_f
    replay = _Replay(runset, theta_f)  # the model, the profile and the law, read once for the set
    recorded, alone = [], []
    for r in runset.complete_runs:
        drawn = r.meta.get("friction")
        if not isinstance(drawn, dict) or len(r.theta1) < 2:
            continue
        alone.append(100.0 * (replay.theta1_at(drawn, float(r.t[-1])) - theta_f) / theta_f)
        recorded.append(100.0 * (float(r.theta1[-1]) - theta_f) / theta_f)
    if len(recorded) < 2:
        return None
    recorded, alone = np.array(recorded), np.array(alone)
    rest = recorded - alone
    return ErrorBudget(
        runset.name,
        len(recorded),
        float(np.std(recorded, ddof=1)),
        float(np.std(alone, ddof=1)),
        float(np.std(rest, ddof=1)),
        closed_loop=replay.law is not None,
        interaction=float(2.0 * np.cov(alone, rest, ddof=1)[0, 1]),
    )


def friction_alone(runset: RunSet, drawn: dict, t_end: float, theta_f: float) -> float:
    """theta1 at ``t_end`` (s), rad: the set's profile on the set's model (its ``params``) with only
    the run's drawn friction (``drawn``: ``fc``, ``fs`` in N·m, the warp and its phase) by the exact
    stick–slip simulation; for a set played with a feedback law, the profile with the same law
    (:func:`twomass.design.closed_loop.play`, the encoders in the set's counts per turn)."""
    return _Replay(runset, theta_f).theta1_at(drawn, t_end)


class _Replay:
    """A set's profile replayed on its model with one run's friction (:func:`friction_alone`): the
    model, the profile, the law and the law's reference trajectory are read or computed once."""

    def __init__(self, runset: RunSet, theta_f: float):
        from twomass.design.feedback import COUNTS_PER_REV, FeedbackLaw

        self.model = Parameters.from_dict(runset.meta["params"])
        self.u = np.asarray(runset.profile_u, dtype=float)
        self.T, self.theta_f = runset.T, theta_f
        record = runset.meta.get("feedback")
        self.law = FeedbackLaw.from_record(record) if isinstance(record, dict) else None
        self.counts = runset.counts_per_rev or COUNTS_PER_REV
        self._x_star = {}  # the law's reference, by the run's last sample

    def theta1_at(self, drawn: dict, t_end: float) -> float:
        """theta1 at ``t_end`` (s), rad, with the friction ``drawn``."""
        from twomass.plant.simulate import Friction, simulate

        friction = Friction(drawn["fc"], drawn["fs"], drawn.get("warp", 0.0), drawn.get("phase", 0.0))
        if self.law is None:
            traj = simulate(self.model, self.u, self.T, t_end=t_end, friction=friction)
            return float(traj.at(np.array([t_end]))[0, 0])
        from twomass.design.closed_loop import play, reference

        law = self.law
        k_end = round(t_end / law.T)  # the run's last sample
        after = (k_end + 0.5 - len(self.u)) * law.T
        if k_end not in self._x_star:  # play's own reference for this length, computed once
            n = len(self.u) + max(1, math.ceil(max(after, law.settle) / law.T))
            self._x_star[k_end] = reference(law.plant, self.u, law.T, self.theta_f, n)
        run = play(law, self.model, self.u, self.theta_f, friction=friction, counts_per_rev=self.counts,
                   after=after, x_star=self._x_star[k_end])
        return float(run.x[min(k_end, len(run.x) - 1), 0])
