"""Domain reservation: ids held by another reservation or used by a participant are skipped."""

from __future__ import annotations

import random
import subprocess
import sys

import pytest

from balancing_dev.ros_env import domain_in_use, isolated_env, reserve_domain


def test_reservations_are_distinct_and_released() -> None:
    first = reserve_domain(40, 41, rng=random.Random(0))
    second = reserve_domain(40, 41, rng=random.Random(0))
    assert {first.domain, second.domain} == {40, 41}
    try:
        reserve_domain(40, 41)
    except RuntimeError as exc:
        assert "from 40 to 41" in str(exc)
    else:
        raise AssertionError("a third reservation of two ids succeeded")
    first.release()
    again = reserve_domain(40, 41)
    assert again.domain == first.domain
    again.release()
    second.release()


@pytest.mark.processes
def test_a_domain_with_a_participant_is_in_use(tmp_path) -> None:
    with reserve_domain() as reservation:
        domain = reservation.domain
        assert not domain_in_use(domain)
        code = "import rclpy, time; rclpy.init(); n = rclpy.create_node('holder'); time.sleep(60)"
        proc = subprocess.Popen([sys.executable, "-c", code], env=isolated_env(domain))
        try:
            assert spin_until_in_use(domain), "the participant's ports were not seen"
            reservation.release()  # now only the participant's ports keep the id taken
            try:
                reserve_domain(domain, domain)
            except RuntimeError:
                pass
            else:
                raise AssertionError("a used domain was reserved")
        finally:
            proc.kill()
            proc.wait()


def spin_until_in_use(domain: int, timeout: float = 20.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if domain_in_use(domain):
            return True
        time.sleep(0.05)
    return False
