"""A reply belongs to its request: every fault the virtual rig knows, at every position of a run.

For each link mode (acknowledgements on/off x checksums on/off) and each
clock, a short run is recorded once over a clean link, then once per (fault
kind, frame) with that single fault injected into the reply to that frame.
Each outcome must be one of two: the run is complete and its rows are what a
clean link records, or the run is kept, marked incomplete, with the fault
named — and in both cases every recorded angle is one the rig really
answered to that encoder's query (no reply taken for another's).

Lockstep: "what a clean link records" is the clean run, row for row (the
physics does not depend on timing).  Wall clock: the readings depend on
timing, so the check is that the recorded angles of each encoder are, in
order, among the readings the rig sent for that encoder.
"""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

from twomass.rig.config import RigConfig
from twomass.rig.interface import RigError
from twomass.rig.mvp import MvpRig
from twomass.rig.runner import run_experiment
from twomass.rig.virtual_rig import FAULT_KINDS, Faults, VirtualRig
from twomass.storage.runs import load

pytestmark = [pytest.mark.rig]

#: A short profile, N·m: inertia 1 breaks away and moves a few counts in 5 samples of 5 ms.
PROFILE = np.array([3.8e-3] * 3 + [0.0] * 2)
T = 5e-3
LATE_BY = 0.08  # s: later than a timeout plus the drain's quiet window
MODES = list(itertools.product((False, True), (False, True)))  # (acknowledge, checksum)


def _config(clock, acknowledge, checksum):
    return RigConfig(
        clock=clock,
        acknowledge=acknowledge,
        checksum=checksum,
        timeout=0.02,  # a loaded CI machine must still answer a clean link within it
        resync_budget=0.4,
        enable_wait=0.0,
        max_late_periods=1000.0,  # wall clock: a retry's delay must not end the run as an overrun
    )


def _record(table1, cfg, out, faults=None, seed=7):
    """Record one run; (run or None, the error or None, the rig's encoder answers, frames seen)."""
    error, runs = None, None
    with VirtualRig(table1, cfg, seed=seed, faults=faults or Faults(), clock=cfg.clock) as vr:
        try:
            with MvpRig(vr.port, cfg) as rig:
                runs = run_experiment(rig, PROFILE, T, out, config=cfg, repeat=1, pause=0.0, settle=0.0).runs
        except RigError as exc:
            error = str(exc)
        answers, frames = list(vr.answers), vr.frames
    if runs is None:  # the run failed: what is on disk
        runs = load(out).runs if (out / "runset.json").exists() else []
    return (runs[0] if runs else None), error, answers, frames


def _counts(values, cfg):
    return [cfg.rad_to_counts(v) for v in values]


def _is_subsequence(seq, within) -> bool:
    it = iter(within)
    return all(any(v == w for w in it) for v in seq)


def _readings_are_the_rigs(run, answers, cfg) -> None:
    """Every recorded angle is, in order, a reading the rig sent for that encoder."""
    for enc, col in ((1, "theta1"), (2, "theta2")):
        sent = [c for e, c in answers if e == enc]
        assert _is_subsequence(_counts(run.data[col], cfg), sent), f"{col} holds a value not sent for it"


def _check_outcome(run, error, answers, clean, cfg, what):
    assert run is not None, f"{what}: no run recorded ({error})"
    _readings_are_the_rigs(run, answers, cfg)
    if run.complete:
        assert error is None, what
        if cfg.clock == "lockstep":
            cols = ["theta1", "theta2", "u"]
            assert run.data[cols].equals(clean.data[cols]), (
                f"{what}: complete, but rows differ from the clean run"
            )
    else:
        assert error and run.meta["reason"], f"{what}: incomplete without the fault named"
        if cfg.clock == "lockstep":  # what was recorded before the fault is the clean run's
            got = run.data[["theta1", "theta2"]].to_numpy(dtype=float)
            assert np.array_equal(got, clean.data[["theta1", "theta2"]].to_numpy()[: len(got)]), what


