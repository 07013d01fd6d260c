"""``twomass design --params CHAIN.toml``: the least feasible horizon of a chain of n disks.

A plant file in the array form with more than two disks (:mod:`twomass.core.schema.chain`) comes
here from ``twomass design``. It takes the move from the options or the file's ``[design]``
table, ``--robust`` (``k`` = every spring, ``k2``, ``J3``), ``--json`` and ``--out``; any other
design option is refused by name, not ignored (the chain design does not model it yet).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from twomass.cli.inputs import check_writable, given_value, robust_names
from twomass.cli.options import EXIT_INFEASIBLE, EXIT_OK, BadInput

__all__ = ["is_chain_file", "run"]

#: The design options a chain design applies.
APPLIED = {"params", "theta", "umax", "T", "robust", "json", "out", "command", "func", "plant_source"}


def is_chain_file(path) -> bool:
    """A plant file in the array form with more than two disks (two disks read as the two-mass plant)."""
    from twomass.core.schema.base import read_toml
    from twomass.core.schema.chain import is_chain

    if not path:
        return False
    data = read_toml(path, "params file")
    return is_chain(data) and len(data["J"]) > 2


def run(args, defaults: dict) -> int:
    """Design for the chain of ``args.params``: refuse what does not apply, search, report, write."""
    _refuse_unapplied(args, defaults)
    problem, T, name = _problem(args)
    if args.out:
        check_writable(args.out)
    from twomass.design.chain import min_time_chain

    design = min_time_chain(problem, T)
    out = design.to_json() | {"plant_file": str(args.params), "plant_name": name}
    if args.json:
        print(json.dumps(out))
    elif design.feasible:
        _print_text(design, name)
    if not design.feasible:
        print(f"twomass design: no design: {design.certificate()}", file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.out:
        _write(args.out, design, out)
    return EXIT_OK


def _refuse_unapplied(args, defaults: dict) -> None:
    given = [key for key, value in vars(args).items() if key in defaults and key not in APPLIED and value != defaults[key]]
    if given:
        option = "--" + given[0].replace("_", "-")
        raise BadInput(f"{option} is not applied to a chain of disks yet (it applies to the two-mass plant); "
                       "a chain design takes --theta, --umax, --T, --robust, --json and --out")


def _problem(args):
    """The :class:`~twomass.design.chain.ChainProblem` of the options and the file's ``[design]``."""
    from twomass.design.chain import ChainProblem
    from twomass.plant.chain import read_chain

    try:
        chain, design, name = read_chain(args.params)
        if "T" not in design and "hardware_period" in design:  # the rig's period is the step
            design = {**design, "T": design["hardware_period"]}
        source = f"file {args.params}"
        theta_f = given_value(args, "--theta", "theta", design, "theta_f", source, "RAD")
        umax = given_value(args, "--umax", "umax", design, "umax", source, "NM")
        T = given_value(args, "--T", "T", design, "T", source, "S")
        problem = ChainProblem(chain, theta_f, umax, robust=robust_names(args.robust))
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return problem, T, name


def _print_text(design, name: str) -> None:
    from twomass.core.quantity import fmt

    pr, check = design.problem, design.check()
    robust = f"robust to {', '.join(pr.robust)}" if pr.robust else "nominal"
    print(f"{robust} design for {name} ({pr.chain.describe()}): tf = {fmt(design.tf, 's')} "
          f"(N = {design.N}, T = {fmt(design.T * 1e3, 'ms')}), peak torque {fmt(max(design.u), 'N·m')}; "
          f"{len(design.trials)} LP solves in {fmt(sum(t.seconds for t in design.trials), 's', 3)}")
    print(f"certificate: {design.certificate()}")
    print(f"check (plain recursion, apart from the LP): every disk ends {fmt(check['final_error'], '', 2)} of θf "
          f"from rest at θf; least ω₁ inside the move {fmt(check['omega1_min'], 'rad/s', 3)} (disk 1 never stops)")
    print(f"designed for: θf {fmt(pr.theta_f, 'rad')}, Umax {fmt(pr.umax, 'N·m')}, T {fmt(design.T, 's')}, "
          f"plant {name}, {robust}")


def _write(path, design, record: dict) -> None:
    """The profile (``t, u`` CSV, as every profile) and its chain design record beside it."""
    import numpy as np

    path = Path(path)
    t = np.arange(len(design.u)) * design.T
    lines = ["t,u"] + [f"{float(ti)!r},{float(ui)!r}" for ti, ui in zip(t, design.u, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    record_path = path.with_suffix(".chain.json")
    record_path.write_text(json.dumps(record, indent=1))
    print(f"twomass design: wrote {path} (t, u) and {record_path} (the chain design it was computed for)",
          file=sys.stderr)
