"""What a Dask worker loads before its first task: the design and simulation stack.

A sweep's cell takes about 0.1 s on Table I at 5 ms, and a fresh worker's first
cell would spend a second or two more importing SciPy's optimisers, HiGHS and
the package.  Loaded here, while the cluster starts (``dask_client`` passes it
as the workers' ``preload``), that cost is the cluster's start-up, paid once,
and not charged to the first cells.  On a cluster of your own start each worker
with ``dask worker tcp://HOST:8786 --nthreads 1 --preload twomass.scale.worker``.
"""

from __future__ import annotations

import scipy.linalg  # noqa: F401 - loaded for the tasks, not used here
import scipy.optimize  # noqa: F401

import twomass.design.search  # noqa: F401
import twomass.plant.simulate  # noqa: F401
