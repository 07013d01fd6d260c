"""Close the loop on a chain: design, run, learn every J and k from the runs, design for what was
learned, run again (``twomass loop --params CHAIN.toml``).

:func:`run_chain_loop` chains named steps per round, on any rig with one encoder per disk (the
virtual one, or a real one through :func:`twomass.rig.open_rig`):

1. **design** — the chain's least horizon (:func:`twomass.design.chain.min_time_chain`, proved
   where it can be): round 1 for the plant file's chain, every later round for the chain learned so
   far;
2. **run** — ``repeat`` runs of the design, a run set (``round_N``; one encoder per disk, never
   overwritten; on a virtual rig run i of every round meets the same friction draw, so rounds are
   compared on common draws);
3. **learn** — :func:`twomass.identification.chain_fit.identify_chain` from every set so far (one
   chain): every J and k with 95 % intervals over runs, disk 1's fc; written as ``chain_rN.toml``
   (fs, c and b stay the file's: the maneuvers do not identify them);
4. **measure** — the round's runs (:func:`twomass.analysis.chain_runs.summarize_chain_set`), and
   the last round against the first on the same draws (:func:`twomass.analysis.paired.changes`:
   every disk's final error, the last disk's residual, every spring; intervals and Holm's verdicts).

The two-mass loop's redesign for the learned spread (minimax, friction band), its spring cap, its
ablation and ``--resume`` are not built for chains.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from twomass.plant.chain import Chain

__all__ = ["ChainRound", "ChainLoopResult", "run_chain_loop"]


@dataclass
class ChainRound:
    """One round: the chain it designed for, the design, its runs, what was learned, how the runs went."""

    index: int
    designed_for: Chain
    tf: float
    N: int
    certificate: str
    runs: Path
    plant_file: Path
    fit: object  # ChainFit
    learned: Chain
    summary: object  # ChainSetSummary


@dataclass
class ChainLoopResult:
    """The rounds of :func:`run_chain_loop` and the last round against the first."""

    theta_f: float
    T: float
    rounds: list = field(default_factory=list)
    against_first: object = None  # Changes: the last round's runs against the first's, paired
    truth: Chain | None = None  # a virtual rig's hidden chain, for the reader (never used by the loop)

    def table(self) -> str:
        """Per round: the springs designed for, tf, every disk's median final error (% of θf) and the
        last disk's median residual with its 95 % interval, and disk 1's reversals."""
        from twomass.core.quantity import fmt

        rows = ["| round | designed for (k, N·m/rad) | tf | median final error, disk 1 … n (% of θf) | "
                "median residual of the last disk, p-p | runs with disk 1 reversed |", "|---|---|---|---|---|---|"]
        for r in self.rounds:
            s = r.summary
            errors = ", ".join(f"{e.estimate:+.3g}" for e in s.errors)
            k = ", ".join(f"{v:.4g}" for v in r.designed_for.k)
            rows.append(f"| {r.index} | {k} | {fmt(r.tf, 's')} | {errors} | {fmt(s.residual.estimate, 'rad', 3)} "
                        f"[{fmt(s.residual.low, 'rad', 3)}, {fmt(s.residual.high, 'rad', 3)}] | "
                        f"{s.reversed_runs} of {s.runs} |")
        return "\n".join(rows)

    def to_json(self) -> dict:
        return {
            "theta_f": self.theta_f, "T": self.T, "n_disks": self.rounds[0].designed_for.n if self.rounds else None,
            "rounds": [{"round": r.index, "designed_for": r.designed_for.arrays(), "tf": r.tf, "N": r.N,
                        "certificate": r.certificate, "runs": str(r.runs), "plant_file": str(r.plant_file),
                        "fit": r.fit.to_json(), "summary": r.summary.to_json()} for r in self.rounds],
            "last_against_first": None if self.against_first is None else self.against_first.to_json(),
            "truth": None if self.truth is None else self.truth.arrays(),
        }


def run_chain_loop(
    session,
    start: Chain,
    *,
    theta_f: float,
    umax: float,
    T: float,
    rounds: int,
    repeat: int,
    out,
    pause: float = 0.5,
    settle: float = 1.0,
    say=print,
    truth: Chain | None = None,
) -> ChainLoopResult:
    """The rounds on ``session``'s rig (:class:`twomass.rig.session.RigSession`, one encoder per
    disk), starting from the chain ``start``, for the move ``theta_f`` (rad) at ``umax`` (N·m) and
    step ``T`` (s). Every round's set and fit go to the new folder ``out``.

    Raises
    ------
    ValueError
        A folder that exists, fewer than one round or two runs a round, or a round with no design.
    """
    from twomass.analysis.paired import changes

    out = _checked_out(out, rounds, repeat)
    result = ChainLoopResult(theta_f, T, truth=truth)
    plant, sets = start, []
    for index in range(1, rounds + 1):
        rnd = _round(session, index, plant, start, sets, theta_f=theta_f, umax=umax, T=T, repeat=repeat, out=out,
                     pause=pause, settle=settle)
        result.rounds.append(rnd)
        say(f"round {index}: tf {rnd.tf:.4g} s designed for k {', '.join(f'{v:.4g}' for v in plant.k)} N·m/rad; "
            f"learned k {', '.join(f'{v:.4g}' for v in rnd.learned.k)} N·m/rad -> {rnd.plant_file.name}")
        plant = rnd.learned
    if rounds > 1:
        result.against_first = changes(sets[0], sets[-1], theta_f)
    from twomass.storage.runs import undefined_as_null

    (out / "loop.json").write_text(json.dumps(undefined_as_null(result.to_json()), indent=1, allow_nan=False))
    return result


def _checked_out(out, rounds: int, repeat: int) -> Path:
    out = Path(out)
    if out.exists():
        raise ValueError(f"{out} exists: every loop writes a new folder (nothing is overwritten)")
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be a positive integer, got {rounds!r}")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 2:
        raise ValueError(f"repeat must be at least 2 runs (the fit's intervals are over runs), got {repeat!r}")
    out.mkdir(parents=True)
    return out


def _round(session, index: int, plant: Chain, start: Chain, sets: list, *, theta_f, umax, T, repeat, out, pause,
           settle) -> ChainRound:
    """Design for ``plant``, run, learn from every set so far, measure."""
    from twomass.analysis.chain_runs import summarize_chain_set
    from twomass.design.chain import ChainProblem, min_time_chain
    from twomass.identification.chain_fit import identify_chain
    from twomass.plant.chain_experiments import chain_params
    from twomass.rig.runner import run_experiment

    design = min_time_chain(ChainProblem(plant, theta_f, umax), T)
    if not design.feasible:
        raise ValueError(f"round {index}: no design for the chain learned so far: {design.certificate()}")
    folder = out / f"round_{index}"
    rs = run_experiment(session.rig, design.u, T, folder, config=session.config, repeat=repeat, pause=pause,
                        settle=settle, params=chain_params(start), name=f"round {index}", existing="refuse",
                        extra_meta={"n_disks": start.n, "chain": start.arrays(), "theta_f": theta_f,
                                    "design": {"theta_f": theta_f, "umax": umax, "T": T, "robust": [],
                                               "tf": design.tf, "designed_for": plant.arrays(), "round": index}})
    sets.append(rs)
    fit = identify_chain(sets)
    learned = fit.chain(start)
    plant_file = out / f"chain_r{index}.toml"
    plant_file.write_text(fit.plant_file(start, sets, how=f"twomass loop (round {index})"))
    return ChainRound(index, plant, design.tf, design.N, design.certificate(), folder, plant_file, fit, learned,
                      summarize_chain_set(rs, theta_f))


