"""Close the loop: design, run, learn the plant from the runs, design for what was learned, run again.

:func:`run_loop` chains named steps per round, on any rig (the virtual one, or
a real one through :func:`twomass.rig.open_rig`):

1. **design** — round 1 for the starting plant (nominal minimum time); every
   later round for the plant learned so far, sized for its spread
   (:func:`twomass.identification.runfit.spread_ranges`: minimax and/or friction
   band), with the spring torque capped at what the last round's design puts on
   the learned plant (:func:`spring_cap`: the redesign loads the shaft no more);
2. **run** — ``repeat`` runs of the design, and ``repeat`` break-away ramps
   (:func:`twomass.identification.runfit.breakaway_profile`, for ``fs``), each a run set;
3. **learn** — :func:`twomass.identification.runfit.learn` from every set of every round so
   far (one plant), written as ``plant_rN.toml``;
4. **measure** — the round's maneuver runs: final error of inertia 1,
   residual vibration of inertia 2, peak spring torque, stops before ``tf``.

Every round's sets, fits and designs are kept under ``out`` (new folders; a
folder that exists is refused). :class:`LoopResult` holds the rounds, prints
the comparison table and plots itself.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twomass.plant.model import Parameters

__all__ = ["Round", "LoopResult", "run_loop", "round_metrics", "spring_cap"]


@dataclass
class Round:
    """One round: what was designed, where its runs are, what was learned and how the runs went."""

    index: int
    design_kind: str
    tf: float
    maneuver: Path
    ramp: Path
    plant_file: Path
    learned: object  # LearnedPlant
    metrics: dict
    for_spread: dict | None = None
    u: np.ndarray | None = None  # the round's design, N·m per sample
    spring_torque_max: float | None = None  # its spring torque cap, N·m (None: round 1, no cap)
    ablation: list = field(default_factory=list)  # what each step of the redesign buys (ablation_rows)
    against_first: object = None  # Changes: this round's kept design against round 1's, paired runs


@dataclass
class LoopResult:
    """The rounds of :func:`run_loop`, with the comparison table (:meth:`table`) and its figure."""

    rounds: list = field(default_factory=list)
    theta_f: float = math.nan
    out: Path | None = None

    def table(self) -> str:
        """Markdown: one row per round (median absolute final error, its IQR and range, residual, peak spring torque, stops)."""
        head = (
            "| round | design | tf (s) | median abs. final error (% of theta_f) | final-error IQR (%) | "
            "final-error range (%) | median residual vibration, inertia 2 (mrad p-p) | peak spring torque (mN·m) | "
            "runs with a stop before tf |"
        )
        rows = [head, "|" + "---|" * 9]
        for r in self.rounds:
            m = r.metrics
            rows.append(
                f"| {r.index} | {r.design_kind} | {r.tf:.4g} | {m['median_abs_error_pct']:.3g} | {m['error_iqr_pct']:.3g} | "
                f"{m['error_min_pct']:+.3g} … {m['error_max_pct']:+.3g} | {1e3 * m['median_residual_rad']:.3g} | "
                f"{1e3 * m['peak_spring_torque']:.3g} | {m['runs_stopped']} of {m['runs']} |"
            )
        return "\n".join(rows)

    def ablation_table(self) -> str:
        """Markdown: each later round's redesign taken apart, every step played on round 1's draws
        (common random numbers) and compared with round 1 pair by pair: (a) the nominal design for
        the identified plant, (b) the same with the friction band, (c) the design the loop kept (with
        the spring torque cap, and the minimax ranges when any). Empty when none was played."""
        rows = []
        for r in self.rounds:
            for a in r.ablation:
                rows.append(
                    f"| {r.index} | {a['step']} | {a['kind']} | {a['tf']:.4g} | {a['error_change']} | "
                    f"{a['error_verdict']} | {a['residual_change']} | {a['residual_verdict']} | "
                    f"{a['peak_spring_torque_mNm']:.3g} | {a['against_cap']} |"
                )
        if not rows:
            return ""
        head = (
            "| round | step | design | tf (s) | median abs. final error change against round 1 (% of theta_f, 95 %) | "
            "verdict | median residual change (rad, 95 %) | verdict | peak spring torque (mN·m) | against the cap |"
        )
        why = (
            "\n\nThe loop keeps (c): the design for the learned spread, the friction band sized from the "
            "runs' friction scatter and the spring torque capped at what round 1's design puts on the "
            "learned plant; (a) and (b) show what the identified plant and the band buy on their own. "
            "The cap holds on the learned model at the samples; the last column is the runs' peak "
            "against it."
        )
        return "\n".join([head, "|" + "---|" * 10, *rows]) + why

    def comparison_table(self) -> str:
        """Markdown: every later round's kept design against round 1's, every measure with its
        change, interval and verdict from one procedure (:mod:`twomass.analysis.inference`), and
        Holm's adjustment across the measures. Made whether or not the ablation was played."""
        parts = []
        for r in self.rounds:
            if r.against_first is not None:
                parts.append(f"**Round {r.index} against round 1**\n\n{r.against_first.to_markdown()}")
        return "\n\n".join(parts)

    def to_dict(self) -> dict:
        return {
            "theta_f": self.theta_f,
            "rounds": [
                {
                    "round": r.index,
                    "design": r.design_kind,
                    "tf": r.tf,
                    "maneuver": str(r.maneuver),
                    "ramp": str(r.ramp),
                    "plant_file": str(r.plant_file),
                    "learned": r.learned.to_dict(),
                    "metrics": r.metrics,
                    "for_spread": r.for_spread,
                    "spring_torque_max": r.spring_torque_max,
                    "ablation": r.ablation,
                    "against_round_1": None if r.against_first is None else r.against_first.to_json(),
                }
                for r in self.rounds
            ],
        }

    def plot(self, truth: Parameters | None = None, ax=None):
        """Each round's final errors as a box, and the learned parameters against ``truth`` when known."""
        from twomass.analysis.plots import plot_loop

        return plot_loop(self, truth=truth, ax=ax)


