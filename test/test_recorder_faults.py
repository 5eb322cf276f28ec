"""The recorder's own faults, against a running recorder: a full disk, a bag that cannot be built.

The full disk is a real one: a 64 KiB tmpfs mounted as the output folder (this needs the right
to mount, which the test machines have as root).
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from balancing_dev.bags import (
    OptimiserStandIn,
    assert_bag_holds,
    bag_done,
    journal_count,
    run_messages,
)
from balancing_dev.processes import log_of
from balancing_dev.waits import wait_until


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 64 KiB tmpfs, unmounted at teardown."""
    folder = tmp_path / "small"
    folder.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


def fill(folder: Path) -> Path:
    """Take every free byte of the file system with one file; returns it."""
    filler = folder / "filler"
    with filler.open("wb", buffering=0) as stream:
        try:
            while True:
                stream.write(b"\0" * 4096)
        except OSError:
            pass
    return filler


def open_descriptors(proc: subprocess.Popen) -> int:
    return len(os.listdir(f"/proc/{proc.pid}/fd"))


def errors(proc: subprocess.Popen) -> list[str]:
    """The recorder's error lines about the test's runs.

    The warm-up run of ``wait_for_recorder`` is left out: under load DDS can deliver its result
    before its one report, and with ``close_timeout`` 0.3 s its bag may close without it (an
    error of that run, rightly logged, that says nothing about the faults tested here).
    """
    return [
        line
        for line in log_of(proc).splitlines()
        if "[ERROR]" in line and "run 'warm-up'" not in line
    ]


def test_a_full_disk_costs_one_error_per_run_no_descriptor_and_recording_resumes(
    processes, make_node, small_disk
) -> None:
    proc = processes.start(
        "balancing-recorder", "--ros-args", "-p", f"output_dir:={small_disk}",
        "-p", "close_timeout:=0.3",
    )  # fmt: skip
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, small_disk)
    before = open_descriptors(proc)
    filler = fill(small_disk)
    for index in range(3):
        optimiser.publish(run_messages(f"full-{index}", 40))
    wait_until(lambda: log_of(proc).count("nothing recorded") == 3, 30, proc)
    lines = errors(proc)
    assert len(lines) == 3, lines  # one per run
    assert all(re.search(rf"'full-{i}': cannot open a bag", lines[i]) for i in range(3)), lines
    assert "41 messages lost" in log_of(proc)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]  # no empty journals
    assert open_descriptors(proc) <= before
    filler.unlink()  # space is back: the next run is recorded, without a restart
    sent = run_messages("after", 40)
    optimiser.publish(sent)
    wait_until(lambda: bag_done(small_disk / "after"), 15, proc)
    assert_bag_holds(small_disk / "after", sent)
    assert len(errors(proc)) == 3 and proc.poll() is None


def test_a_bag_that_cannot_be_built_on_the_timer_path_is_built_once_space_is_back(
    processes, make_node, small_disk
) -> None:
    from balancing_ros.bag.writer import custom_data

    proc = processes.start(
        "balancing-recorder", "--ros-args", "-p", f"output_dir:={small_disk}",
        "-p", "close_timeout:=0.3",
    )  # fmt: skip
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, small_disk)
    sent = run_messages("stuck", 12)
    del sent[-2]  # the last report never comes: the bag is closed by the timer
    optimiser.publish(sent[:-1])
    journal = small_disk / "stuck.journal"
    wait_until(lambda: journal_count(journal) == 11, 10, proc)
    filler = fill(small_disk)
    optimiser.publish(sent[-1:])  # the result: it cannot be written yet
    wait_until(lambda: "cannot write" in log_of(proc), 15, proc)
    assert proc.poll() is None and "Traceback" not in log_of(proc)
    assert "ValueError" not in log_of(proc)
    assert journal.exists() and not (small_disk / "stuck").exists()
    filler.unlink()
    wait_until(lambda: bag_done(small_disk / "stuck"), 15, proc)
    assert_bag_holds(small_disk / "stuck", sent)
    assert custom_data(small_disk / "stuck")["missing_reports"] == "1"
    assert len(errors(proc)) == 1, errors(proc)  # the rest are warnings of the same run
    assert not list(small_disk.glob(".*"))
