"""The whole suite's set-up: the run's environment (tests/testenv.py) before anything else."""

from tests import testenv


def pytest_xdist_setupnodes(config, specs):
    """pytest-xdist's workers start from the environment before this run's: each draws its own."""
    testenv.restore()
