"""Every inertia and stiffness of a chain from its runs: the equations of motion as least squares.

Each disk's equation, ``J_i θ_i'' = k_(i−1)(θ_(i−1) − θ_i) − k_i(θ_i − θ_(i+1)) [+ u − fc1 on disk 1]``,
is linear in the parameters once the accelerations are known. Between encoder samples the
accelerations are read off the readings' second differences, which average ``θ''`` over two
samples with a triangle weight; the other terms are averaged with the same weight — exactly for
the zero-order-hold torque (``(u(k−1) + u(k))/2``) and to third order for the stretches (Simpson's
``(f(k−1) + 10 f(k) + f(k+1))/12``) — so that every sample gives one equation without a filter's
lag. The equations are then low-pass filtered alike (a linear combination of exact equations is
exact), which takes out the second differences' quantisation noise. Disk 1's equations use only samples where it moved forward by more than two counts on both
sides (sliding: its friction is ``fc``), each run with its own ``fc`` (the friction differs from run
to run); the other disks carry no friction (a chain with friction elsewhere is refused). The torque
in N·m fixes the scale: every ``J`` (N·m·s²) and ``k`` (N·m/rad) comes out absolute.

Reading the angles in whole counts biases the least squares a little (errors in the regressors:
about −0.1 % at 16 000 counts a turn). The fit measures that bias and corrects it: it replays
every run on the fitted chain, reads it in whole counts on the runs' own grid (homed at a count),
fits again and subtracts the shift; :data:`REPLICATES` more replays with a random offset of each
encoder's grid measure how much that shift depends on where the grid falls. The 95 % intervals
combine the runs' scatter (a percentile bootstrap over whole runs, :data:`RESAMPLES`, seeded) with
twice that spread, in quadrature. How often they hold the truth is measured on virtual chains whose
truth is known (``tests/test_chain_identify.py``, ``benchmarks/bench_chain_identify.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ChainFit", "identify_chain", "RESAMPLES"]

#: Bootstrap resamples of the runs, and their seed (fixed: the same runs give the same intervals).
RESAMPLES = 400
#: Replays of the runs on the fitted chain that measure the counts' bias (:func:`_quantisation_bias`).
REPLICATES = 6
SEED = 20261225
#: Forward motion of disk 1 on each side of a sample, encoder counts per sample, for its equation to count.
SLIDING_COUNTS = 2
#: Taps of the low-pass filter applied to every equation (Hann): the second difference's
#: quantisation noise lies near the Nyquist frequency, the chain's modes far below it.
FILTER = 15
#: Shortest half-span of the second differences, s: a finer log is read every m-th sample (its
#: held torque averaged exactly over the span). One count over a span² is the acceleration's noise:
#: at 2 ms and 16 000 counts a turn the fit was biased by −7 % (aliased quantisation), at 5 ms by 0.1 %.
MIN_SPAN = 4.5e-3


@dataclass(frozen=True)
class ChainFit:
    """What the runs say of the chain.

    Attributes
    ----------
    J, k : tuple of float
        Inertia of every disk (N·m·s²) and stiffness of every spring (N·m/rad).
    J_interval, k_interval : tuple of (float, float)
        Their 95 % bootstrap intervals (resampled runs).
    fc : float
        Disk 1's Coulomb friction, mean over the runs, N·m.
    fc_runs : tuple of float
        Each run's, N·m.
    runs : int
    equations : int
        Samples used (all disks).
    """

    J: tuple
    k: tuple
    J_interval: tuple
    k_interval: tuple
    fc: float
    fc_runs: tuple
    runs: int
    equations: int

    def to_json(self) -> dict:
        return {"J": list(self.J), "k": list(self.k), "J_interval": [list(i) for i in self.J_interval],
                "k_interval": [list(i) for i in self.k_interval], "fc": self.fc, "fc_runs": list(self.fc_runs),
                "runs": self.runs, "equations": self.equations, "confidence": 0.95,
                "method": "equation error on the readings' second differences; bootstrap over runs"}

    def chain(self, model, fs1: float | None = None):
        """The identified chain: J, k and disk 1's fc learned (fs₁ too when given, at least fc); fs
        (else), c, b and the other disks' friction ``model``'s."""
        from twomass.plant.chain import Chain

        fs = (max(model.fs[0] if fs1 is None else fs1, self.fc), *model.fs[1:])
        return Chain(J=self.J, k=self.k, fc=(self.fc, *model.fc[1:]), fs=fs, c=model.c, b=model.b)

    def plant_file(self, model, sets, fs1: float | None = None, how: str = "twomass identify --from-runs") -> str:
        """The identified chain (:meth:`chain`) as a chain plant file, its intervals and what was not
        identified in comments; the first set's design move as its ``[design]`` table when it has one."""
        def arr(values):
            return "[" + ", ".join(repr(float(v)) for v in values) + "]"

        learned = self.chain(model, fs1)
        fs_note = ("disk 1's from the break-away ramp (an upper bound by a sample or two); the others the model's"
                   if fs1 is not None else "not identified: the model's (at least fc)")
        lines = [f"# identified by {how} from {len(sets)} run set(s), {self.runs} runs",
                 "# 95 % intervals (bootstrap over runs, counts' bias corrected):",
                 *(f"#   J{i} {lo!r} .. {hi!r}" for i, (lo, hi) in enumerate(self.J_interval, start=1)),
                 *(f"#   k{i} {lo!r} .. {hi!r}" for i, (lo, hi) in enumerate(self.k_interval, start=1)),
                 f'name = "identified from {sets[0].path.name}"',
                 f"J = {arr(learned.J)}", f"k = {arr(learned.k)}", f"c = {arr(learned.c)}", f"b = {arr(learned.b)}",
                 f"fc = {arr(learned.fc)}   # disk 1's identified (mean of the runs); the others the model's",
                 f"fs = {arr(learned.fs)}   # {fs_note}"]
        design = sets[0].meta.get("design") if hasattr(sets[0], "meta") else None
        if isinstance(design, dict) and all(k in design for k in ("theta_f", "umax", "T")):
            lines += ["", "[design]", f"theta_f = {design['theta_f']!r}", f"umax = {design['umax']!r}",
                      f"T = {design['T']!r}"]
        return "\n".join(lines) + "\n"

    def lines(self) -> list[str]:
        from twomass.core.quantity import fmt
        from twomass.core.symbols import symbol

        out = [f"{len(self.J)} disks from {self.runs} runs ({self.equations} equations); 95 % intervals over runs"]
        for i, (v, (lo, hi)) in enumerate(zip(self.J, self.J_interval, strict=True), start=1):
            out.append(f"  {symbol(f'J{i}')} {fmt(v, 'N·m·s²', 4)} [{fmt(lo, 'N·m·s²', 4)}, {fmt(hi, 'N·m·s²', 4)}]")
        for i, (v, (lo, hi)) in enumerate(zip(self.k, self.k_interval, strict=True), start=1):
            out.append(f"  {symbol(f'k{i}')} {fmt(v, 'N·m/rad', 4)} [{fmt(lo, 'N·m/rad', 4)}, {fmt(hi, 'N·m/rad', 4)}]")
        out.append(f"  fc₁ {fmt(self.fc, 'N·m', 3)} (mean of the runs' {fmt(min(self.fc_runs), 'N·m', 3)} … "
                   f"{fmt(max(self.fc_runs), 'N·m', 3)})")
        return out