def round_metrics(runset, theta_f: float, k: float) -> dict:
    """How one round's runs went: final error (% of ``theta_f``), residual (rad p-p), spring torque (N·m), stops.

    The summary figures come with every complete run's own final error of
    inertia 1 (``errors1_pct``, %) and residual of inertia 2 (``residuals_rad``,
    rad peak to peak), in run order, for the boxes of :func:`twomass.analysis.plots.plot_loop`.

    ``k`` (N·m/rad) turns the measured deflection into spring torque: give the
    same (learned) stiffness for every round so the rounds compare.
    """
    from twomass.identification.runfit import run_data
    from twomass.storage.runs import measure

    runs = runset.complete_runs
    if not runs:
        raise ValueError(f"run set {runset.path} has no complete run")
    measured = [measure(r, theta_f, runset.tf, k, runset.counts_per_rev or 0) for r in runs]
    err = np.array([m["error1_pct"] for m in measured])
    res = np.array([m["theta2_p2p"] for m in measured])
    peak = max(float(np.max(np.abs(k * (r.theta1 - r.theta2)))) for r in runs)
    stopped = 0
    for rd in run_data([runset], skip_incomplete=True):  # the complete runs, as above
        before = [s for s in rd.segments if s.kind == "stuck" and s.first * rd.T < runset.tf - 2 * rd.T]
        stopped += bool(before)
    q1, q3 = np.percentile(err, [25, 75])
    return {
        "runs": len(runs),
        "median_abs_error_pct": float(np.median(np.abs(err))),
        "error_iqr_pct": float(q3 - q1),
        "error_min_pct": float(err.min()),
        "error_max_pct": float(err.max()),
        "median_residual_rad": float(np.median(res)),
        "peak_spring_torque": peak,
        "runs_stopped": int(stopped),
        "errors1_pct": [float(e) for e in err],
        "residuals_rad": [float(v) for v in res],
    }


def spring_cap(problem, previous_u, T: float) -> float:
    """The redesign's spring torque cap, N·m: the peak ``|k (theta1 - theta2)|`` at the samples
    that the last round's design ``previous_u`` (N·m per sample of ``T`` s) puts on the plant of
    ``problem`` (a :class:`~twomass.design.lp.DesignProblem`;
    :func:`twomass.design.search.sampled_spring_torque`)."""
    from twomass.design.search import sampled_spring_torque

    return float(np.abs(sampled_spring_torque(problem, previous_u, T)).max())


