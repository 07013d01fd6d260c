"""The user's problem read from the command line and the files it names: plant, profile, intent, rig
configuration. Nothing is defaulted that belongs to the problem."""

from __future__ import annotations

import math

from twomass.cli.options import BadInput
from twomass.core import limits

__all__ = [
    "check_move",
    "check_theta",
    "check_writable",
    "warn_slips",
    "given_value",
    "intent_for_runs",
    "plant_and_target",
    "read_law",
    "read_params",
    "read_profile",
    "read_profile_intent",
    "rig_config",
    "robust_names",
    "with_overrides",
]


def check_writable(path, option: str = "--out", folder_ok: bool = False) -> None:
    """BadInput unless ``path`` may be written: new or a regular file (a folder with ``folder_ok``),
    outside every run set, in a folder that takes files. Checked before any work."""
    import os
    from pathlib import Path

    from twomass.storage.runs import enclosing_runset

    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir() and not folder_ok:
        raise BadInput(f"{option} {path} is a directory; give a file name")
    if target.exists() and not (target.is_file() or (folder_ok and target.is_dir())):
        raise BadInput(f"{option} {path} exists and is not a regular file (a device, a pipe?): refused")
    runset = enclosing_runset(target)
    if runset is not None:
        raise BadInput(
            f"{option} {path} is inside the run set {runset}: nothing but its runs is written there"
        )
    if not folder_ok and (not folder.is_dir() or not os.access(folder, os.W_OK)):
        raise BadInput(f"{option} {path}: cannot write into {folder}")


def rig_config(args, plant_umax: float | None = None):
    """The rig configuration: ``--config`` and the options; ``torque_limit`` from ``plant_umax``
    (N·m, the design's Umax) unless the file sets it."""
    from twomass.plant.model import read_toml
    from twomass.rig.config import RigConfig

    try:
        cfg = RigConfig.from_toml(args.config) if args.config else RigConfig()
        if plant_umax is not None and not (
            args.config and "torque_limit" in read_toml(args.config, "rig config")
        ):
            cfg = cfg.replace(torque_limit=plant_umax)
        if args.time_factor is not None:
            clock = getattr(args, "clock", None) or cfg.clock
            if args.command == "rig-sim" and clock == "lockstep":
                raise BadInput(
                    "--time-factor goes with --clock wall: a lockstep rig has no wall clock to speed up"
                )
            if args.command != "rig-sim" and clock == "lockstep":
                raise BadInput("--time-factor goes with a wall-clock rig, not --clock lockstep")
            cfg = cfg.replace(time_factor=args.time_factor)
        if getattr(args, "clock", None) is not None and args.command != "rig-sim":
            cfg = cfg.replace(clock=args.clock)
        if getattr(args, "max_late", None) is not None:
            cfg = cfg.replace(max_late_periods=args.max_late)
        return cfg
    except (ValueError, TypeError) as exc:
        raise BadInput(str(exc)) from None


def read_profile(path):
    """Profile CSV -> (u, T); BadInput on anything unusable."""
    import numpy as np
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise BadInput(f"profile file not found: {path}") from None
    except Exception as exc:
        raise BadInput(f"profile {path} is not a readable CSV: {exc}") from None
    if not {"t", "u"} <= set(df.columns):
        raise BadInput(f"profile {path} needs columns t,u; has {','.join(map(str, df.columns))}")
    if len(df) > limits.MAX_SIMULATED_SAMPLES:
        raise BadInput(f"profile {path}: {len(df)} rows; limit {limits.MAX_SIMULATED_SAMPLES}")
    try:
        t, u = df["t"].to_numpy(dtype=float), df["u"].to_numpy(dtype=float)
    except (TypeError, ValueError):
        bad = next(
            i
            for i, v in enumerate(
                pd.to_numeric(df["t"], errors="coerce").isna()
                | pd.to_numeric(df["u"], errors="coerce").isna()
            )
            if v
        )
        raise BadInput(
            f"profile {path}: row {bad + 2} is not a pair of numbers: {df.iloc[bad].tolist()}"
        ) from None
    if len(u) < 2 or not np.all(np.isfinite(u)) or not np.all(np.isfinite(t)):
        raise BadInput(f"profile {path} needs at least two finite samples")
    dt = np.diff(t)
    T = float(dt.mean())
    if T <= 0 or np.abs(dt - T).max() > 1e-6 * T:
        raise BadInput(f"profile {path}: t must be uniformly spaced and increasing")
    return u, T


