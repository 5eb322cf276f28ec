"""ROS domain ids reserved on this machine: a lock file per id that every launcher, test run and
benchmark of this project respects, and a check that no DDS participant holds the id's ports.
"""

from __future__ import annotations

import errno
import fcntl
import os
import random
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# Fast DDS (RTPS) port mapping: a participant of domain D with participant id i takes the UDP
# metatraffic unicast port PB + DG * D + D1 + PG * i and the user-data port one above it.
_PB, _DG, _PG, _D1 = 7400, 250, 2, 10
_PARTICIPANTS_CHECKED = 32
DOMAIN_RANGE = (1, 101)  # ids 0 and 102-232 are left to the user's own systems


def domain_in_use(domain: int, participants: int = _PARTICIPANTS_CHECKED) -> bool:
    """True when a DDS participant on this machine holds a port of ``domain``.

    Checks the unicast discovery ports of the first ``participants`` participant ids; a port
    that cannot be bound is taken. Costs a few microseconds per port and creates no participant.
    """
    for pid in range(participants):
        port = _PB + _DG * domain + _D1 + _PG * pid
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("0.0.0.0", port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return True
                raise
    return False


@dataclass
class DomainReservation:
    """A ROS domain id held by this process (an flock on a lock file) until released."""

    domain: int
    _handle: Any  # the open lock file

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()  # closing the file drops the lock
            self._handle = None

    def __enter__(self) -> DomainReservation:
        return self

    def __exit__(self, *_: object) -> None:
        self.release()


def _lock_folder() -> Path:
    folder = Path(tempfile.gettempdir()) / f"balancing_ros-domains-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    return folder


def reserve_domain(
    low: int = DOMAIN_RANGE[0], high: int = DOMAIN_RANGE[1], rng: random.Random | None = None
) -> DomainReservation:
    """A domain id in [low, high] that no other reservation holds and no participant uses.

    Other processes of this project (test runs, launchers, benchmarks) skip a reserved id; any
    other ROS program is detected by its ports. The reservation lasts until ``release()`` or the
    end of the process. RuntimeError when every id of the range is taken.
    """
    candidates = list(range(low, high + 1))
    (rng or random.Random()).shuffle(candidates)
    folder = _lock_folder()
    for domain in candidates:
        handle = (folder / f"{domain}.lock").open("a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        if domain_in_use(domain):
            handle.close()
            continue
        return DomainReservation(domain, handle)
    raise RuntimeError(f"every ROS domain id from {low} to {high} is in use on this machine")


_held: list[DomainReservation] = []


def free_domain(low: int = DOMAIN_RANGE[0], high: int = DOMAIN_RANGE[1]) -> int:
    """A domain id reserved for the rest of this process (so benchmarks meet no other system)."""
    reservation = reserve_domain(low, high)
    _held.append(reservation)
    return reservation.domain