def _design(
    plant: Parameters, plant_file: Path | None, theta_f: float, umax: float, T: float, previous_u=None
):
    """Round 1: the nominal design of ``plant``; later rounds: the design for the learned spread,
    its spring torque capped at :func:`spring_cap` of ``previous_u`` when given.

    Returns ``(design, kind, for_spread note, the DesignProblem designed)``.
    """
    from twomass.design.lp import DesignProblem
    from twomass.design.minimax import min_time_minimax
    from twomass.design.search import min_time
    from twomass.identification.runfit import spread_ranges

    problem = DesignProblem(plant, theta_f=theta_f, umax=umax)
    if plant_file is None:
        return min_time(problem, T=T), "nominal", None, problem
    note = spread_ranges(plant_file)
    band = note["friction_range"]
    if band > 0:
        problem = problem.replace(friction_range=band)
    parts = [f"friction band ±{100 * band:.3g} %"] if band > 0 else []
    if previous_u is not None:
        problem = problem.replace(spring_torque_max=spring_cap(problem, previous_u, T))
        parts.append(f"spring torque ≤ {1e3 * problem.spring_torque_max:.3g} mN·m")
    if note["robust_range"]:
        res = min_time_minimax(problem, T, note["robust_range"])
        ranges = ", ".join(f"{k} ±{100 * r:g} %" for k, r in note["robust_range"].items())
        return res, ", ".join([f"minimax {ranges}", *parts]), note, problem
    return min_time(problem, T=T), ", ".join(parts or ["nominal"]), note, problem


def run_loop(
    session,
    start: Parameters,
    *,
    theta_f: float,
    umax: float,
    T: float,
    out,
    rounds: int = 2,
    repeat: int = 25,
    pause: float = 0.5,
    settle: float = 1.0,
    plant_source: str = "given",
    progress=None,
    ablation: bool = True,
    resume: bool = False,
    on_start=None,
    feedback=None,
) -> LoopResult:
    """Design → runs → identify → redesign → runs, ``rounds`` times, on ``session``'s rig.

    Parameters
    ----------
    session : twomass.rig.session.RigSession
        The rig (virtual or real; the runs go through its serial driver).
    start : Parameters
        The plant round 1 designs for.
    theta_f, umax, T : float
        The move (rad), the torque limit (N·m) and the rig's period (s): the user's, no defaults.
    out : path-like
        A new folder for every round's sets, fits and designs (refused if it exists).
    rounds, repeat : int
        Rounds, and runs per design (and per ramp set).
    pause, settle : float
        Rest before and recording after each run, s.
    plant_source : str
        What ``start`` is, for the designs' records of intent (e.g. ``"preset table1"``).
    progress : callable, optional
        ``progress(message)`` at each step.
    ablation : bool
        From round 2 on, also play (a) the nominal design for the identified plant and (b) the same
        with the friction band, ``repeat`` runs each on the same draws as round 1, and compare each
        step with round 1 pair by pair (:meth:`LoopResult.ablation_table`). Identification uses
        the kept design's runs only.
    resume : bool
        ``out`` holds a loop that was stopped (killed, a lost link): every set that already has
        ``repeat`` complete runs is used as it is, a set with fewer gets the runs it lacks appended
        (an interrupted run stays, marked incomplete; nothing is replaced), and the rounds are
        designed and learned again from the same runs, so the designs are the ones the loop was
        playing (a set refuses runs of another profile).
    on_start : callable, optional
        ``on_start(out)`` once the folder is there, before the first run (the command writes
        what it was started with there, for ``--resume``).
    feedback : twomass.design.feedback.FeedbackLaw, optional
        Play every maneuver (the kept designs and the ablation's) with this law beside the profile,
        tracking each design's predicted trajectory on the plant it was designed for; the ramps
        are played open loop. Each set records the law (``feedback``).
    """
    from twomass.storage.runs import undefined_as_null

    if resume:
        out = Path(out)
        if not out.is_dir():
            raise ValueError(f"run_loop: resume: {out} is not a loop's folder")
        _checked_out(out / ".resume-check", theta_f=theta_f, umax=umax, T=T, rounds=rounds, repeat=repeat)
    else:
        out = _checked_out(out, theta_f=theta_f, umax=umax, T=T, rounds=rounds, repeat=repeat)
        out.mkdir(parents=True)
        if on_start is not None:
            on_start(out)
    say = progress or (lambda msg: None)
    result = LoopResult(theta_f=theta_f, out=out)
    plant, plant_file, sets = start, None, []
    move = (theta_f, umax, T)
    common = dict(
        config=session.config, repeat=repeat, pause=pause, settle=settle, existing="append" if resume else "refuse"
    )
    if feedback is not None:
        common["feedback"] = feedback
    for i in range(1, rounds + 1):
        here = out / f"round_{i}"
        previous_u = result.rounds[-1].u if result.rounds else None
        rnd = _round(session, i, here, plant, plant_file, sets, move, common, plant_source, say, previous_u)
        if ablation and i > 1:
            rnd.ablation = _ablation(session, rnd, plant, move, common, say, result.rounds[0].maneuver)
        result.rounds.append(rnd)
        plant_file = rnd.plant_file
        plant = rnd.learned.params
    k = plant.k  # the last learned stiffness, for every round's spring torque
    for r, s in zip(result.rounds, sets[::2], strict=True):
        r.metrics = round_metrics(s, theta_f, k)
    _compare_with_first(result.rounds, theta_f, k)
    (out / "loop.json").write_text(json.dumps(undefined_as_null(result.to_dict()), indent=1))
    tables = (result.table(), result.comparison_table(), result.ablation_table())
    (out / "loop.md").write_text("\n\n".join(t for t in tables if t) + "\n")
    return result


