"""A chain of n disks joined by torsional springs, the torque on disk 1 (DESIGN.md §6).

Disk i has inertia ``J[i]`` (N·m·s²) and viscous friction ``b[i]`` (N·m·s/rad); spring i joins
disk i and disk i+1 with stiffness ``k[i]`` (N·m/rad) and damping ``c[i]`` (N·m·s/rad); Coulomb and
static friction ``fc[i]``, ``fs[i]`` (N·m) act on disk i. With the stiffness Laplacian ``K``, the
same for damping ``C`` and ``Jm = diag(J)``::

    Jm θ'' + (C + diag(b)) θ' + K θ = e1 (u − f1) − [f2 … fn]

State ``x = [θ1 … θn, ω1 … ωn]`` (rad, rad/s). Two disks are the paper's plant
(:class:`twomass.plant.model.Parameters`): :meth:`Chain.from_parameters` and
:meth:`Chain.to_parameters` convert without loss.

>>> chain = Chain(J=(2.4e-3, 1.9e-3, 1.9e-3), k=(2.7, 2.6), fc=0.01, fs=0.015)
>>> chain.n, chain.state_names()[:3]
(3, ('theta1', 'theta2', 'theta3'))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Chain", "laplacian", "ROBUST_NAMES", "ARRAYS"]

#: The arrays of a chain, in its plant file's order: per disk J, fc, fs, b; per spring k, c.
ARRAYS = ("J", "k", "fc", "fs", "c", "b")

#: What a chain design can be made robust to: every spring (``k``), one spring (``k2`` is the
#: spring between disks 2 and 3), or one inertia (``J1`` … ``Jn``).
ROBUST_NAMES = "k, k1 … k(n-1), J1 … Jn"


def laplacian(values) -> np.ndarray:
    """The n×n Laplacian of n−1 springs (or dampers) ``values`` joining neighbouring disks."""
    values = np.asarray(values, dtype=float)
    n = values.size + 1
    L = np.zeros((n, n))
    for i, v in enumerate(values):
        L[i, i] += v
        L[i + 1, i + 1] += v
        L[i, i + 1] -= v
        L[i + 1, i] -= v
    return L


def _plain(value):
    """Numpy arrays and scalars as the Python lists and numbers they hold (the schema takes those)."""
    if isinstance(value, np.ndarray | list | tuple):
        return [_plain(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True)
class Chain:
    """A chain of ``n ≥ 2`` disks.

    Parameters
    ----------
    J : sequence of float
        Inertia of each disk, N·m·s² (all positive).
    k : sequence of float
        Stiffness of each spring, N·m/rad (``n − 1`` values, all positive).
    fc, fs : float or sequence of float
        Coulomb and static friction per disk, N·m (a number: disk 1's, the others none).
    c : sequence of float, optional
        Damping of each spring, N·m·s/rad (default 0).
    b : sequence of float, optional
        Viscous friction of each disk, N·m·s/rad (default 0).

    Raises
    ------
    SchemaError
        A non-positive inertia or stiffness, a negative friction or damping, ``fs < fc`` on a
        disk, arrays of the wrong length, or fewer than two disks; the message names the key, as
        for a chain plant file (:class:`twomass.core.schema.chain.ChainFile`, one declaration).
    """

    J: tuple
    k: tuple
    fc: tuple = 0.0
    fs: tuple = 0.0
    c: tuple = None
    b: tuple = None

    def __post_init__(self) -> None:
        from twomass.core.schema.base import validate
        from twomass.core.schema.chain import ChainFile, per_disk

        given = {"J": self.J, "k": self.k, "fc": self.fc, "fs": self.fs, "c": self.c, "b": self.b}
        record = validate(ChainFile, {key: _plain(v) for key, v in given.items() if v is not None}, "chain")
        n = len(record.J)  # the one declaration of the chain's rules, as a plant file's
        fields = {
            "J": tuple(record.J),
            "k": tuple(record.k),
            "fc": per_disk(record.fc, n),
            "fs": per_disk(record.fs, n),
            "c": tuple(record.c) if record.c else (0.0,) * (n - 1),
            "b": tuple(record.b) if record.b else (0.0,) * n,
        }
        for name, values in fields.items():
            object.__setattr__(self, name, values)

    @property
    def n(self) -> int:
        """Number of disks."""
        return len(self.J)

    def state_names(self) -> tuple[str, ...]:
        """``theta1 … thetan, omega1 … omegan``: the state's order everywhere."""
        return tuple(f"theta{i}" for i in range(1, self.n + 1)) + tuple(f"omega{i}" for i in range(1, self.n + 1))

    def arrays(self) -> dict:
        """The chain as its plant file's arrays (:data:`ARRAYS`: J, k, fc, fs, c, b), plain lists: what a
        run set, a law file and ``--json`` record of it; ``Chain(**chain.arrays())`` is the chain."""
        return {key: [float(v) for v in getattr(self, key)] for key in ARRAYS}

    @classmethod
    def from_record(cls, record) -> Chain:
        """The chain of a validated chain plant file (:class:`twomass.core.schema.chain.ChainFile`)."""
        return cls(J=record.J, k=record.k, fc=record.fc, fs=record.fs, c=record.c, b=record.b)

    @classmethod
    def from_parameters(cls, p) -> Chain:
        """The two-disk chain of :class:`twomass.plant.model.Parameters` (the paper's plant)."""
        return cls(J=(p.J1, p.J2), k=(p.k,), fc=(p.fc, 0.0), fs=(p.fs, 0.0), c=(p.c,), b=(p.b1, 0.0))

    def to_parameters(self):
        """This chain as :class:`~twomass.plant.model.Parameters` (two disks, friction on disk 1 only)."""
        from twomass.plant.model import Parameters

        if self.n != 2 or self.fc[1] or self.fs[1] or self.b[1]:
            raise ValueError(f"a chain of {self.n} disks (or with friction on disk 2) is not the two-mass plant")
        return Parameters(J1=self.J[0], J2=self.J[1], k=self.k[0], fc=self.fc[0], fs=self.fs[0], c=self.c[0], b1=self.b[0])

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``A`` (2n×2n) and ``B`` (2n×1) of the sliding model, torque N·m on disk 1."""
        n = self.n
        Jinv = np.diag(1.0 / np.asarray(self.J))
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Jinv @ laplacian(self.k)
        A[n:, n:] = -Jinv @ (laplacian(self.c) + np.diag(self.b))
        B = np.zeros((2 * n, 1))
        B[n, 0] = 1.0 / self.J[0]
        return A, B

    def derivative(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``dA/dp`` and ``dB/dp`` for ``p`` = ``k1`` … ``k(n-1)`` (a spring) or ``J1`` … ``Jn``."""
        n = self.n
        A, B = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, 1))
        index = parameter_index(name, n)
        if name[0] == "k":
            unit = np.zeros(n - 1)
            unit[index] = 1.0
            A[n:, :n] = -np.diag(1.0 / np.asarray(self.J)) @ laplacian(unit)
            return A, B
        dJinv = np.zeros((n, n))
        dJinv[index, index] = -1.0 / self.J[index] ** 2
        A[n:, :n] = -dJinv @ laplacian(self.k)
        A[n:, n:] = -dJinv @ (laplacian(self.c) + np.diag(self.b))
        B[n, 0] = dJinv[0, 0]
        return A, B

    def second_derivative(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``d²A/dp²`` and ``d²B/dp²`` for ``p`` = ``k1`` … ``k(n-1)`` (zero: ``A`` is linear in a
        stiffness) or ``J1`` … ``Jn`` (``d²(1/J)/dJ² = 2/J³``)."""
        n = self.n
        A, B = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, 1))
        index = parameter_index(name, n)
        if name[0] == "k":
            return A, B
        d2Jinv = np.zeros((n, n))
        d2Jinv[index, index] = 2.0 / self.J[index] ** 3
        A[n:, :n] = -d2Jinv @ laplacian(self.k)
        A[n:, n:] = -d2Jinv @ (laplacian(self.c) + np.diag(self.b))
        B[n, 0] = d2Jinv[0, 0]
        return A, B

    def value(self, name: str) -> float:
        """The value of parameter ``name`` (``k2``: spring 2, N·m/rad; ``J3``: disk 3, N·m·s²)."""
        return (self.k if name[0] == "k" else self.J)[parameter_index(name, self.n)]

    def spring_torques(self, x) -> np.ndarray:
        """``k_i (θ_i − θ_(i+1))`` of every spring, N·m, for states ``x`` (rows of ``2n`` or at least
        ``n`` angles, rad): shape ``(len(x), n − 1)``."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = self.n
        return (x[:, : n - 1] - x[:, 1:n]) * np.asarray(self.k)

    def natural_frequencies(self) -> np.ndarray:
        """The n − 1 undamped vibration frequencies, rad/s, ascending (the rigid-body 0 left out)."""
        Jh = np.diag(1.0 / np.sqrt(self.J))
        w2 = np.linalg.eigvalsh(Jh @ laplacian(self.k) @ Jh)
        return np.sqrt(np.clip(np.sort(w2)[1:], 0.0, None))

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(omega, zeta)``: the n − 1 vibration modes of the sliding chain, ascending — natural
        frequency, rad/s, and damping ratio — from the eigenvalues of ``A`` (springs' ``c`` and disks'
        ``b`` included; undamped, ``omega`` is :meth:`natural_frequencies`).

        Raises
        ------
        ValueError
            A mode damped past critical (no vibration to cancel), naming how many oscillate.
        """
        A, _ = self.matrices()
        lam = np.linalg.eigvals(A)
        lam = lam[np.argsort(np.abs(lam))][2:]  # the two smallest are the rigid body's (0, and b's decay)
        pairs = lam[lam.imag > 1e-9 * np.abs(lam).max()]
        if len(pairs) != self.n - 1:
            raise ValueError(
                f"a chain of {self.n} disks has {self.n - 1} vibration modes, but {len(pairs)} oscillate: "
                "the others are damped past critical (c, b)"
            )
        omega = np.abs(pairs)
        order = np.argsort(omega)
        zeta = -pairs.real / np.abs(pairs)
        return omega[order], np.where(zeta < 1e-12, 0.0, zeta)[order]  # round-off of an undamped mode: 0

    def rigid_body_time(self, theta_f: float, umax: float) -> float:
        """Shortest move of the rigid chain (all disks one body, s): full torque, then friction
        alone decelerating (DESIGN.md §1 with ``J1 + J2`` → the sum of the inertias)."""
        fc = self.fc[0]
        if fc <= 0:
            return math.sqrt(4.0 * theta_f * sum(self.J) / umax)
        return math.sqrt(2.0 * theta_f * sum(self.J) * (1.0 / (umax - fc) + 1.0 / fc))

    def describe(self) -> str:
        """One line: n disks, their inertias, springs and friction, with units."""
        from twomass.core.quantity import fmt

        J = ", ".join(fmt(v, "N·m·s²", 3) for v in self.J)
        k = ", ".join(fmt(v, "N·m/rad", 3) for v in self.k)
        friction = [f"fc {fmt(self.fc[0], 'N·m', 3)}, fs {fmt(self.fs[0], 'N·m', 3)} on disk 1"]
        friction += [f"fc {fmt(fc, 'N·m', 3)}, fs {fmt(fs, 'N·m', 3)} on disk {i}"
                     for i, (fc, fs) in enumerate(zip(self.fc, self.fs, strict=True), start=1) if i > 1 and (fc or fs)]
        damping = [f"{name} {', '.join(fmt(v, 'N·m·s/rad', 3) for v in values)}"
                   for name, values in (("c", self.c), ("b", self.b)) if any(values)]
        return "; ".join([f"{self.n} disks: J {J}", f"k {k}", *damping, ", ".join(friction)])


def parameter_index(name: str, n: int) -> int:
    """0-based index of ``k2`` (spring 2) or ``J3`` (disk 3); ValueError naming what exists."""
    kind, digits = name[:1], name[1:]
    count = n - 1 if kind == "k" else n
    if kind not in ("k", "J") or not digits.isdigit() or not 1 <= int(digits) <= count:
        raise ValueError(f"robust to {name!r}: a chain of {n} disks has k1 … k{n - 1} and J1 … J{n}")
    return int(digits) - 1


def read_chain(path) -> tuple[Chain, dict, str]:
    """The chain of a plant file (either form: arrays, or the two-mass keys as two disks), its
    ``[design]`` move (``theta_f`` rad, ``umax`` N·m, ``T`` s, …) and its ``name`` (else the stem).

    Raises
    ------
    SchemaError
        The file's key, value and limit, as every plant file's (:mod:`twomass.core.schema.chain`).
    """
    from pathlib import Path

    from twomass.core.schema.base import read_toml, validate
    from twomass.core.schema.chain import ChainFile, is_chain

    path = Path(path)
    data = read_toml(path, "params file")
    if is_chain(data):
        record = validate(ChainFile, data, f"params file {path}")
        return Chain.from_record(record), record.design.given(), record.name or path.stem
    from twomass.plant.model import Parameters, plant_file

    record = plant_file(path)
    return Chain.from_parameters(Parameters(**record.fields())), record.design.given(), record.name or path.stem
