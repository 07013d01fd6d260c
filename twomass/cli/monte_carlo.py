"""``twomass monte-carlo``: profiles played on many drawn plants by the batched exact simulator."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from twomass.cli.inputs import check_theta, intent_for_runs, read_params, read_profile_intent, with_overrides
from twomass.cli.options import (
    EXIT_INFEASIBLE,
    EXIT_OK,
    BadInput,
    add_json_option,
    add_plant_error_options,
    add_plant_options,
    plant_errors,
)
from twomass.cli.output import undefined_as_null
from twomass.core import limits
from twomass.core.signals import terminate_as_interrupt

__all__ = ["add", "run", "check_counts", "execute"]

#: The parser's defaults (what a chain's Monte Carlo checks for options it does not apply).
DEFAULTS: dict = {}


def add(sub) -> None:
    """``twomass monte-carlo``: every profile on the same drawn plants."""
    m = sub.add_parser(
        "monte-carlo",
        help="play profiles on many drawn plants (friction scatter as the virtual rig's, plus plant spreads)",
    )
    m.add_argument("--profile", action="append", required=True, metavar="PROFILE.csv",
                   help="a t,u CSV (twomass design --out); repeat for more: every one meets the same plants")
    m.add_argument("--plants", type=int, required=True, metavar="N", help="how many plants to draw")
    add_plant_options(m)
    m.add_argument("--theta", type=float, metavar="RAD",
                   help="target angle of every profile, rad (default: each profile's intent file)")
    add_plant_error_options(m)
    m.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the draws (default 0)")
    m.add_argument("--settle", type=float, default=1.0, metavar="S",
                   help="time simulated after each profile, s (default 1)")
    m.add_argument("--batch", type=int, default=40_000, metavar="N",
                   help="plants simulated together (memory about 1 kB a plant; default 40000, "
                        "10000 for a chain of more than two disks)")
    m.add_argument("--workers", type=int, metavar="N",
                   help="a local Dask cluster of N processes, one batch a task (default: this process)")
    m.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run the batches on")
    m.add_argument("--out", metavar="DIR",
                   help="a new folder: montecarlo.parquet (a row per plant and profile), plants.parquet, montecarlo.json")
    add_json_option(m)
    DEFAULTS.update({a.dest: a.default for a in m._actions if a.dest != "help"})


def run(args) -> int:
    """Check every input, draw, play, report; Ctrl-C keeps the batches done."""
    from twomass.cli.chain import is_chain_file

    if is_chain_file(args.params):  # more than two disks: the batched chain simulator
        from twomass.cli.chain import monte_carlo as chain_monte_carlo

        return chain_monte_carlo(args, DEFAULTS)
    from twomass.scale.montecarlo import monte_carlo

    profiles, params, source, designed_for = _inputs(args)
    variation, spread = _scatter(args)

    def play(tick):
        return monte_carlo(
            profiles, params, plants=args.plants, seed=args.seed, spread=spread, variation=variation,
            settle=args.settle, batch=args.batch, scheduler="local" if args.workers else args.scheduler,
            n_workers=args.workers, progress=tick,
        )

    return execute(args, play, source, designed_for)


def execute(args, play, source: str, designed_for: dict) -> int:
    """The folder, ``play(progress)`` under Ctrl-C and SIGTERM (the batches done are kept), the
    files, the report."""
    out = _new_folder(args.out) if args.out else None
    tick = None if args.json else _ticker()
    with terminate_as_interrupt():  # SIGTERM, like Ctrl-C, stops between batches and keeps them
        result = play(tick)
    result.meta.update({"plant_source": source, "profiles": [str(p) for p in args.profile],
                        "designed_for": designed_for})
    if out is not None:
        _write(out, result)
    _report(args, result, source, out)
    if not result.complete:
        print(f"twomass monte-carlo: interrupted after {result.batches_done} batches; "
              + (f"the plants done are in {out}" if out else "give --out DIR to keep them"), file=sys.stderr)
        return EXIT_INFEASIBLE
    return EXIT_OK


def _inputs(args):
    """The profiles (checked, with their targets), the plant, its source, and what each profile
    was designed for."""
    from twomass.plant.model import Parameters
    from twomass.scale.montecarlo import Profile

    check_counts(args)
    read = [(path, *read_profile_intent(path)) for path in args.profile]
    params, _design, source = read_params(args, default_preset=None)
    if params is None:
        first = next((intent for _, _, _, intent in read if intent is not None), None)
        if first is None:
            raise BadInput("monte-carlo: no plant: no profile has a record of its design (a .json beside it); "
                           "give --preset NAME or --params FILE")
        where = next(path for path, _, _, intent in read if intent is first)
        params, source = with_overrides(args, Parameters.from_dict(first.params),
                                        f"intent of {where} ({first.plant_source})")
    profiles, designed_for = [], {}
    for path, u, T, intent in read:
        limits.check_plant_step(params, T)
        limits.check_samples("--settle", args.settle, (len(u) * T + args.settle) / T)
        theta = args.theta if args.theta is not None else (intent.theta_f if intent is not None else None)
        if args.theta is not None:
            check_theta(args.theta)
            intent_for_runs(intent, args.theta)  # a profile makes the move it was designed for
        if theta is None:
            raise BadInput(f"--profile {path}: no target angle (no intent file beside it); give --theta RAD")
        name = Path(path).stem
        if any(p.name == name for p in profiles):
            name = str(path)
        profiles.append(Profile(name, u, T, float(theta)))
        designed_for[name] = None if intent is None else intent.params
    return profiles, params, source, designed_for


def check_counts(args) -> None:
    """The sizes, seed, settle time, workers and profiles' names, before any work."""
    limits.check_count("--plants", args.plants, limits.MAX_PLANTS)
    limits.check_count("--batch", args.batch, limits.MAX_PLANTS)
    limits.check_count("--seed", args.seed, 2**32 - 1, low=0)
    limits.check_wait("--settle", args.settle, limits.MAX_WAIT)
    if args.workers is not None:
        limits.check_count("--workers", args.workers, 64)
        if args.scheduler:
            raise BadInput("--workers (a local cluster) and --scheduler (yours): give one of them")
    if len(set(args.profile)) != len(args.profile):
        raise BadInput("--profile: a profile is given twice; give each once")


