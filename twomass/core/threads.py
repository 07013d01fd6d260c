"""BLAS and OpenMP threads: how many each process uses, said in one place.

The design work here is small dense linear algebra (4×4 flows, SLSQP's
least-squares steps on a few hundred rows) and sparse LPs whose solvers do not
use BLAS.  Threads in the BLAS buy nothing on such sizes, and they cost twice:
on a busy machine they oversubscribe the cores (``twomass design --T 0.001
--exact`` took 22.8 s wall with OpenBLAS' default threads beside other work,
3.0 s with one), and a multi-threaded reduction sums in another order, so an
iterative answer (SLSQP's convergence in :func:`twomass.design.exact.refine`) can
change with the thread count.

Two rules, both from here:

* **Certified computations run with one BLAS thread** whatever the process
  has: :func:`single_threaded` wraps the minimum-time searches, the
  continuous refinement, minimax and the reversal MILP, so their answers are
  the same with 1, 2 or 4 threads (``tests/test_threads.py`` runs them under
  each and compares bit for bit).
* **Processes that already work in parallel use one thread each**:
  :func:`limit_process` is called by the ``twomass`` command, the notebooks'
  set-up and the test suite; :func:`child_env` is the environment given to
  Dask workers and subprocesses, set before their numpy loads.
  ``TWOMASS_BLAS_THREADS`` overrides the count for a process.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading

__all__ = ["ENV_VARS", "blas_threads", "child_env", "limit_process", "single_threaded", "one_thread"]

#: Environment variables the BLAS and OpenMP runtimes read when they load.
ENV_VARS = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

#: Set to a positive integer to give a process (and its children) that many BLAS threads.
OVERRIDE_VAR = "TWOMASS_BLAS_THREADS"

_lock = threading.Lock()
_depth = 0
_limiter = None
_controller = None


def blas_threads() -> int:
    """BLAS threads a twomass process uses: ``TWOMASS_BLAS_THREADS`` if set, else 1.

    Raises
    ------
    ValueError
        When ``TWOMASS_BLAS_THREADS`` is not a positive integer (named, with its value).
    """
    raw = os.environ.get(OVERRIDE_VAR)
    if raw is None or raw == "":
        return 1
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{OVERRIDE_VAR} must be a positive integer, got {raw!r}")
    return n


def child_env(base: dict | None = None, threads: int | None = None) -> dict:
    """An environment for a child process whose BLAS and OpenMP use ``threads`` (default :func:`blas_threads`)."""
    env = dict(os.environ if base is None else base)
    n = str(blas_threads() if threads is None else int(threads))
    env.update({name: n for name in ENV_VARS})
    return env


def _get_controller():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()  # ~10 ms: the loaded libraries, once
    return _controller


def limit_process(threads: int | None = None) -> int:
    """Limit this process's BLAS/OpenMP pools (and its future children) to ``threads``; returns it.

    For entry points (the command, a notebook's set-up, the test suite), not
    for library code: it changes the process, and is not undone.
    """
    import sys

    n = blas_threads() if threads is None else int(threads)
    for name in ENV_VARS:  # children, and libraries not loaded yet, read these when they load
        os.environ[name] = str(n)
    os.environ[OVERRIDE_VAR] = str(n)
    if "numpy" in sys.modules or "scipy" in sys.modules:  # loaded already: limit their pools now
        global _controller
        _controller = None  # libraries loaded since the last look
        _get_controller().limit(limits=n)
    return n


@contextlib.contextmanager
def one_thread():
    """The block runs with one BLAS/OpenMP thread; the limit before it comes back afterwards.

    Nested and concurrent uses (the search's pair runs in two threads) share one
    limit, taken by the first to enter and given back by the last to leave.
    """
    global _depth, _limiter
    with _lock:
        if _depth == 0:
            _limiter = _get_controller().limit(limits=1)
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None


def single_threaded(func):
    """Decorator: ``func`` runs inside :func:`one_thread` (its answer independent of BLAS threads)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_thread():
            return func(*args, **kwargs)

    return wrapper