def read_profile_intent(path):
    """Profile CSV and its record of intent (None without a sidecar) -> (u, T, intent)."""
    import numpy as np

    from twomass.design.intent import Intent, sidecar

    u, T = read_profile(path)
    try:
        intent = Intent.load(path)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if intent is not None and abs(intent.T - T) > 1e-9 * T:
        raise BadInput(
            f"profile {path}: step {T:g} s, but its intent {sidecar(path)} says T = {intent.T:g} s"
        )
    if intent is not None:
        low, high = min(intent.umin, 0.0), intent.umax
        top, where = "Umax", sidecar(path)
    else:
        low, high, top, where = (
            -limits.MAX_TORQUE,
            limits.MAX_TORQUE,
            "the torque limit",
            "twomass.core.limits",
        )
    slack = 1e-6 * max(abs(low), abs(high))
    outside = np.flatnonzero((u > high + slack) | (u < low - slack))
    if outside.size:
        i = int(outside[0])
        raise BadInput(
            f"profile {path}: u = {float(u[i])!r} N·m at row {i + 2} is outside {low:g} .. {high:g} N·m "
            f"({top} of {where})"
        )
    return u, T, intent


def intent_for_runs(intent, theta_f: float):
    """The profile's intent for a run set, or None; refuses a ``--theta`` the profile was not designed for."""
    if intent is None:
        return None
    if intent.theta_f != theta_f:
        raise BadInput(
            f"--theta {theta_f:g} rad, but the profile was designed for theta_f = {intent.theta_f:g} rad "
            f"(its intent file); a run set records the move its profile makes"
        )
    return intent.to_dict()


def plant_and_target(args, intent, what: str):
    """``(params, theta_f, source)`` for a command that plays a profile: options first, then its intent.

    The plant options (``--preset``/``--params``/overrides) and ``--theta`` win;
    what they do not give comes from the profile's intent, then from the
    plant file's ``[design]`` table; what is still missing is refused.
    """
    from twomass.plant.model import Parameters

    params, design, source = read_params(args, default_preset=None)
    if params is None and intent is not None:
        params, source = with_overrides(
            args, Parameters.from_dict(intent.params), f"intent of {args.profile}"
        )
    if params is None:
        raise BadInput(
            f"{what}: no plant: {args.profile} has no record of its design (its .json sidecar); "
            "give --preset NAME or --params FILE"
        )
    if args.theta is not None:
        theta_f = check_theta(args.theta)
        intent_for_runs(intent, theta_f)  # a profile makes the move it was designed for
    elif intent is not None:
        theta_f = intent.theta_f
    elif "theta_f" in design:
        theta_f = design["theta_f"]
    else:
        raise BadInput(
            f"{what}: no target angle: {args.profile} has no record of its design and the plant gives no "
            "theta_f; give --theta RAD"
        )
    return params, check_theta(theta_f), source


def read_params(args, default_preset: str | None = "table1"):
    """The plant, its file's ``[design]`` table and where both came from: ``(params, design, source)``.

    ``--params FILE`` applies every table of the file (``[design]`` too); the
    command line overrides it.  Without ``--preset``/``--params`` the
    ``default_preset`` is used and the source says so; with
    ``default_preset=None`` and no plant option the result is ``(None, {}, None)``
    (the caller takes the plant from a profile's intent, or refuses).
    """
    from twomass.plant.model import Parameters, design_table, preset, preset_design

    try:
        if args.params:
            params, design = Parameters.from_toml(args.params), design_table(args.params)
            source = f"file {args.params}"
        elif args.preset or default_preset:
            name = args.preset or default_preset
            params, design = preset(name), preset_design(name)
            source = f"preset {name}" + ("" if args.preset else " (default)")
        else:  # the caller's plant (a profile's intent) gets the overrides
            return None, {}, None
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    params, source = with_overrides(args, params, source)
    return params, design, source


def with_overrides(args, params, source: str):
    """``params`` with the ``--J1`` to ``--fs`` options applied, and ``source`` saying so."""
    overrides = {
        k: getattr(args, k) for k in ("J1", "J2", "k", "fc", "fs") if getattr(args, k, None) is not None
    }
    if not overrides:
        return params, source
    try:
        return params.replace(**overrides), source + " + overrides " + ", ".join(overrides)
    except ValueError as exc:
        raise BadInput(str(exc)) from None


