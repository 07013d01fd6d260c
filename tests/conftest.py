import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from twomass import DesignProblem, preset  # noqa: E402


@pytest.fixture(scope="session")
def table1():
    return preset("table1")


@pytest.fixture(scope="session")
def nominal(table1):
    return DesignProblem(table1)


@pytest.fixture(scope="session")
def robust(table1):
    return DesignProblem(table1, robust=("k",))
