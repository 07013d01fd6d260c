"""One exact step of the stick–slip plant at a time, fast enough for a 1 ms loop.

:func:`twomass.plant.simulate.simulate` integrates a whole profile; a virtual rig
needs the opposite shape: the state after *one* held set-point of duration
``D`` (s), many thousand times, each in a few tens of microseconds.  The
physics is the same (sliding forward, sliding backward and stuck are linear
with constant forcing; events are roots of the exact solution), computed
differently, so the two are an independent check of each other:

1. the duration is split into ``n`` equal sub-steps no longer than
   :data:`SUB_STEP` (0.5 ms); the exact flow of one sub-step (a matrix
   exponential) and its powers are computed once per duration and cached, so
   a step is one stacked matrix product;
2. a step far from any event (the velocity of inertia 1, or the margin to
   break-away, exceeds twice what the end-point rates could spend over the
   step) is one matrix-vector product; otherwise
   each sub-step is screened for an event: the signed velocity of inertia 1
   (sliding) or the margin ``fs - |usum|`` (stuck) is non-positive at its end,
   or a cubic Hermite bound through the end values and slopes dips below zero;
3. a screened sub-step is looked at closely through the Taylor series of the
   exact solution about its start (degree :data:`TAYLOR_DEGREE`; over 0.5 ms
   the truncation error is below 1e-20 of the state for Table I), its first
   root located with Brent's method, the mode switched as in
   :func:`twomass.plant.simulate.simulate` (stick, break-away, reversal), and the
   rest of the step continued from the event.

Friction levels come from a :class:`~twomass.plant.simulate.Friction` evaluated at
the angle where the step starts and held for the step, as the simulator holds
them for each input sample.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np
from scipy.linalg import expm

from twomass.plant.model import Parameters, state_space
from twomass.plant.simulate import SLIDE_BACK, SLIDE_FWD, STUCK, Friction, hermite_dip
from twomass.plant.taylor import DEGREE as TAYLOR_DEGREE
from twomass.plant.taylor import breakaway_root, first_root, scaled_powers

__all__ = ["Stepper", "SUB_STEP", "TAYLOR_DEGREE"]

#: Longest sub-step of the event screen, s.
SUB_STEP = 0.5e-3


class Stepper:
    """Advance the plant state exactly under a held torque.

    Parameters
    ----------
    params : Parameters
        Plant (its ``fc``, ``fs`` are the default friction).
    cache : int
        Durations whose sub-step flows are kept (least recently used dropped).

    Examples
    --------
    >>> from twomass import preset
    >>> st = Stepper(preset("table1"))
    >>> x = st.advance([0, 0, 0, 0], 3.8e-3, 5e-3)   # from rest, full torque for 5 ms
    >>> bool(x[2] > 0)
    True
    """

    def __init__(self, params: Parameters, cache: int = 64):
        self.params = params
        A, B = state_space(params)
        Ma = np.zeros((5, 5))  # augmented sliding flow: z = [x, w], w' = 0
        Ma[:4, :4] = A
        Ma[:4, 4] = B[:, 0]
        As = A.copy()
        As[0, :] = 0.0  # theta1 held
        As[2, :] = 0.0  # omega1 = 0
        self._M = {SLIDE_FWD: Ma, STUCK: As}
        self._pow = {m: scaled_powers(M, TAYLOR_DEGREE) for m, M in self._M.items()}
        self._grids: OrderedDict = OrderedDict()
        self._cache = cache
        self.events: list[tuple[float, str]] = []

    # -- public ----------------------------------------------------------------
    def advance(self, x, u: float, D: float, friction: Friction | None = None) -> np.ndarray:
        """State after holding torque ``u`` (N·m) for ``D`` (s) from state ``x``.

        Parameters
        ----------
        x : array_like, shape (4,)
            ``[theta1, theta2, omega1, omega2]``, rad and rad/s.
        u : float
            Motor torque, N·m.
        D : float
            Duration, s (positive).
        friction : Friction, optional
            Friction of this run (default the plant's ``fc``, ``fs``).

        Returns
        -------
        ndarray, shape (4,)
            The state at ``D``.  The events met on the way (time from the
            start of the step, s, and kind) are in :attr:`events`.
        """
        if not (math.isfinite(D) and D > 0):
            raise ValueError(f"D must be a positive duration (s), got {D!r}")
        fr = friction or Friction.of(self.params)
        x = np.array(x, dtype=float)
        self.events = []
        t = 0.0
        fc, fs = fr.at(x[0])
        mode = self._mode_at(x, u, fs)
        hold = False
        for _ in range(64):  # each turn ends in an event or the end of the step
            R = D - t
            if R <= 1e-15 * max(D, 1.0):
                return x
            if hold:  # fs = fc and |usum| = fs: no net torque, held to the end of the step
                return self._grid(STUCK, R)[-1] @ x
            if mode == STUCK:
                found = self._stuck_until_event(x, u, R, fs)
            else:
                found = self._slide_until_event(x, u, R, mode, fc)
            if found is None:
                return self._end
            tau, x = found
            t += tau
            mode, kind, hold = self._switch(x, u, fs, fc, mode, tau)
            self.events.append((t, kind))
        raise RuntimeError(f"Stepper: more than 64 events in one step of {D!r} s at x = {x.tolist()}")

    # -- modes -------------------------------------------------------------------
    def _usum(self, u, x):
        p = self.params
        return u - p.k * (x[..., 0] - x[..., 1]) - p.c * (x[..., 2] - x[..., 3]) - p.b1 * x[..., 2]

    def _mode_at(self, x, u, fs) -> int:
        if x[2] > 0:
            return SLIDE_FWD
        if x[2] < 0:
            return SLIDE_BACK
        us = self._usum(u, x)
        if abs(us) < fs:
            return STUCK
        return SLIDE_FWD if us > 0 else SLIDE_BACK

    def _switch(self, x, u, fs, fc, was, tau):
        """Mode after omega1 reached zero (or |usum| reached fs): kind of event, and a hold flag."""
        x[2] = 0.0
        us = self._usum(u, x)
        if was == STUCK:
            # |usum| reached fs here by construction: break away (rounding must not re-stick)
            return (SLIDE_FWD if us > 0 else SLIDE_BACK), "breakaway", False
        if abs(us) < fs:
            return STUCK, "stick", False
        s = SLIDE_FWD if us > 0 else SLIDE_BACK
        if s == was and tau == 0.0:
            return STUCK, "stick", True  # pushed on at zero velocity, yet no net torque (fs = fc)
        return s, ("touch" if s == was else "reversal"), False

    # -- flows -------------------------------------------------------------------
    def _grid(self, mode: int, D: float) -> np.ndarray:
        """Flows of the sub-step ends, stacked: shape (n, 5, 5) sliding or (n, 4, 4) stuck."""
        key = (mode, D)
        hit = self._grids.get(key)
        if hit is not None:
            self._grids.move_to_end(key)
            return hit
        n = max(1, math.ceil(D / SUB_STEP - 1e-9))
        E = expm(self._M[mode] * (D / n))
        out = np.empty((n, *E.shape))
        P = np.eye(E.shape[0])
        for i in range(n):
            P = E @ P
            out[i] = P
        self._grids[key] = out
        if len(self._grids) > self._cache:
            self._grids.popitem(last=False)
        return out

    def _taylor(self, mode: int, z) -> np.ndarray:
        """Coefficients c_j (rows) with z(tau) = sum_j c_j tau^j, for the flow of ``mode``."""
        return self._pow[mode] @ z  # (degree + 1, dim)

    def _slide_until_event(self, x, u, R, s, fc):
        """Slide with sign ``s`` for ``R`` s; the first zero of omega1, or None (then ``_end``)."""
        z = np.append(x, u - s * fc)
        G = self._grid(SLIDE_FWD, R)
        M = self._M[SLIDE_FWD]
        end = G[-1] @ z
        w0, w1 = s * z[2], s * end[2]
        a0, a1 = s * (M[2] @ z), s * (M[2] @ end)
        if min(w0, w1) - 2.0 * R * max(abs(a0), abs(a1)) > 0:  # far from a stop the whole step
            self._end = end[:4].copy()
            return None
        Z = G @ z  # (n, 5)
        n = len(Z)
        h = R / n
        w = s * np.concatenate([[x[2]], Z[:, 2]])
        a = s * (np.vstack([z, Z]) @ M[2])  # omega1' at the sub-step ends
        if w[0] == 0.0 and a[0] <= 0.0 and not self._pushed_on(z, s, a[0], fc):
            return 0.0, x.copy()  # at zero velocity and not pushed on: an event right here
        suspect = (w[1:] <= 0) | hermite_dip(w[:-1], w[1:], a[:-1], a[1:], h)
        for q in np.nonzero(suspect)[0]:
            start = z if q == 0 else Z[q - 1]
            c = s * self._taylor(SLIDE_FWD, start)[:, 2]
            tau = first_root(c, h)
            if tau is not None:
                zz = self._taylor(SLIDE_FWD, start).T @ tau ** np.arange(len(c))
                return q * h + tau, zz[:4].copy()
        self._end = Z[-1, :4].copy()
        return None

    def _pushed_on(self, z, s: int, a0: float, fc: float) -> bool:
        """At zero velocity with no net torque to rounding (``fs = fc``: a break-away leaves exactly
        none), yet the net torque growing (the spring winding on): the slide goes on. Without this
        the step chattered between stick and break-away at one instant (a heavy plant's run whose
        drawn fs was clipped to fc: more than 64 events in one step)."""
        p = self.params
        tol = 1e-9 * max(fc, abs(z[4] + s * fc), 1e-300) / p.J1  # rad/s², a billionth of the torques
        return abs(a0) <= tol and s * self._taylor(SLIDE_FWD, z)[2, 2] > 0

    def _stuck_until_event(self, x, u, R, fs):
        """Stay stuck for ``R`` s; the first time |usum| reaches fs, or None (then ``_end``)."""
        p = self.params
        G = self._grid(STUCK, R)
        Ms = self._M[STUCK]
        end = G[-1] @ x
        m0, m1 = fs - abs(self._usum(u, x)), fs - abs(self._usum(u, end))
        d0 = -p.k * (Ms[0] @ x - Ms[1] @ x) + p.c * (Ms[3] @ x)
        d1 = -p.k * (Ms[0] @ end - Ms[1] @ end) + p.c * (Ms[3] @ end)
        if min(m0, m1) - 2.0 * R * max(abs(d0), abs(d1)) > 0:  # far from break-away the whole step
            self._end = end.copy()
            return None
        X = G @ x  # (n, 4)
        n = len(X)
        h = R / n
        Y = np.vstack([x, X])
        us = self._usum(u, Y)
        Yd = Y @ self._M[STUCK].T
        dus = -p.k * (Yd[:, 0] - Yd[:, 1]) + p.c * Yd[:, 3]
        suspect = np.zeros(n, dtype=bool)
        for sign in (1.0, -1.0):  # margins fs - usum and fs + usum
            m, dm = fs - sign * us, -sign * dus
            suspect |= (m[1:] <= 0) | hermite_dip(m[:-1], m[1:], dm[:-1], dm[1:], h)
        for q in np.nonzero(suspect)[0]:
            start = Y[q]
            C = self._taylor(STUCK, start)  # (degree + 1, 4)
            tau = breakaway_root(C, u, fs, p.k, p.c, h)
            if tau is not None:
                xx = C.T @ tau ** np.arange(len(C))
                return q * h + tau, xx
        self._end = X[-1].copy()
        return None