def check_theta(theta_f) -> float:
    """A target angle the analysis can divide by: finite and non-zero (rad)."""
    if not (math.isfinite(theta_f) and theta_f != 0):
        raise BadInput(f"--theta must be a finite, non-zero angle (rad), got {theta_f!r}")
    return theta_f


def check_move(command: str, params, theta_f=None, umax=None, T=None, *, break_away: bool = True,
               ceiling: float | None = None, forward: bool = True, warn: bool = True) -> None:
    """The move checked before any work, the same way in every command: a move no design can make
    (a torque limit that cannot break friction loose, a period longer than the move) refused;
    the usual unit slips (degrees, milliseconds) warned about on stderr. ``forward``: a target that is
    not positive is refused (every design but ``design --no-velocity-constraint`` moves forward)."""
    from twomass.design.slips import move_refusal

    why = move_refusal(params, theta_f, umax, T, break_away=break_away, ceiling=ceiling, forward=forward)
    if why is not None:
        raise BadInput(why)
    if warn:
        warn_slips(command, params, theta_f, umax, T)


def warn_slips(command: str, params, theta_f=None, umax=None, T=None) -> None:
    """The usual unit slips of a move (degrees, milliseconds, a far too soft spring), on stderr."""
    import sys

    from twomass.design.slips import unit_slips

    for text in unit_slips(params, theta_f, umax, T):
        print(f"twomass {command}: warning: {text}", file=sys.stderr)


def robust_names(text) -> tuple:
    """``--robust k,J2`` -> ``("k", "J2")``; an empty name (``--robust ,,``) is refused, not dropped."""
    if text is None:
        return ()
    names = tuple(s.strip() for s in text.split(","))
    if not all(names):
        raise BadInput(f"--robust {text!r}: a parameter name is empty; give e.g. --robust k or --robust k,J2")
    return names


def given_value(args, option: str, attr: str, design: dict, key: str, source, unit: str) -> float:
    """A value of the user's problem: the option, else the plant file's ``[design]`` table, else refused."""
    value = getattr(args, attr, None)
    if value is not None:
        return value
    if key in design:
        return design[key]
    if source and source.startswith("file "):
        name = source.removeprefix("file ").split(" + overrides")[0]
        where = f"the [design] table of {name} has no {key}" if design else f"{name} has no [design] table"
    else:
        where = f"the plant ({source}) records no {key}"
    raise BadInput(
        f"{option} is not given and {where}: give {option} {unit} (or {key} in the file's [design] table)"
    )


def read_law(args, T: float, params, u=None, *, stability: bool = False):
    """The ``--feedback`` law, read and checked against what it will drive, before any work.

    Refused when its period is not ``T`` (s), when its torque range would clip the profile ``u``
    (N·m), and when it was designed on another plant than ``params`` unless ``--allow-other-plant``
    (then said on stderr). ``stability``: also :func:`twomass.design.feedback.check` (stable at
    k ±30 %, with one more sample of delay, margins kept), as hardware needs.
    """
    import sys

    import numpy as np

    from twomass.design.feedback import FeedbackLaw, check, plant_differences

    try:
        law = FeedbackLaw.from_toml(args.feedback)
        if stability:
            check(law)
    except ValueError as exc:
        raise BadInput(f"--feedback: {exc}") from None
    if abs(law.T - T) > 1e-9 * T:
        raise BadInput(f"--feedback: the law is for a period of {law.T:g} s, the profile's is {T:g} s")
    peak = float(np.max(np.abs(u))) if u is not None and len(u) else 0.0
    if peak > law.umax * (1 + 1e-9):
        raise BadInput(
            f"--feedback: the law's torque range ±{law.umax:.4g} N·m would clip the profile's peak "
            f"{peak:.4g} N·m; design the law for the profile's Umax (twomass feedback --umax)"
        )
    differences = plant_differences(law.plant, params)
    if differences:
        line = (f"--feedback: the law was designed on another plant than the one it would drive "
                f"({'; '.join(differences)})")
        if not getattr(args, "allow_other_plant", False):
            raise BadInput(f"{line}; design it for this plant, or give --allow-other-plant to play it anyway")
        print(f"twomass {args.command}: warning: {line}; played anyway (--allow-other-plant)", file=sys.stderr)
    return law
