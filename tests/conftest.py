from twomass.core.threads import limit_process

limit_process()  # one BLAS thread in the suite and its subprocesses (before numpy loads)

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import pytest  # noqa: E402

from twomass import DesignProblem, preset  # noqa: E402


@pytest.fixture(scope="session")
def table1():
    return preset("table1")


@pytest.fixture(scope="session")
def nominal(table1):
    return DesignProblem(table1, theta_f=1.0, umax=3.8e-3)


@pytest.fixture(scope="session")
def robust(table1):
    return DesignProblem(table1, theta_f=1.0, umax=3.8e-3, robust=("k",))


@pytest.fixture
def rig_sim(tmp_path):
    """Start ``twomass rig-sim`` in another process; call with its options, get its port."""
    import os
    import subprocess
    import sys
    import time

    procs = []

    def start(*args):
        port_file = tmp_path / f"port{len(procs)}"
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "twomass.cli",
                "rig-sim",
                *args,
                "--port-file",
                str(port_file),
                "--duration",
                "120",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=dict(os.environ, MPLBACKEND="Agg"),
        )
        procs.append(proc)
        deadline = time.monotonic() + 20
        while not port_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        return port_file.read_text().strip()

    yield start
    for proc in procs:
        proc.terminate()
        proc.wait(timeout=10)


#: Commands the ``cli`` fixture runs in the test's own process: they touch no hardware, install no
#: signal handlers and leave no process state behind. The rig commands, identify, loop and rig-sim
#: run as real subprocesses, and tests/test_cli.py runs its contract through the entry point.
IN_PROCESS = ("design", "simulate", "analyze", "sweep", "compare", "feedback", "monte-carlo")


def _in_process(args):
    """``twomass.cli.main(args)`` here, as a subprocess would see it: exit code, stdout, stderr.

    Python prints a warning on a process's stderr; here it is recorded and written there, so a test
    of "one line on stderr" sees what a user would. An uncaught exception is a traceback and exit 1.
    """
    import contextlib
    import io
    import subprocess
    import traceback
    import warnings

    from twomass.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")  # what python shows without -W
            try:
                code = main(args)
            except SystemExit as exc:  # argparse's --help and usage errors
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except Exception:  # noqa: BLE001 - a crash is the result under test
                traceback.print_exc()
                code = 1
        for w in caught:
            err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    return subprocess.CompletedProcess(["twomass", *args], code, out.getvalue(), err.getvalue())


@pytest.fixture
def cli():
    """Run the ``twomass`` command: ``cli("design", ...)`` gives its returncode, stdout and stderr.

    The :data:`IN_PROCESS` commands run in this process through ``twomass.cli.main``, the function the
    entry point calls (a fresh interpreter costs seconds of imports on a busy machine); the others in
    a subprocess, with ``timeout`` s.
    """
    import os
    import subprocess
    import sys

    def run(*args, timeout=120):
        args = [str(a) for a in args]
        if args[:1] and args[0] in IN_PROCESS:
            return _in_process(args)
        return subprocess.run(
            [sys.executable, "-m", "twomass.cli", *args],
            capture_output=True,
            text=True,
            env=dict(os.environ, MPLBACKEND="Agg"),
            timeout=timeout,
        )

    return run