def _clean_run(table1, cfg, tmp_path):
    """The run over a clean link; tried up to three times (a loaded machine may miss a timeout)."""
    for attempt in range(3):
        clean, error, answers, frames = _record(table1, cfg, tmp_path / f"clean{attempt}")
        if clean is not None and clean.complete and error is None:
            return clean, answers, frames
    raise AssertionError(f"no clean run completed in three tries: {error}")


def _sweep(table1, tmp_path, clock, acknowledge, checksum, stride=1):
    cfg = _config(clock, acknowledge, checksum)
    clean, answers, frames = _clean_run(table1, cfg, tmp_path)
    _readings_are_the_rigs(clean, answers, cfg)
    outcomes = {"same": 0, "incomplete": 0}
    kinds = [k for k in FAULT_KINDS if k != "corrupt" or checksum]  # corrupt flips the checksum
    for kind, frame in itertools.product(kinds, range(1, frames + 1, stride)):
        what = f"{clock}, acknowledge={acknowledge}, checksum={checksum}: {kind} at frame {frame}"
        out = tmp_path / f"{kind}_{frame}"
        faults = Faults(kind=kind, at_frame=frame, late_by=LATE_BY)
        run, error, answers, _ = _record(table1, cfg, out, faults)
        _check_outcome(run, error, answers, clean, cfg, what)
        outcomes["same" if run.complete else "incomplete"] += 1
    return outcomes


@pytest.mark.exhaustive
@pytest.mark.parametrize("clock", ["lockstep", "wall"])
@pytest.mark.parametrize("acknowledge, checksum", MODES)
def test_every_fault_at_every_frame(table1, tmp_path, clock, acknowledge, checksum):
    outcomes = _sweep(table1, tmp_path, clock, acknowledge, checksum)
    assert outcomes["same"] > 0  # single faults are recovered from, not only refused


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_every_fault_at_every_seventh_frame(table1, tmp_path, clock):
    """The fast version of the property test: acknowledgements and checksums on."""
    outcomes = _sweep(table1, tmp_path, clock, True, True, stride=7)
    assert outcomes["same"] > 0


def test_lost_acknowledgements_do_not_step_the_lockstep_clock(table1, tmp_path):
    """The issue's case: OK mode and 5 % dropped bytes used to record every row shifted."""
    cfg = _config("lockstep", True, False)
    clean, *_ = _record(table1, cfg, tmp_path / "clean")
    faulty, error, answers, _ = _record(table1, cfg, tmp_path / "faulty", Faults(drop_byte=0.05))
    assert error is None and faulty.complete
    assert faulty.data[["theta1", "theta2"]].equals(clean.data[["theta1", "theta2"]])


def test_late_replies_are_never_taken_for_another_querys(table1, tmp_path):
    """The issue's case: replies later than the resync budget; no swapped angle is ever recorded."""
    cfg = _config("lockstep", False, False).replace(timeout=0.02, resync_budget=0.04)  # budget < lateness
    for seed in range(4):  # the fault draws follow the rig's seed
        clean, *_ = _record(table1, cfg, tmp_path / f"clean{seed}", seed=seed)
        faults = Faults(late_reply=0.05, late_by=0.06)
        run, error, answers, _ = _record(table1, cfg, tmp_path / f"late{seed}", faults, seed=seed)
        _check_outcome(run, error, answers, clean, cfg, f"seed {seed}")


def test_a_stale_firmware_reply_is_not_read_as_the_status_word(table1):
    """Two ST readings must agree: a 4-digit FV answer left on the line cannot pass for the status."""
    cfg = _config("lockstep", False, False)
    with VirtualRig(table1, cfg) as vr, MvpRig(vr.port, cfg) as rig:
        os.write(vr.master, b"\r\n0001 0001\r\n")  # FV's answer, unasked, before ST goes out
        st = rig.status()
        assert st.word == 0x0100  # motor power off: the rig's real status, not FV's 0001
        # the stray answer was seen and the link proved in step again: once, or twice when the pty
        # hands the stray bytes over in two reads (a loaded machine; CI saw 2)
        assert 1 <= rig.retried <= 2
