"""The ROS graph a launcher puts its nodes on: a private one unless told otherwise.

Private means a domain id reserved on this machine (a lock file that other launchers and test
runs respect, and a check that no DDS participant holds the id's ports) and discovery on
localhost only, so two launchers on one machine, or on one network, never see each other. An
explicit ``ROS_DOMAIN_ID`` (or ``--domain``) and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (or
``--network``) are respected.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

from balancing_ros.cli.domains import DomainReservation, reserve_domain

MAX_DOMAIN_ID = 232  # the largest id Fast DDS maps to valid UDP ports on Linux
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "SYSTEM_DEFAULT", "OFF")


@dataclass
class Graph:
    """A domain id and discovery range; holds the domain's reservation until released."""

    domain: int
    discovery: str
    reservation: DomainReservation | None = None

    def environment(self) -> dict[str, str]:
        """The variables a process needs to join this graph."""
        return {"ROS_DOMAIN_ID": str(self.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": self.discovery}

    def describe(self) -> str:
        """One line for the user: where the nodes are and how to watch them."""
        where = {"LOCALHOST": "localhost only", "SUBNET": "open to the local network"}.get(
            self.discovery, f"discovery {self.discovery}"
        )
        exports = " ".join(f"{k}={v}" for k, v in self.environment().items())
        private = " (a private domain)" if self.reservation is not None else ""
        return (
            f"nodes on ROS_DOMAIN_ID={self.domain}{private}, {where}; "
            f"export {exports} to watch with ros2 topic echo"
        )

    def release(self) -> None:
        if self.reservation is not None:
            self.reservation.release()


def choose_graph(
    domain: int | None = None,
    network: bool = False,
    environ: Mapping[str, str] = os.environ,
) -> Graph:
    """The graph for a launcher: ``domain`` or ``ROS_DOMAIN_ID``, else a reserved private id.

    Discovery: SUBNET with ``network``, else ``ROS_AUTOMATIC_DISCOVERY_RANGE`` when set, else
    LOCALHOST. ValueError for an id or range that is not valid; RuntimeError when no id is free.
    """
    if domain is None and environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        if not text.isdigit():
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not a domain id (0-{MAX_DOMAIN_ID})")
        domain = int(text)
    if domain is not None and not 0 <= domain <= MAX_DOMAIN_ID:
        raise ValueError(f"domain id {domain} is outside 0-{MAX_DOMAIN_ID}")
    discovery = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper() or "LOCALHOST"
    if network:
        discovery = "SUBNET"
    if discovery not in DISCOVERY_RANGES:
        known = ", ".join(DISCOVERY_RANGES)
        raise ValueError(f"ROS_AUTOMATIC_DISCOVERY_RANGE={discovery!r} is not one of {known}")
    if domain is not None:
        return Graph(domain, discovery)
    reservation = reserve_domain()
    return Graph(reservation.domain, discovery, reservation)
