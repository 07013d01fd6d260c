"""Minimum-time search over the horizon (paper §II-A, "bisection on the final time").

Two modes:

fixed step ``T`` (a lab's loop period)
    Search the integer number of samples ``N``; the answer is certified:
    feasible at ``N`` and infeasible at ``N - 1`` (by an LP, or by the
    rigid-body bound when ``N - 1`` lies under it).
fixed ``N`` (the paper's mode)
    Shrink the step ``T`` until the feasible and infeasible final times are
    within ``rtol`` of each other.

Rather than plain bisection the search uses the *reach* LP
(:func:`twomass.design.lp.reach`): the largest rest-to-rest distance ``D(tf)``
reachable in a horizon, which grows roughly like ``tf**2``.  Interpolating
``sqrt(D)`` predicts the minimum time from one or two solves; the prediction is
then confirmed by an infeasible reach just below it and a feasible design at
it — the certifying pair, solved side by side in two threads.  The first probe
goes to a physical prior (:func:`first_probe`) and, on long horizons, is taken
on a coarse grid that only locates.  Typical cost: 2-5 LP solves, 2-3 rounds per
design (``benchmarks/bench_design.py``).

The package's modules are the steps: :mod:`~twomass.design.search.probe` (where to look: the
physical prior, the prediction from reach points, coarse grids), :mod:`~twomass.design.search.pair`
(the rounds, ending in the certifying pair solved side by side),
:mod:`~twomass.design.search.certificate` (what proves and checks the answer: sizes, the rigid-body
bound, the exact stick–slip check), :mod:`~twomass.design.search.minimum` (:func:`min_time`) and
:mod:`~twomass.design.search.results` (:class:`Design`, :class:`Trial`).
"""

from twomass.core.profiles import count_pulses  # noqa: F401 - part of the public names, as before
from twomass.design.search.certificate import (
    check_size,
    exact_stops,
    explain_infeasible,
    sampled_spring_torque,
)
from twomass.design.search.minimum import min_time
from twomass.design.search.probe import first_probe
from twomass.design.search.results import Design, Trial, save_profile

__all__ = [
    "Trial",
    "Design",
    "explain_infeasible",
    "exact_stops",
    "sampled_spring_torque",
    "min_time",
    "count_pulses",
    "save_profile",
    "check_size",
    "first_probe",
]
