"""The suite's tiers: tests that start processes are marked, and the fast tier proves it.

A test that uses a fixture giving it a ROS domain of its own (``ros_env`` and the fixtures
built on it) or ``commands`` is marked ``processes`` at collection; a module that starts
processes some other way marks itself (``pytestmark = pytest.mark.processes``). ``make check``
runs ``-m "not processes and not stress" --fast-tier``: there, a test that starts a process
anyway fails, so a missing marker cannot hide a slow test in the fast tier.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator

import pytest

PROCESS_FIXTURES = frozenset(
    {"ros_env", "module_ros_env", "processes", "module_processes", "commands"}
)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fast-tier",
        action="store_true",
        help="fail any test that starts a process (the fast tier must start none)",
    )


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if PROCESS_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.processes)


@pytest.fixture(autouse=True)
def _no_process_in_fast_tier(request: pytest.FixtureRequest) -> Iterator[None]:
    if not request.config.getoption("--fast-tier"):
        yield
        return
    original = subprocess.Popen.__init__

    def refuse(self: subprocess.Popen, args: object, *rest: object, **kwargs: object) -> None:
        raise AssertionError(
            f"{request.node.nodeid} starts a process ({args!r}) but is not marked "
            "'processes': mark it (pytestmark = pytest.mark.processes)"
        )

    subprocess.Popen.__init__ = refuse  # type: ignore[method-assign]
    try:
        yield
    finally:
        subprocess.Popen.__init__ = original  # type: ignore[method-assign]
