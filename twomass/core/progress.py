"""Progress bars for long work (tqdm: a bar in the terminal, a widget in a notebook).

The experiment runner reports ``progress(run, sample, samples_per_run)``;
:func:`run_bar` turns that into one tqdm bar over all samples of all runs.
"""

from __future__ import annotations

__all__ = ["run_bar", "RunBar", "Ticker"]


class RunBar:
    """A ``progress(run, sample, samples_per_run)`` callback drawing one tqdm bar.

    Parameters
    ----------
    runs : int
        Runs planned.
    desc : str
        Label of the bar.
    notebook : bool or None
        Force the notebook widget (True) or the terminal bar (False); None:
        ``tqdm.auto`` decides.
    **tqdm_kw
        Passed to tqdm (``file=``, ``disable=``, ...).
    """

    def __init__(self, runs: int, desc: str = "runs", notebook: bool | None = None, **tqdm_kw):
        if notebook is None:
            from tqdm.auto import tqdm
        elif notebook:
            from tqdm.notebook import tqdm
        else:
            from tqdm import tqdm
        self._tqdm = tqdm
        self.runs = runs
        self.desc = desc
        self.kw = tqdm_kw
        self.bar = None
        self._done = 0  # samples of finished runs

    def __call__(self, run: int, sample: int, per_run: int) -> None:
        if self.bar is None:
            self.bar = self._tqdm(total=self.runs * per_run, desc=self.desc, unit="sample", **self.kw)
        self.bar.set_postfix_str(f"run {run + 1}/{self.runs}", refresh=False)
        self.bar.n = min(run * per_run + sample, self.bar.total)
        self.bar.refresh()
        if sample >= per_run and run + 1 >= self.runs:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_bar(runs: int, desc: str = "runs", **kw) -> RunBar:
    """A tqdm progress callback for :func:`twomass.rig.runner.run_experiment` (see :class:`RunBar`)."""
    return RunBar(runs, desc, **kw)


class Ticker:
    """``progress(done, total)`` for long work: a tqdm bar when ``stream`` is a terminal, else one
    line every ``every`` seconds (and at the end), so a log shows it is moving.

    Parameters
    ----------
    desc : str
        What is counted (``"plants"``).
    stream : file, optional
        Where it writes (default ``sys.stderr``).
    every : float
        Seconds between lines when not on a terminal.
    """

    def __init__(self, desc: str, stream=None, every: float = 5.0):
        import sys
        import time

        self.desc, self.stream, self.every = desc, stream or sys.stderr, every
        self._clock = time.monotonic
        self._last = None
        self.bar = None
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, done: int, total: int) -> None:
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc=self.desc, unit=self.desc.split()[-1], file=self.stream)
            self.bar.n = done
            self.bar.refresh()
            if done >= total:
                self.close()
            return
        now = self._clock()
        if self._last is None or now - self._last >= self.every or done >= total:
            print(f"{self.desc}: {done} of {total} ({100 * done / total:.0f} %)", file=self.stream, flush=True)
            self._last = now

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
