"""Bags written by the project's writer, then damaged: a folder without metadata.yaml, an MCAP
file cut short (read as far as it goes, with a warning), one cut before any message (no ROS)."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import pytest

from balancing_dev.bags import run_messages
from balancing_ros.bag import BagError, RunBag, read_bag, recover
from balancing_ros.bag.reader import TruncatedBag
from balancing_ros.cli import report


def record(folder: Path, n: int, storage: str = "mcap", close: bool = True) -> RunBag:
    """A run of n reports and its result, recorded as the recorder does (closed: a bag)."""
    from rclpy.serialization import serialize_message

    from balancing_ros.nodes.qos import kind_of_topic
    from balancing_ros.nodes.recorder_node import bag_qos

    messages = run_messages("damaged-run", n)
    bag = RunBag(folder, "damaged-run", storage, sync_every=10_000)
    start = time.time_ns()
    for index, (topic, msg) in enumerate(messages):
        kind = kind_of_topic(topic)
        bag.write(topic, kind.type_name, [bag_qos(kind.qos)], start + index, serialize_message(msg))
    if close:
        bag.close()
    return bag


def storage_file(bag: Path) -> Path:
    (file,) = [p for p in bag.iterdir() if p.name != "metadata.yaml"]
    return file


def reported(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = report.main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_folder_without_metadata_names_it_and_the_storage_file_reads_instead(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "damaged-run"
    record(tmp_path, 30)
    (bag / "metadata.yaml").unlink()
    mcap = storage_file(bag)
    with pytest.raises(BagError) as refusal:
        read_bag(bag)
    text = str(refusal.value)
    assert f"{bag / 'metadata.yaml'} is missing" in text
    assert f"balancing-report {mcap}" in text and f"ros2 bag reindex {bag}" in text
    code, _, err = reported(capsys, str(bag), "--output", str(tmp_path / "out"))
    assert code == 2 and "metadata.yaml is missing" in err
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a whole file: no warning
        messages = read_bag(mcap)
    assert len(messages) == 31 and messages[-1].msg.status == "succeeded"
    code, out, _ = reported(capsys, str(mcap), "--output", str(tmp_path / "out"))
    assert code == 0 and "30 reports recorded" in out


def test_a_folder_without_metadata_beside_its_journal_says_to_recover(tmp_path: Path) -> None:
    recording = record(tmp_path, 5, close=False)
    recording._journal.close()  # the journal as a killed recorder leaves it (unlocked)
    journal = recording.journal_path
    bag = tmp_path / journal.name.removesuffix(".journal")
    bag.mkdir()  # an empty folder where the bag would be
    with pytest.raises(BagError, match=f"balancing-recorder --recover {journal}"):
        read_bag(bag)
    bag.rmdir()
    (outcome,) = recover(journal)
    assert outcome.finalised is not None and len(read_bag(outcome.finalised.path)) == 6


@pytest.mark.parametrize("n", [200, 6000])  # one chunk; several (a chunk holds 1 MiB)
def test_an_mcap_cut_in_half_gives_its_messages_before_the_cut_with_a_warning(
    tmp_path: Path, n: int, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "damaged-run"
    record(tmp_path, n)
    whole = read_bag(bag)
    mcap = storage_file(bag)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.warns(TruncatedBag) as caught:
        messages = read_bag(bag)
    assert 0 < len(messages) < n
    assert [m.data for m in messages] == [m.data for m in whole[: len(messages)]]
    (warning,) = caught
    assert "truncated" in str(warning.message) and mcap.name in str(warning.message)
    assert f"read the {len(messages)} complete messages" in str(warning.message)
    code, out, err = reported(capsys, str(bag), "--output", str(tmp_path / "out"))
    assert code == 0, err
    assert f"read the {len(messages)} complete messages" in err
    assert f"({len(messages)} reports recorded)" in out and "no result in the bag" in out
    assert (tmp_path / "out" / "damaged-run-convergence.png").is_file()


def test_an_mcap_cut_before_its_first_message_says_it_cannot_be_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "damaged-run"
    record(tmp_path, 3)
    mcap = storage_file(bag)
    mcap.write_bytes(mcap.read_bytes()[:60])
    with pytest.raises(BagError, match=r"cannot be read: .* is cut short .* before its first"):
        read_bag(bag)
    code, _, err = reported(capsys, str(bag))
    assert code == 2 and "cannot be read" in err


def test_a_cut_sqlite3_bag_is_refused_plainly(tmp_path: Path) -> None:
    bag = tmp_path / "damaged-run"
    record(tmp_path, 50, storage="sqlite3")
    db = storage_file(bag)
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        read_bag(bag)
