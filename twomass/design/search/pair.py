"""The search's rounds: reach LPs at predictions until the certifying pair — an infeasible reach
just below the prediction and a feasible design at it — solved side by side in two threads."""

from __future__ import annotations

import math

import numpy as np

from twomass.core.errors import SolverError
from twomass.design import lp as _lp
from twomass.design.lp import LPResult
from twomass.design.lp import solvers as _solvers
from twomass.design.search.probe import _coarse_step, _predict, first_probe
from twomass.design.search.results import Trial

__all__ = ["PARALLEL", "PARALLEL_MAX_SAMPLES", "PAIR_WITHIN"]


#: Default of ``min_time(parallel=...)``: the last two LPs of a search (the reach that shows the
#: horizon below the prediction infeasible and the design at the prediction) run side by side.
#: Clarabel releases the GIL while it factors, so on two cores the pair takes 0.08 s against
#: 0.11 s (robust, 1 ms) and 1.09 s against 1.46 s (robust, 0.1 ms).  When the reach turns out
#: feasible the design is still a feasible design at a known horizon, kept as the upper end.
PARALLEL = True


#: Longer pairs are solved one after the other: two LPs at once would double the peak memory
#: (a robust LP of 100 000 samples takes about 2.5 GB). So is a pair whose design takes its
#: between-samples rows as it needs them (:data:`twomass.design.lp.solvers.LAZY_ROWS`): that design
#: is several solves in a row, the one reach beside it saves little, and the two LPs' memory adds
#: (Table I over 1e4 rad at 10 ms: 6.5 s and 236 MB side by side, 6.9 s and 167 MB in turn).
PARALLEL_MAX_SAMPLES = 20_000


#: The design at a prediction is solved with the reach below it only when the prediction comes
#: from a reach within this fraction of it (Newton from 2 % away lands within 0.2 %; from
#: farther the step is a probe, and a design there would mostly be wasted).
PAIR_WITHIN = 0.02


#: Why the horizon under the answer counts infeasible when its design LP's answer was refused by
#: the acceptance and nothing proved more.
REFUSED_WHY = (
    "design LP's answer refused by the acceptance after repair (not shown infeasible: the minimum is not certified)"
)
#: ... and when a reach LP in full (its between-samples rows in) then proved it.
REFUSED_PROVED = "reach LP in full (the design LP's answer there had missed the acceptance)"


