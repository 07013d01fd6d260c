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


@pytest.fixture
def cli():
    """Run the ``twomass`` command in a subprocess: ``cli("rig", "run", ...)``."""
    import os
    import subprocess
    import sys

    def run(*args, timeout=120):
        return subprocess.run(
            [sys.executable, "-m", "twomass.cli", *map(str, args)],
            capture_output=True,
            text=True,
            env=dict(os.environ, MPLBACKEND="Agg"),
            timeout=timeout,
        )

    return run
