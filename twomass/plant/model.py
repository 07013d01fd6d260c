"""Plant model of the two-mass torsional oscillator with friction.

The plant (../shared/DESIGN.md §1) is two inertias joined by a torsional spring;
the motor torque ``u`` and the friction ``f`` act on inertia 1::

    J1*theta1'' + k*(theta1 - theta2) + c*(omega1 - omega2) + b1*omega1 = u - f
    J2*theta2'' - k*(theta1 - theta2) - c*(omega1 - omega2)             = 0

State ``x = [theta1, theta2, omega1, omega2]`` in rad and rad/s; SI units
throughout.  While ``omega1 > 0`` the Coulomb friction is the constant bias
``fc`` and the plant is linear: ``x' = A x + B (u - fc)``.  This module holds
the parameter object, the continuous and zero-order-hold state space, the
condensed ("ARMA") matrices of the paper's eqs. 3-7, sensitivity augmentation
(DESIGN.md §3) and a few closed forms.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twomass.core.limits import check_step
from twomass.core.schema.plant import PLANT_UNITS

__all__ = [
    "Parameters",
    "DATA_DIR",
    "preset",
    "presets",
    "preset_path",
    "state_space",
    "to_statespace",
    "zoh",
    "Condensed",
    "condensed",
    "natural_frequencies",
    "rigid_body_time",
    "SENSITIVITY_PARAMETERS",
    "sensitivity_system",
    "sensitivity_blocks",
    "state_names",
]

#: The repository's data folder (run sets, identified parameters) in a source checkout.
DATA_DIR = Path(__file__).resolve().parents[2] / "data"
#: Parameter presets, shipped inside the package (package data).
PRESETS_DIR = Path(__file__).resolve().parents[1] / "data"

#: Units of each parameter field, used in messages and in saved TOML.
UNITS = PLANT_UNITS

#: Parameters the sensitivity augmentation accepts.
SENSITIVITY_PARAMETERS = ("J1", "J2", "k")

STATE_NAMES = ("theta1", "theta2", "omega1", "omega2")


@dataclass(frozen=True)
class Parameters:
    """Physical parameters of the two-mass plant.

    Parameters
    ----------
    J1 : float
        Inertia of the driven mass (motor side, friction acts here), N·m·s².
    J2 : float
        Inertia of the load mass, N·m·s².
    k : float
        Torsional spring stiffness, N·m/rad.
    fc : float
        Coulomb (sliding) friction torque on inertia 1, N·m.
    fs : float
        Static (break-away) friction torque on inertia 1, N·m; ``fs >= fc``.
    c : float, optional
        Viscous damping of the spring, N·m·s/rad.  Default 0 (the design model
        of the paper ignores damping; identification may estimate it).
    b1 : float, optional
        Viscous friction on inertia 1, N·m·s/rad.  Default 0.

    Raises
    ------
    ValueError
        On a non-finite value, a non-positive inertia or stiffness, a negative
        friction or damping, or ``fs < fc``; the message names the field.
    """

    J1: float
    J2: float
    k: float
    fc: float
    fs: float
    c: float = 0.0
    b1: float = 0.0

    def __post_init__(self) -> None:
        from twomass.core.schema.base import validate
        from twomass.core.schema.plant import PlantFields

        given = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        checked = validate(PlantFields, given, "plant")  # the one declaration of the fields' rules
        for name in given:
            object.__setattr__(self, name, float(getattr(checked, name)))

    def __str__(self) -> str:
        """The fields with their units, 4 significant digits (``repr`` keeps every digit)."""
        from twomass.core.quantity import fmt

        shown = [
            f"{f.name} {fmt(getattr(self, f.name), UNITS[f.name])}"
            for f in dataclasses.fields(self)
            if f.name in ("J1", "J2", "k", "fc", "fs") or getattr(self, f.name)
        ]
        return ", ".join(shown)

    def _repr_pretty_(self, printer, cycle) -> None:  # IPython: a cell's value reads as __str__
        printer.text(str(self))

    # -- convenience -----------------------------------------------------
    @property
    def J(self) -> float:
        """Total inertia ``J1 + J2``, N·m·s²."""
        return self.J1 + self.J2

    def replace(self, **changes: float) -> Parameters:
        """Return a copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown parameter field(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Fields as a plain ``dict`` (SI units)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Parameters:
        """Build from a mapping; keys other than the fields are ignored."""
        names = {f.name for f in dataclasses.fields(cls)}
        missing = [n for n in ("J1", "J2", "k", "fc", "fs") if n not in data]
        if missing:
            raise ValueError(f"missing parameter field(s): {', '.join(missing)}")
        return cls(**{k: v for k, v in data.items() if k in names})

    @classmethod
    def from_toml(cls, path: str | Path) -> Parameters:
        """Load parameters from a plant file (:class:`twomass.core.schema.plant.PlantFile`), strictly.

        Every field must be a number (``true`` is not 1.0); other keys must be
        the known metadata (``name``, ``description``, ``source``, the
        identification's ``ci95_*`` and ``rms_residual_counts``, the
        ``[design]`` table, the ``[identified]`` table of ``identify --from-runs``);
        anything else is refused, naming the file and the key.
        """
        return cls(**plant_file(path).fields())

    def to_toml(self, path: str | Path | None = None, **extra: str) -> str:
        """Write the parameters as TOML (and return the text).

        Parameters
        ----------
        path : path-like, optional
            File to write; if omitted only the text is returned.
        **extra : str
            Extra top-level string entries (e.g. ``name``, ``source``).
        """
        lines = [f"{key} = {_toml_str(value)}" for key, value in extra.items()]
        for f in dataclasses.fields(self):
            lines.append(f"{f.name} = {getattr(self, f.name)!r}  # {UNITS[f.name]}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; ``ValueError`` naming ``what`` and the path when missing or invalid."""
    from twomass.core.schema.base import read_toml as read

    return read(path, what)


def plant_file(path: str | Path):
    """The plant file at ``path``, validated (:class:`twomass.core.schema.plant.PlantFile`).

    A file in the chain's array form (``J = [J1, J2]``, ``k = [k]``, :mod:`twomass.core.schema.chain`)
    with two disks is the same plant and reads the same; with more disks it is refused here, by
    name (only ``twomass design`` and :mod:`twomass.design.chain` take chains so far).
    """
    from twomass.core.schema.base import SchemaError, validate
    from twomass.core.schema.chain import ChainFile, is_chain
    from twomass.core.schema.plant import PlantFile

    data, where = read_toml(path, "params file"), f"params file {path}"
    if is_chain(data):
        chain = validate(ChainFile, data, where)
        if len(chain.J) != 2:
            raise SchemaError(
                f"{where}: a chain of {len(chain.J)} disks; this command takes two disks (only twomass design "
                "designs chains so far)"
            )
        data = _two_mass_form(chain, where)
    return validate(PlantFile, data, where)


def _two_mass_form(chain, where: str) -> dict:
    """A two-disk chain file as the two-mass keys (friction on disk 2 refused: the plant has none)."""
    from twomass.core.schema.base import SchemaError
    from twomass.plant.chain import Chain

    c = Chain.from_record(chain)
    if c.fc[1] or c.fs[1] or c.b[1]:
        raise SchemaError(f"{where}: friction on disk 2; the two-mass plant has friction on disk 1 only")
    data = chain.model_dump(exclude_none=True, exclude={"J", "k", "c", "b", "fc", "fs"})
    return {**data, "J1": c.J[0], "J2": c.J[1], "k": c.k[0], "fc": c.fc[0], "fs": c.fs[0], "c": c.c[0], "b1": c.b[0]}


def _plain(value):
    """A numpy scalar as the Python number it holds (the schema takes Python numbers)."""
    return value.item() if isinstance(value, np.generic) else value


def _toml_str(value: str) -> str:
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def preset_path(name: str) -> Path:
    """The TOML of a preset shipped with the package; presets are named, never paths."""
    if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}", name)):
        raise ValueError(
            f"preset must be a name (letters, digits, _ and -), got {name!r}; "
            f"available: {', '.join(presets())}; for a file use --params FILE.toml"
        )
    candidate = PRESETS_DIR / f"{name}.toml"
    if candidate.is_file():
        return candidate
    raise ValueError(f"unknown preset {name!r}; available: {', '.join(presets()) or 'none'}")


def presets() -> list[str]:
    """Names of the parameter presets shipped with the package (``twomass/data/``)."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.toml"))


def preset(name: str = "table1") -> Parameters:
    """Load a preset by name (``"table1"`` is the paper's Table I)."""
    return Parameters.from_toml(preset_path(name))


def preset_design(name: str = "table1") -> dict[str, float]:
    """Design values stored with a preset (``theta_f``, ``umax``, ``T``, ...)."""
    return design_table(preset_path(name))


#: Keys of a parameters file's ``[design]`` table, with their units.
DESIGN_KEYS = {
    "theta_f": "rad",
    "umax": "N·m",
    "umin": "N·m",
    "T": "s",
    "hardware_period": "s",
}


def identified_table(path: str | Path) -> dict:
    """The ``[identified]`` table of a parameters file (``{}`` when it has none), checked.

    ``twomass identify --from-runs`` writes it
    (:meth:`twomass.identification.runfit.LearnedPlant.to_toml`); ``design --for-spread``
    reads its ``spread`` (:func:`twomass.identification.runfit.spread_ranges`).

    Raises
    ------
    ValueError
        When the table is malformed (names the file and the key).
    """
    table = plant_file(path).identified
    return {
        **table.model_dump(exclude_none=True, exclude={"spread"}),
        **({"spread": {k: s.model_dump(exclude_none=True) for k, s in table.spread.items()}} if table.spread else {}),
    }


def design_table(path: str | Path) -> dict[str, float]:
    """The ``[design]`` table of a parameters file, checked; ``{}`` when it has none.

    Keys: ``theta_f`` (target angle, rad), ``umax`` and ``umin`` (torque
    limits, N·m), ``T`` (LP step, s) and ``hardware_period`` (the rig's
    period, s) (:class:`twomass.core.schema.plant.DesignTable`).  Each must be a
    finite number (``T``, ``hardware_period`` and ``umax`` positive); any other
    key is refused, naming it and the file.
    """
    return plant_file(path).design.given()


# -- state space -------------------------------------------------------------
def _matrices(J1, J2, k, c, b1):
    """Continuous A (4x4) and B (4x1); works for complex arguments (complex step)."""
    dtype = np.result_type(J1, J2, k, c, b1, float)
    A = np.zeros((4, 4), dtype=dtype)
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    A[2, 0] = -k / J1
    A[2, 1] = k / J1
    A[2, 2] = -(c + b1) / J1
    A[2, 3] = c / J1
    A[3, 0] = k / J2
    A[3, 1] = -k / J2
    A[3, 2] = c / J2
    A[3, 3] = -c / J2
    B = np.zeros((4, 1), dtype=dtype)
    B[2, 0] = 1.0 / J1
    return A, B


def state_space(params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time matrices of the sliding (``omega1 > 0``) plant.

    Returns
    -------
    A : ndarray, shape (4, 4)
        State matrix, 1/s and 1/s² entries.
    B : ndarray, shape (4, 1)
        Input matrix for the net torque ``u - fc`` (N·m), entries in 1/(N·m·s²).
    """
    p = params
    return _matrices(p.J1, p.J2, p.k, p.c, p.b1)


def state_names(wrt: tuple[str, ...] = (), order: int = 1) -> list[str]:
    """Names of the (possibly sensitivity-augmented) state vector (blocks as :func:`sensitivity_blocks`)."""
    names = list(STATE_NAMES)
    for p, q in sensitivity_blocks(wrt, order):
        names += [f"d{s}/d{p}" if q == 1 else f"d2{s}/d{p}2" for s in STATE_NAMES]
    return names


def to_statespace(params: Parameters, dt: float | None = None):
    """Export the sliding plant as a python-control ``StateSpace``.

    Input is the net torque ``u - fc`` (N·m); outputs are the four states and
    the spring torque ``k*(theta1 - theta2)`` (N·m).  With ``dt`` (s) the
    exact zero-order-hold discretisation is returned instead.
    """
    import control

    A, B = state_space(params)
    C = np.vstack([np.eye(4), [[params.k, -params.k, 0.0, 0.0]]])
    D = np.zeros((5, 1))
    sys = control.ss(
        A,
        B,
        C,
        D,
        inputs=["u_net"],
        outputs=[*STATE_NAMES, "spring_torque"],
        states=list(STATE_NAMES),
        name="twomass",
    )
    if dt is not None:
        Ad, Bd = zoh(A, B, dt)
        sys = control.ss(
            Ad,
            Bd,
            C,
            D,
            dt,
            inputs=sys.input_labels,
            outputs=sys.output_labels,
            states=sys.state_labels,
            name="twomass_zoh",
        )
    return sys


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation with step ``T`` (s).

    Uses the block matrix exponential ``expm([[A, B], [0, 0]] T)``.
    """
    T = check_step(T)
    from scipy.linalg import expm  # here, not at the top: the CLI checks Parameters before SciPy loads

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True)
class Condensed:
    """Condensed ("ARMA") form of the paper's eqs. 3-7 for ``x(1) = 0``.

    ``x(N+1) = Phi x(1) + Gamma (u - fc)`` (eqs. 3-6) and the velocity rows
    ``omega1(j) = V[j-1] (u - fc)`` for ``j = 1..N`` (eq. 7: row 1 is zero,
    the paper puts ``u(1) >= fs`` there).

    Attributes
    ----------
    Phi : ndarray (n, n)
        ``Ad**N``.
    Gamma : ndarray (n, N)
        Columns ``Ad**(N-j) Bd``, j = 1..N (rad or rad/s per N·m).
    V : ndarray (N, N)
        Lower-triangular Toeplitz matrix of Markov parameters ``C Ad**i Bd``
        with ``C`` selecting ``omega1`` (rad/s per N·m); dense, O(N²).
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    V: np.ndarray


def condensed(Ad: np.ndarray, Bd: np.ndarray, N: int, output: int = 2) -> Condensed:
    """Build the condensed matrices of the paper for horizon ``N`` samples.

    Parameters
    ----------
    Ad, Bd : ndarray
        Discrete state and input matrices (see :func:`zoh`).
    N : int
        Number of input samples.
    output : int
        State index whose rows form ``V`` (2 = ``omega1``).
    """
    n = Ad.shape[0]
    Gamma = np.empty((n, N))
    col = Bd[:, 0].copy()
    markov = np.empty(N)
    for i in range(N):  # col = Ad**i Bd
        Gamma[:, N - 1 - i] = col
        markov[i] = col[output]
        col = Ad @ col
    V = np.zeros((N, N))
    for j in range(1, N):  # omega1(j+1) = sum_{i<=j} markov[j-i] u_net(i)
        V[j, :j] = markov[j - 1 :: -1]
    return Condensed(np.linalg.matrix_power(Ad, N), Gamma, V)


def natural_frequencies(params: Parameters) -> np.ndarray:
    """Undamped natural frequencies, rad/s: the rigid mode (0) and the flexible one."""
    w = math.sqrt(params.k * (1.0 / params.J1 + 1.0 / params.J2))
    return np.array([0.0, w])


def rigid_body_time(
    params: Parameters, theta_f: float, umax: float, umin: float = 0.0, fc: float | None = None
) -> float:
    """Lower bound on the maneuver time, s.

    The centre of mass moves like a rigid body of inertia ``J1 + J2`` under
    ``u - fc`` while ``omega1 > 0``; the fastest rest-to-rest move over
    ``theta_f`` (rad) accelerates with ``umax - fc`` and decelerates with
    ``fc - umin`` (N·m)::

        tf >= sqrt(2*theta_f*(J1+J2)*(1/(umax-fc) + 1/(fc-umin)))

    Returns ``inf`` when one of the two torques is not positive (no motion or
    no way to stop).
    """
    fc = params.fc if fc is None else fc
    acc, dec = umax - fc, fc - umin
    if acc <= 0 or dec <= 0 or theta_f <= 0:
        return math.inf
    return math.sqrt(2.0 * theta_f * params.J * (1.0 / acc + 1.0 / dec))


# -- sensitivity ---------------------------------------------------------------
def _derivative(params: Parameters, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Exact dA/dp and dB/dp by the complex-step method (no cancellation error)."""
    values = {f: getattr(params, f) for f in ("J1", "J2", "k", "c", "b1")}
    h = 1e-30 * max(abs(values[name]), 1.0)
    values[name] = values[name] + 1j * h
    A, B = _matrices(**values)
    return A.imag / h, B.imag / h


def _second_derivative(params: Parameters, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Exact d²A/dp² and d²B/dp²: A and B are linear in k (zero), and each entry that holds an
    inertia J is ``a / J``, whose second derivative is ``-2/J`` times its first."""
    dA, dB = _derivative(params, name)
    if name == "k":
        return np.zeros_like(dA), np.zeros_like(dB)
    J = getattr(params, name)
    return -2.0 * dA / J, -2.0 * dB / J


#: Orders of sensitivity the augmentation builds: 1 (dx/dp) or 2 (dx/dp and d²x/dp²).
SENSITIVITY_ORDERS = (1, 2)


def sensitivity_blocks(wrt: tuple[str, ...] | list[str] = (), order: int = 1) -> list[tuple[str, int]]:
    """The augmented model's sensitivity blocks, in state order: ``(p, 1)`` for every parameter,
    then ``(p, 2)`` for every parameter at order 2.  Block ``i`` (1-based) holds states
    ``4 i .. 4 i + 3``."""
    if order not in SENSITIVITY_ORDERS:
        raise ValueError(f"robust order must be 1 or 2, got {order!r}")
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    return [(p, 1) for p in wrt] + ([(p, 2) for p in wrt] if order == 2 else [])


def sensitivity_system(
    params: Parameters, wrt: str | tuple[str, ...] | list[str] = ("k",), order: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Plant augmented with sensitivity states ``xs_p = dx/dp`` (DESIGN.md §3), and at order 2
    ``xss_p = d²x/dp²``.

    ``xs_p' = A xs_p + (dA/dp) x + (dB/dp)(u - fc)`` for each parameter p, and
    ``xss_p' = A xss_p + 2 (dA/dp) xs_p + (d²A/dp²) x + (d²B/dp²)(u - fc)``.  Both stay linear in
    ``u``: zeroing the second-order vibration at tf too is the LP's analogue of a ZVD shaper
    (residual third order in the error of p instead of second).

    Parameters
    ----------
    params : Parameters
    wrt : str or sequence of str
        Parameters among ``J1``, ``J2``, ``k``; several give a block for each.
    order : int, optional
        1 (default) or 2; the blocks are :func:`sensitivity_blocks`.

    Returns
    -------
    A_aug : ndarray, shape (4*(1+m), 4*(1+m))
        ``m`` blocks: the number of parameters, twice it at order 2.
    B_aug : ndarray, shape (4*(1+m), 1)
    """
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    for name in wrt:
        if name not in SENSITIVITY_PARAMETERS:
            raise ValueError(
                f"robust parameter must be one of {', '.join(SENSITIVITY_PARAMETERS)}, got {name!r}"
            )
    if len(set(wrt)) != len(wrt):
        raise ValueError(f"robust parameters repeat: {', '.join(wrt)}")
    blocks = sensitivity_blocks(wrt, order)
    A, B = state_space(params)
    n = 4 * (1 + len(blocks))
    A_aug = np.zeros((n, n))
    B_aug = np.zeros((n, 1))
    A_aug[:4, :4] = A
    B_aug[:4] = B
    for i, (name, q) in enumerate(blocks, start=1):
        sl = slice(4 * i, 4 * i + 4)
        A_aug[sl, sl] = A
        if q == 1:
            dA, dB = _derivative(params, name)
            A_aug[sl, :4] = dA
        else:
            first = 4 * (1 + wrt.index(name))
            dA, _ = _derivative(params, name)
            ddA, dB = _second_derivative(params, name)
            A_aug[sl, first : first + 4] = 2.0 * dA
            A_aug[sl, :4] = ddA
        B_aug[sl] = dB
    return A_aug, B_aug