class _Search:
    """The search's state and its named steps: solve, record a reach, record a design, choose the next.

    ``lo`` is the longest horizon known infeasible (``lo_why`` says how), ``hi``
    the shortest known feasible; ``points`` are the reach results (tf, |D|, slope).
    Reach probes leave out the between-samples velocity rows: a relaxation, so a
    horizon they find too short stays too short; designs carry every row. Where a
    relaxed reach was optimistic the design at that horizon fails and the search
    probes in full from then on.
    """

    def __init__(self, problem, grid, design, tf_lb, ceiling, max_solves, solver_args, parallel=False):
        self.problem, self.grid, self.design = problem, grid, design
        self.parallel = parallel
        self.tf_lb, self.ceiling, self.max_solves = tf_lb, ceiling, max_solves
        self.backend, self.engine, self.solver = solver_args
        self.target = abs(problem.theta_f)
        self.lo = grid.up(tf_lb) - grid.T if grid.T is not None else tf_lb * (1 - 1e-12)
        self.lo_why = "rigid-body bound"  # under the bound: infeasible without an LP
        self.hi: float | None = None
        self.points: list = []
        self.coarse: list = []  # (tf, |D|, slope) of a first probe on a coarser grid
        self.rounds = max((t.round for t in design.history), default=0)  # a pair side by side is one
        self.best: LPResult | None = None  # the shortest feasible design so far
        self.best_tf: float | None = None
        self.reach_ok_designs_failed: list = []
        self.widths: list = []
        self.relaxed = grid.T is not None and _lp.sub_grid(problem, grid.T).tau.size > 0
        self.probe_problem = problem.replace(intersample_step=0.0)

    def loop(self, hint: float | None = None) -> None:
        first = min(first_probe(self.problem, self.tf_lb), self.ceiling)
        if hint is not None and math.isfinite(hint) and self.tf_lb < hint <= self.ceiling:
            first = hint
        action = ("reach", self.grid.up(first) if self.grid.T is not None else first)
        if hint is None and self.coarse_step(first) is not None:
            action = ("coarse", first)
        while action is not None:
            kind, tf = action
            steps = [("reach", self.grid.below(tf)), ("design", tf)] if kind == "pair" else [action]
            self.design.reason = self._stop_reason(steps[-1][1], len(steps))
            if self.design.reason:
                return
            try:
                results = self.solve_all(steps)
            except SolverError as exc:
                at = " and ".join(f"{tf:.6g} s" for _, tf in steps)
                self.design.reason = f"solver failure at tf = {at}: {exc}"
                return
            for (kind, tf), (res, trial) in zip(steps, results, strict=True):
                if kind == "coarse":
                    self.record_coarse(trial.tf, res, trial)
                elif kind == "reach":
                    self.record_reach(tf, res, trial)
                else:
                    self.record_design(tf, res)
            if self.certified():
                self.prove_refused()
                return
            action = self.next_action()

    def prove_refused(self) -> None:
        """Where the horizon under the answer counts infeasible only because its design LP's answer
        was refused by the acceptance, a reach LP in full may still prove it: if even the largest
        distance it reaches falls short of theta_f, the minimum is certified (Table I over 1e4 rad
        at 10 ms: 9998.4 rad at N = 6656, where the relaxed reach said 10000.04)."""
        if self.lo_why != REFUSED_WHY or self.design.lp_solves + 1 > self.max_solves:
            return
        try:
            ((_, trial),) = self.solve_all([("full reach", self.lo)])
        except SolverError:
            return  # the minimum stays uncertified, as the reason says
        if not trial.feasible:
            self.lo_why = REFUSED_PROVED

    def certified(self) -> bool:
        """A design is known at the shortest horizon not shown infeasible."""
        return self.best is not None and self.grid.converged(self.lo, self.best_tf)

    def _stop_reason(self, tf: float, solves: int = 1) -> str | None:
        if tf > self.ceiling * (1 + 1e-9):
            return (
                f"no feasible horizon up to the search ceiling tf_max = {self.ceiling:.6g} s "
                f"(rigid-body bound {self.tf_lb:.6g} s); a higher ceiling may find one "
                "(twomass design --tf-max S, min_time(tf_max=))"
            )
        if self.design.lp_solves + solves > self.max_solves:
            return f"search gave up after {self.max_solves} LP solves (bracket {self.lo:.6g}..{self.hi} s)"
        return None

    def solve_all(self, steps) -> list[tuple[LPResult, Trial]]:
        """The LPs of ``steps`` (``(kind, tf)`` pairs), side by side when parallel; logged in order."""
        parallel = len(steps) > 1 and self.parallel and self._side_by_side(steps[-1][1])
        if parallel:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(len(steps) - 1) as pool:
                later = [pool.submit(self._lp, *step) for step in steps[1:]]
                results = [self._lp(*steps[0])] + [f.result() for f in later]
        else:
            results = [self._lp(*step) for step in steps]
        first = self.rounds + 1  # a pair side by side shares its round
        rounds = [first] * len(steps) if parallel else list(range(first, first + len(steps)))
        self.rounds = rounds[-1]
        return [
            (res, self.log("reach" if kind == "full reach" else kind, res, r))
            for (kind, _), res, r in zip(steps, results, rounds, strict=True)
        ]

    def _side_by_side(self, tf: float) -> bool:
        """Whether the pair ending in a design at ``tf`` (s) may run in two threads
        (:data:`PARALLEL_MAX_SAMPLES`)."""
        n, step = self.grid.horizon(tf)
        if n > PARALLEL_MAX_SAMPLES:
            return False
        rows = (n - 1) * _lp.sub_grid(self.problem, step).tau.size
        return rows <= _solvers.LAZY_ROWS

    def coarse_step(self, tf: float) -> float | None:
        """The step of a first probe on a coarser grid (s), None where the grid is short already."""
        return None if self.grid.T is None else _coarse_step(self.grid.T, tf)

    def _lp(self, kind: str, tf: float) -> LPResult:
        """One LP (reach, design, a reach on the coarse grid, or a "full reach" with every row) at ``tf``."""
        if kind == "coarse":
            step = self.coarse_step(tf)
            n = max(1, round(tf / step))
        else:
            n, step = self.grid.horizon(tf)
        fn = _lp.solve if kind == "design" else _lp.reach
        relaxed = self.relaxed and kind in ("reach", "coarse")  # a "full reach" keeps every row
        which = self.probe_problem if relaxed else self.problem
        res = fn(which, n, step, backend=self.backend, solver=self.solver, engine=self.engine)
        # a design counts only within the acceptance (repaired where the solver left it short)
        return _lp.accept(self.problem, res) if kind == "design" else res

    def log(self, kind: str, res: LPResult, round_: int) -> Trial:
        """Note a solve in the design's history."""
        n, step = res.N, res.T
        reached = res.objective_value if (kind != "design" and res.feasible) else None
        if kind == "design":
            ok = res.feasible
        else:
            ok = reached is not None and reached * np.sign(self.problem.theta_f or 1) >= self.target
        trial = Trial(n * step, n, step, kind, bool(ok), reached, res.seconds, res.backend, round_)
        self.design.history.append(trial)
        return trial

    def _point(self, tf: float, res: LPResult, trial: Trial) -> tuple:
        """``(tf, |D|, d|D|/dtf)`` of a reach solve, for the predictor (None where unknown)."""
        D = trial.reach
        slope = res.extra.get("dD_dT") if D is not None else None
        if slope is not None:
            slope = slope * math.copysign(1.0, self.problem.theta_f or 1.0) / res.N  # d|D|/dtf
        return (tf, None if D is None else abs(D), slope)

    def record_reach(self, tf: float, res: LPResult, trial: Trial) -> None:
        self.points.append(self._point(tf, res, trial))
        if trial.feasible:
            self.hi = tf if self.hi is None else min(self.hi, tf)
        elif tf > self.lo:
            self.lo, self.lo_why = tf, "reach LP"

    def record_coarse(self, tf: float, res: LPResult, trial: Trial) -> None:
        """A coarse probe only locates: its distance and slope feed the first prediction, no bracket."""
        self.coarse.append(self._point(tf, res, trial))

    def record_design(self, tf: float, res: LPResult) -> None:
        """Note a design solve: a new upper end, or a horizon shown infeasible."""
        if res.feasible:
            if self.best is None or tf < self.best_tf:
                self.best, self.best_tf = res, tf
            self.hi = tf if self.hi is None else min(self.hi, tf)
            return
        if any(self.grid.same(tf, t) and D is not None and D >= self.target for t, D, _ in self.points):
            self.reach_ok_designs_failed.append(tf)
            if self.relaxed:  # the relaxed probes were optimistic here: probe in full from now on
                self.relaxed = False
                self.points.clear()
                self.hi = self.best_tf
        self.lo, self.lo_why = tf, REFUSED_WHY if res.status.startswith(_lp.REFUSED) else "design LP"
        if self.hi is not None and self.grid.same(self.hi, tf):
            self.hi = self.best_tf  # the relaxed reach was optimistic: back to the known design

    def next_action(self) -> tuple[str, float]:
        """The next solve: a design where the answer must be, else a reach just below the prediction."""
        grid, lo, hi = self.grid, self.lo, self.hi
        if hi is not None and grid.converged(lo, hi):
            return ("design", hi)
        model = self.points if len(self.points) >= 2 else self.points + self.coarse
        r = _predict(model, self.target, lo, hi, self.ceiling)
        if hi is not None:
            self.widths.append(hi - lo)
            if len(self.widths) >= 3 and self.widths[-1] > 0.5 * self.widths[-3]:
                r = 0.5 * (lo + hi)  # the model is not converging: bisect
                self.widths.clear()
        a = grid.up(r)
        first = grid.next_above(lo)  # the answer if feasible, everything shorter being infeasible
        if r <= first * (1 + 1e-12):
            return ("design", min(first, hi) if hi is not None else first)
        if hi is not None and a > hi:
            a = hi
        if self.best is not None and grid.same(a, self.best_tf):
            return ("reach", grid.below(a))  # the design there is known
        near = min((abs(t - a) for t, _, _ in self.points + self.coarse), default=math.inf) <= PAIR_WITHIN * a
        bracketed = hi is not None and grid.T is not None  # sample-accurate inside a bracket
        if near or bracketed:  # the design at the prediction is likely the answer
            return ("pair", a)
        return ("reach", grid.below(a))
