"""``twomass feedback``: design the tracking law played beside a profile (:mod:`twomass.design.feedback`),
print its closed-loop poles and margins on the nominal plant, at k ±30 % and with one extra sample of
delay, and write it; a law that fails them is refused with its numbers."""

from __future__ import annotations

import json
import sys

from twomass.cli.inputs import check_move, check_writable, given_value, read_params
from twomass.cli.options import (
    EXIT_OK,
    BadInput,
    add_json_option,
    add_plant_options,
    step_seconds,
)
from twomass.core import limits

__all__ = ["add", "run"]


def add(sub) -> None:
    f = sub.add_parser("feedback", help="design the feedback law played beside a profile (LQR or PID, with observer)")
    add_plant_options(f)
    f.add_argument("--umax", type=float, metavar="NM",
                   help="the motor's torque range is -umax .. umax, N·m (default: [design] umax)")
    f.add_argument("--T", type=step_seconds, metavar="S",
                   help="the rig's sample period, s (default: [design] hardware_period, else T)")
    f.add_argument("--weights", metavar="NAME=V[,...]",
                   help="LQR and observer weights: angle, velocity, integral, torque, angle_scale (rad), "
                   "observer (defaults in twomass.design.feedback.Weights)")
    f.add_argument("--pid", metavar="KP,KI,KD",
                   help="a PID law on inertia 1 in place of the LQR: kp N·m/rad, ki N·m/(rad·s), kd N·m·s/rad "
                   "(kd on the observer's velocity estimate), or 'auto': the fastest on a grid around the LQR's "
                   "gains that keeps the margins; checked like any law")
    f.add_argument("--settle", type=float, metavar="S", default=None,
                   help="hold the target this long after the move, then off (zero torque); default 1 s")
    f.add_argument("--out", metavar="LAW.toml", help="write the law (TOML); refused if the law fails its checks")
    add_json_option(f)


def run(args) -> int:
    from twomass.cli.chain import feedback as chain_feedback
    from twomass.cli.chain import is_chain_file
    from twomass.design.feedback import assess, check

    if is_chain_file(args.params):  # more than two disks: the chain's law
        return chain_feedback(args)
    params, defaults, source = read_params(args)
    umax = given_value(args, "--umax", "umax", defaults, "umax", source, "NM")
    if args.T is None and "hardware_period" in defaults:
        args.T = defaults["hardware_period"]
    T = given_value(args, "--T", "T", defaults, "T", source, "S")
    check_move("feedback", params, defaults.get("theta_f"), umax, T)
    if args.settle is not None:
        limits.check_wait("--settle", args.settle)
    if args.out:
        from pathlib import Path

        check_writable(args.out)
        if Path(args.out).exists():
            raise BadInput(f"--out {args.out} exists: a law is never written over another file")
    try:
        law = _law(args, params, T, umax, source)
        figures = assess(law)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.json:
        from dataclasses import asdict

        print(json.dumps({"T": law.T, "umax": law.umax, "settle": law.settle, "plant_source": source,
                          "form": "pid" if law.pid is not None else "lqr",
                          **({"pid": list(law.pid)} if law.pid is not None else {}),
                          "K": law.K.tolist(), "weights": asdict(law.weights), **figures}))
    else:
        print(_text(law, figures))
    try:
        check(law)
    except ValueError as exc:
        print(f"twomass feedback: {exc}", file=sys.stderr)
        return 1
    if args.out:
        _write(args.out, law.to_toml())
        if not args.json:
            print(f"law written to {args.out}")
    return EXIT_OK


def _law(args, params, T: float, umax: float, source: str):
    """The LQR law for ``--weights``, or with ``--pid`` the PID law (which takes only the observer weight)."""
    from twomass.design.feedback import Weights, design_law, pid_law

    weights = Weights.parse(args.weights) if args.weights else Weights()
    settle = 1.0 if args.settle is None else args.settle
    if args.pid is None:
        return design_law(params, T, umax, weights, settle=settle, source=source)
    others = sorted(k.partition("=")[0].strip() for k in args.weights.split(",")) if args.weights else []
    if set(others) - {"observer"}:
        raise ValueError(f"--weights {args.weights}: with --pid only the observer weight applies (got {others})")
    from twomass.design.feedback import _pid_gains, tune_pid

    if args.pid == "auto":
        return tune_pid(params, T, umax, settle=settle, observer=weights.observer, source=source)
    kp, ki, kd = _pid_gains(args.pid, "--pid")
    return pid_law(params, T, umax, kp, ki, kd, settle=settle, observer=weights.observer, source=source)


def _text(law, a: dict) -> str:
    radius = ", ".join(f"{k} {v:.4f}" for k, v in a["spectral_radius"].items())
    return (
        f"{'PID' if law.pid is not None else 'LQR'} feedback law for {law.source}: T {law.T:g} s, "
        f"torque -{1e3 * law.umax:.4g} .. {1e3 * law.umax:.4g} mN·m, "
        f"hold {law.settle:g} s then off\n"
        f"gains K: {', '.join(f'{v:.4g}' for v in law.K)} (θ₁, θ₂ N·m/rad; ω₁, ω₂ N·m·s/rad; "
        f"d 1; q N·m/(rad·s))\n"
        f"largest closed-loop pole |z|: {radius} ({'all stable' if a['stable'] else 'NOT all stable'})\n"
        f"margins on the nominal plant: gain x{a['gain_margin']:.3g} (down to x{a['gain_margin_lower']:.3g}), "
        f"phase {a['phase_margin']:.3g} deg at {a['crossover']:.3g} rad/s, delay {1e3 * a['delay_margin']:.3g} ms; "
        f"stable with {a['delay_samples']} extra samples of delay\n"
        + "; ".join(f"at {k}: gain x{m['gain_margin']:.3g}, phase {m['phase_margin']:.3g} deg"
                    for k, m in a["margins_off"].items())
    )


def _write(path: str, text: str) -> None:
    """Write a new file (refused if it appeared since the check), never over an existing one."""
    import os

    fd = None
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        raise BadInput(f"--out {path} exists: a law is never written over another file") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