def _triangle_weights(m: int) -> np.ndarray:
    """Weights of the held torque's samples ``k − m … k + m − 1`` in the triangle average over
    ``[−mT, mT]`` (exact for a zero-order hold; they sum to 1; ``m = 1``: one half each)."""
    j = np.arange(m)
    right = (2 * m - 2 * j - 1) / (2 * m * m)  # ∫ over [jT, (j+1)T] of (h − s)/h², h = mT
    return np.r_[right[::-1], right]


def _run_equations(theta: np.ndarray, u: np.ndarray, T: float, step: float) -> list[tuple]:
    """One run's equations per disk: ``(disk, rows of [a, S(stretch left), S(stretch right)], rhs)``.

    ``theta`` (samples × n, rad), ``u`` (samples, N·m held from each sample on), ``step`` one count
    (rad). Each sample's equation (second difference, Simpson average, the held torque's mean) is
    exact to third order in ``ω T``; the equations are then smoothed by one low-pass filter
    (:data:`FILTER` taps, Hann), every column and the right-hand side alike — a linear combination
    of exact equations is exact — which removes most of the second difference's quantisation noise
    (it lies near the Nyquist frequency) and with it the least squares' errors-in-variables bias.
    Disk 1's smoothed equations count only where every sample in the filter's window slides."""
    n, m = theta.shape[1], max(1, round(MIN_SPAN / T))
    span = m * T  # the second differences' half-span, s: at least MIN_SPAN
    u_mean = np.convolve(u, _triangle_weights(m)[::-1], mode="valid")[: len(theta) - 2 * m]
    theta, u_mean = theta[::m], u_mean[::m]  # every m-th sample: (k−m, k, k+m) of the fine grid
    accel = (theta[2:] - 2 * theta[1:-1] + theta[:-2]) / span**2
    stretch = [(f[:-2] + 10 * f[1:-1] + f[2:]) / 12 for f in (theta[:, i] - theta[:, i + 1] for i in range(n - 1))]
    u_mean = u_mean[: len(accel)]
    d1 = np.diff(theta[:, 0])
    sliding = (d1[:-1] > SLIDING_COUNTS * m * step) & (d1[1:] > SLIDING_COUNTS * m * step)
    g = np.hanning(FILTER + 2)[1:-1]
    g /= g.sum()

    def smooth(x):
        return np.convolve(x, g, mode="valid")

    window_slides = np.convolve(sliding.astype(float), np.ones(FILTER), mode="valid") == FILTER
    zeros = np.zeros(len(accel))
    out = []
    for i in range(n):
        left = stretch[i - 1] if i > 0 else zeros
        right = stretch[i] if i < n - 1 else zeros
        rows = np.column_stack([smooth(accel[:, i]), smooth(left), smooth(right)])
        rhs = smooth(u_mean if i == 0 else zeros)
        keep = window_slides if i == 0 else np.ones(len(rhs), dtype=bool)
        out.append((i, rows[keep], rhs[keep]))
    return out


