"""SIGTERM handled as Ctrl-C by long commands, so that both stop the same way: the work done is
kept and one line says how to continue.

>>> with terminate_as_interrupt():   # doctest: +SKIP
...     run_batches()               # SIGTERM here raises KeyboardInterrupt, once
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["terminate_as_interrupt"]


@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt, once (a second one waits for the work done to be written),
    while the block runs (main thread only; elsewhere the handler stays as it was)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def handler(signum, frame):
        if not fired:
            fired.append(signum)
            raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