def _compare_with_first(rounds: list, theta_f: float, k: float) -> None:
    """Each later round's kept design against round 1's on their paired runs (``against_first``),
    spring torques at one stiffness ``k`` (N·m/rad) for both."""
    from twomass.analysis.paired import changes
    from twomass.storage.runs import load

    if len(rounds) < 2:
        return
    first = load(rounds[0].maneuver).only_complete()
    for r in rounds[1:]:
        r.against_first = changes(first, load(r.maneuver).only_complete(), theta_f, k=k)


def _play(session, u, T: float, folder: Path, common: dict, **kw):
    """``common["repeat"]`` complete runs of ``u`` in ``folder``: on a resumed loop, only the runs
    the set still lacks are played (appended after its last; nothing is replaced)."""
    from twomass.rig.runner import run_experiment
    from twomass.storage.runs import load

    done = 0
    if common["existing"] == "append" and (folder / "runset.json").is_file():
        done = len(load(folder).complete_runs)
    left = common["repeat"] - done
    if left <= 0:
        return load(folder)
    common = dict(common)
    law, plant = common.pop("feedback", None), kw.pop("design_plant", None)
    if law is not None and plant is not None:  # a maneuver: the law tracks its design's prediction
        kw.update(_with_law(law, plant, u, T, common["settle"], kw))
    return run_experiment(session.rig, u, T, folder, **{**common, "repeat": left}, **kw)


def _with_law(law, plant: Parameters, u, T: float, settle: float, kw: dict) -> dict:
    """``run_experiment``'s ``controller`` for ``u`` with ``law`` (the reference: the design's
    prediction on ``plant``), and the set's record of the law."""
    import math

    from twomass.design.closed_loop import Tracker, law_record, reference

    theta_f = kw["extra_meta"]["intent"]["theta_f"]
    x_star = reference(plant, u, T, theta_f, len(u) + math.ceil((law.settle + settle) / T))
    extra = {**kw.get("extra_meta", {}), "feedback": law_record(law)}
    return {"controller": lambda: Tracker(law, u, x_star), "extra_meta": extra}


def _ablation(session, rnd, plant, move, common, say, first) -> list[dict]:
    """Round ``rnd``'s redesign step by step on round 1's draws: (a) nominal for the identified
    ``plant``, (b) + the friction band, (c) the kept design; each against round 1 (``first``)."""
    from twomass.design.intent import Intent
    from twomass.design.lp import DesignProblem
    from twomass.design.search import min_time
    from twomass.storage.runs import load

    theta_f, umax, T = move
    band = (rnd.for_spread or {}).get("friction_range", 0.0)
    nominal = DesignProblem(plant, theta_f=theta_f, umax=umax)
    steps = [("(a)", "nominal for the identified plant", nominal)]
    if band > 0:
        steps.append(("(b)", f"(a) + friction band ±{100 * band:.3g} %", nominal.replace(friction_range=band)))
    played = []
    for step, kind, problem in steps:
        d = min_time(problem, T=T)
        if not d.feasible:
            say(f"round {rnd.index}, ablation {step}: no design ({d.reason})")
            continue
        say(f"round {rnd.index}, ablation {step}: {kind}, tf = {d.tf:.4g} s; {common['repeat']} runs")
        folder = rnd.maneuver.parent / f"ablation_{step.strip('()')}"
        intent = Intent.of(problem, T, _source_of(rnd.plant_file), kind).to_dict()
        rs = _play(
            session, d.u, T, folder, common, params=plant.as_dict(), name=f"round {rnd.index} {step}: {kind}",
            extra_meta={"design_tf": d.tf, "design_kind": kind, "intent": intent}, design_plant=plant,
        )
        played.append((step, kind, d.tf, rs))
    played.append(("(c)", f"kept: {rnd.design_kind}", rnd.tf, load(rnd.maneuver)))
    base = load(first).only_complete()
    return [_ablation_row(step, kind, tf, rs.only_complete(), base, rnd, theta_f) for step, kind, tf, rs in played]