def _solve(equations: list, n: int, runs: int) -> np.ndarray:
    """Least squares over every run's equations: ``[J1 … Jn, k1 … k(n−1), fc_run1 … fc_runR]``."""
    A, b = _solve_matrix(equations, n, runs)
    scale = np.abs(A).max(axis=0)
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return x / scale


def _solve_matrix(equations: list, n: int, runs: int) -> tuple[np.ndarray, np.ndarray]:
    """The stacked equations of every run: columns ``[J1 … Jn, k1 … k(n−1), fc_run1 … fc_runR]``."""
    blocks, rhs = [], []
    for r, per_disk in enumerate(equations):
        for i, rows, b in per_disk:
            m = np.zeros((len(rows), 2 * n - 1 + runs))
            m[:, i] = rows[:, 0]  # J_i θ_i''
            if i > 0:
                m[:, n + i - 1] = -rows[:, 1]  # − k_(i−1) (θ_(i−1) − θ_i)
            if i < n - 1:
                m[:, n + i] = rows[:, 2]  # + k_i (θ_i − θ_(i+1))
            if i == 0:
                m[:, 2 * n - 1 + r] = 1.0  # + fc of this run
            blocks.append(m)
            rhs.append(b)
    return np.vstack(blocks), np.concatenate(rhs)


def identify_chain(runsets) -> ChainFit:
    """Every J and k of the chain from the complete runs of chain ``runsets`` (one chain length).

    Raises
    ------
    ValueError
        Sets of different chains, friction on a disk other than disk 1 in the sets' chain, fewer
        than two complete runs, or runs where disk 1 never slides.
    """
    from twomass.plant.chain_experiments import chain_of_set

    chains = [chain_of_set(rs) for rs in runsets]
    if any(c is None for c in chains) or len({c.n for c in chains}) != 1:
        raise ValueError("identify a chain from chain run sets of one length (their runset.json names the chain)")
    n = chains[0].n
    others = [i + 1 for i in range(1, n) if chains[0].fc[i] or chains[0].fs[i]]
    if others:
        raise ValueError(f"friction on disk {others[0]}: the chain's identification models friction on disk 1 only")
    equations = []
    for rs in runsets:
        cpr = rs.counts_per_rev or 0
        step = 2 * np.pi / cpr if cpr else 0.0
        for run in rs.complete_runs:
            theta = np.column_stack([run.data[f"theta{i}"].to_numpy() for i in range(1, n + 1)])
            equations.append(_run_equations(theta, run.u, rs.T, step))
    if len(equations) < 2:
        raise ValueError(f"{len(equations)} complete run: identification needs two runs or more")
    if any(len(per_disk[0][1]) < 10 for per_disk in equations):
        raise ValueError("a run where disk 1 slides for fewer than 10 samples: no equation for J1 and k1")
    x = _solve(equations, n, len(equations))
    boot = _bootstrap(equations, n)
    bias, spread = _quantisation_bias(runsets, chains[0], x)
    fit = x[: 2 * n - 1] - bias
    below = np.hypot(x[: 2 * n - 1] - np.percentile(boot, 2.5, axis=0), 2 * spread)
    above = np.hypot(np.percentile(boot, 97.5, axis=0) - x[: 2 * n - 1], 2 * spread)
    low, high = fit - below, fit + above
    fc_runs = x[2 * n - 1 :]
    return ChainFit(tuple(float(v) for v in fit[:n]), tuple(float(v) for v in fit[n:]),
                    tuple((float(a), float(b)) for a, b in zip(low[:n], high[:n], strict=True)),
                    tuple((float(a), float(b)) for a, b in zip(low[n:], high[n:], strict=True)),
                    float(fc_runs.mean()), tuple(float(v) for v in fc_runs), len(equations),
                    sum(len(rows) for per_disk in equations for _, rows, _ in per_disk))