def _scatter(args):
    """The friction scatter (the virtual rig's) with ``--plant-error`` offsets, and the spreads."""
    from twomass.plant.experiments import Variation

    errors = plant_errors(args)
    try:
        variation = Variation(settle=args.settle, **{k: v for k, v in errors.items() if k.endswith("_offset")})
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    spread = {k.removesuffix("_spread"): v for k, v in errors.items() if k.endswith("_spread")}
    for name, v in spread.items():
        if not 0 <= v <= 0.3:
            raise BadInput(f"--plant-spread: {name}={v!r} is outside 0 .. 0.3 (a relative standard deviation)")
    return variation, spread




def _new_folder(out) -> Path:
    path = Path(out)
    if path.exists():
        raise BadInput(f"--out {out} exists: every Monte Carlo writes a new folder (nothing is overwritten)")
    path.mkdir(parents=True)
    return path


def _ticker():
    from twomass.core.progress import Ticker

    return Ticker("monte-carlo plants")


def _write(out: Path, result) -> None:
    """The table, the drawn plants and what they were computed for (JSON beside them)."""
    result.table.to_parquet(out / "montecarlo.parquet", index=False)
    result.plants.to_parquet(out / "plants.parquet", index=False)
    (out / "montecarlo.json").write_text(json.dumps(undefined_as_null(result.to_json()), indent=1))


def _report(args, result, source: str, out) -> None:
    if args.json:
        print(json.dumps(undefined_as_null({**result.to_json(), "out": None if out is None else str(out)}),
                         allow_nan=False))
        return
    spreads = ", ".join(f"{k} {100 * v:g} %" for k, v in result.meta["spread"].items()) or "none"
    offsets = {k: v for k, v in result.meta.get("offset", {}).items() if v}
    fr = result.meta["friction_scatter"]
    warp = f", warp {100 * fr['warp']:g} %" if "warp" in fr else " on every friction disk"
    what = f"chains of {result.meta['n_disks']} disks" if "n_disks" in result.meta else "plants"
    print(f"plant: {source}; {args.plants} {what} drawn (seed {args.seed}): friction scatter fc "
          f"{100 * fr['fc_spread']:g} %, fs {100 * fr['fs_spread']:g} %{warp}; plant spreads: {spreads}"
          + ("; offsets: " + ", ".join(f"{k} {100 * v:+g} %" for k, v in offsets.items()) if offsets else "")
          + f"; {result.seconds:.1f} s")
    print("moves: " + "; ".join(f"{p['name']}: theta_f {p['theta_f']:g} rad, T {p['T']:g} s, tf {p['tf']:.4g} s"
                                for p in result.meta["profiles_played"])
          + f"; each simulated {args.settle:g} s past its tf, in batches of {result.meta['batch']} plants")
    print()
    print(result.to_text())
    if out is not None:
        print(f"the table (a row per plant and profile), the drawn plants and montecarlo.json are in {out}")