def _ablation_row(step, kind, tf, rs, base, rnd, theta_f: float) -> dict:
    """One step against round 1: the paired changes of |final error| and residual, the peak spring
    torque of its runs and how far above the kept design's cap it is."""
    from twomass.analysis.paired import changes, run_measures

    k = float(rs.meta["params"]["k"])  # the identified plant's, for both sets (its cap is on it)
    c = changes(base, rs, theta_f, k=k)
    by = {r.measure: r for r in c.rows}
    err, res = by["|final error| of inertia 1 (median)"], by["residual vibration, theta2 p-p (median)"]
    peak = max(m["peak_spring"] for m in run_measures(rs, theta_f, k).values())
    cap = rnd.spring_torque_max
    return {
        "step": step,
        "kind": kind,
        "tf": float(tf),
        "set": str(rs.path),
        "paired": c.paired,
        "error_change": f"{err.change:+.3g} ({err.low:+.3g} … {err.high:+.3g})",
        "error_verdict": err.verdict,
        "residual_change": f"{res.change:+.3g} ({res.low:+.3g} … {res.high:+.3g})",
        "residual_verdict": res.verdict,
        "peak_spring_torque_mNm": 1e3 * peak,
        "against_cap": "no cap" if cap is None else f"{100 * (peak / cap - 1):+.1f} %",
        "changes": c.to_json(),
    }


def _checked_out(out, *, theta_f, umax, T, rounds, repeat) -> Path:
    """The loop's new folder, after every number is checked (nothing is created before)."""
    for name, v in (("theta_f", theta_f), ("umax", umax), ("T", T)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v == 0:
            raise ValueError(f"run_loop: {name} must be a finite non-zero number, got {v!r}")
    for name, v in (("rounds", rounds), ("repeat", repeat)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100:
            raise ValueError(f"run_loop: {name} must be an integer 1..100, got {v!r}")
    out = Path(out)
    if out.exists():
        raise ValueError(
            f"run_loop: {out} exists; every loop writes a new folder (runs are never overwritten)"
        )
    return out


def _round(
    session,
    i: int,
    here: Path,
    plant,
    plant_file,
    sets: list,
    move,
    common: dict,
    plant_source,
    say,
    previous_u,
):
    """Round ``i``: design for ``plant``, run it and the break-away ramps, learn from every set so far.

    ``sets`` (every run set of the loop so far) grows by this round's two; ``previous_u`` is the
    last round's design (None in round 1).
    """
    from twomass.design.intent import Intent
    from twomass.identification import runfit

    theta_f, umax, T = move
    repeat = common["repeat"]
    design, kind, note, problem = _design(plant, plant_file, theta_f, umax, T, previous_u)
    if not design.feasible:
        raise RuntimeError(f"round {i}: no {kind} design ({getattr(design, 'status', 'infeasible')})")
    source = plant_source if plant_file is None else _source_of(plant_file)
    say(f"round {i}: {kind} design, tf = {design.tf:.4g} s; {repeat} runs")
    meta = {
        "design_tf": design.tf,
        "design_kind": kind,
        "intent": Intent.of(problem, T, source, kind).to_dict(),
    }
    man = _play(
        session, design.u, T, here / "maneuver", common, params=plant.as_dict(), name=f"round {i}: {kind}",
        extra_meta=meta, design_plant=plant,
    )
    say(f"round {i}: {repeat} break-away ramps")
    ramp = _play(
        session, runfit.breakaway_for(plant, T, umax), T, here / "ramp", common,
        params=plant.as_dict(), name=f"round {i}: break-away ramp", extra_meta={"profile_kind": "breakaway_ramp"},
    )
    sets += [man, ramp]
    say(f"round {i}: identify from {len(sets)} run sets")
    learned = runfit.learn(sets, start=plant, skip_incomplete=True)  # a run a kill or a lost link cut short is kept, not used
    learned.to_toml(here / "plant.toml")
    (here / "design.json").write_text(
        json.dumps(
            {
                "kind": kind,
                "tf": design.tf,
                "T": T,
                "for_spread": note,
                "spring_torque_max": problem.spring_torque_max,
                "spring_torque_max_why": None
                if problem.spring_torque_max is None
                else "the peak spring torque at the samples of the last round's design on this round's plant",
            },
            indent=1,
        )
    )
    cap = problem.spring_torque_max
    return Round(
        i, kind, float(design.tf), man.path, ramp.path, here / "plant.toml", learned, {}, note, design.u, cap
    )


def _source_of(plant_file: Path) -> str:
    """A round's learned plant as a source, ``file LOOP/round_1/plant.toml``: named from the loop's
    folder, so that the same loop reads the same from any working folder (a resume from elsewhere)."""
    p = Path(plant_file).resolve()
    return f"file {p.parents[1].name}/{p.parent.name}/{p.name}"