def _quantisation_bias(runsets, chain, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The method's bias and spread from the encoders' counts: :data:`REPLICATES` times, every run
    simulated again on the fitted chain (its own fitted ``fc``; the same torques), read in whole
    counts with a random offset of each encoder's grid (seeded), and fitted; ``(mean − fit, std)``
    of the J and k (zeros for unquantised sets)."""
    from twomass.plant.chain import Chain
    from twomass.plant.chain_simulate import simulate_chain

    n = chain.n
    fitted = Chain(J=tuple(x[:n]), k=tuple(x[n : 2 * n - 1]), fc=chain.fc, fs=chain.fs, c=chain.c, b=chain.b)
    plays, r = [], 0
    for rs in runsets:
        cpr = rs.counts_per_rev or 0
        for run in rs.complete_runs:
            fc = max(float(x[2 * n - 1 + r]), 0.0)
            ratio = fc / chain.fc[0] if chain.fc[0] else 1.0
            fs = max(chain.fs[0] * ratio, fc)
            traj = simulate_chain(fitted, run.u, rs.T, t_end=(len(run.u) - 1) * rs.T,
                                  fc=(fc, *chain.fc[1:]), fs=(fs, *chain.fs[1:]))
            plays.append((traj.resample(rs.T)[1][:, :n], run.u, rs.T, cpr))
            r += 1
    if not any(cpr for *_, cpr in plays):
        return np.zeros(2 * n - 1), np.zeros(2 * n - 1)
    rng = np.random.default_rng(SEED + 1)
    estimates = []
    for replicate in range(REPLICATES + 1):  # the first on the runs' own grid (homed at a count), then offset
        equations = []
        for theta, u, T, cpr in plays:
            q = 2 * np.pi / cpr if cpr else 0.0
            offset = rng.uniform(-0.5, 0.5, n) * q if replicate else np.zeros(n)
            read = np.round((theta + offset) / q) * q - offset if q else theta
            equations.append(_run_equations(read, u[: len(read)], T, q))
        estimates.append(_solve(equations, n, len(equations))[: 2 * n - 1])
    estimates = np.array(estimates)
    return estimates[0] - x[: 2 * n - 1], estimates[1:].std(axis=0, ddof=1)


def _bootstrap(equations: list, n: int) -> np.ndarray:
    """The J and k of :data:`RESAMPLES` fits on runs drawn with replacement (seeded).

    Each run's equations are reduced once to their QR factor (``R``, ``Qᵀb``: the same least squares
    in ``2n`` rows, its fc column its own), so a resample's fit solves the stacked factors of its
    runs — the fit :func:`_solve` makes of the runs' equations, to rounding, in a few hundred rows."""
    factors = [_factor(per_disk, n) for per_disk in equations]
    rng = np.random.default_rng(SEED)
    out = np.empty((RESAMPLES, 2 * n - 1))
    for b in range(RESAMPLES):
        pick = rng.integers(0, len(equations), len(equations))
        out[b] = _solve_factors([factors[i] for i in pick], n)
    return out


def _factor(per_disk: list, n: int) -> tuple[np.ndarray, np.ndarray]:
    """One run's equations as ``(R, Qᵀb)`` over ``[J1 … Jn, k1 … k(n−1), fc]``."""
    A, b = _solve_matrix([per_disk], n, 1)
    Q, R = np.linalg.qr(A)
    return R, Q.T @ b


def _solve_factors(factors: list, n: int) -> np.ndarray:
    """``[J1 … Jn, k1 … k(n−1)]`` of the runs whose factors are ``factors`` (each its own fc)."""
    p, runs = 2 * n - 1, len(factors)
    A = np.zeros((runs * (p + 1), p + runs))
    b = np.zeros(runs * (p + 1))
    for r, (R, c) in enumerate(factors):
        rows = slice(r * (p + 1), (r + 1) * (p + 1))
        A[rows, :p], A[rows, p + r], b[rows] = R[:, :p], R[:, p], c
    scale = np.abs(A).max(axis=0)
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return (x / scale)[:p]
