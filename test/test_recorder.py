"""The recorder as a process over real DDS: bags per run, storages, crash safety, bad settings."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest

from balancing_dev.bags import (
    GENERATION_TOPIC,
    RESULT_TOPIC,
    OptimiserStandIn,
    assert_bag_holds,
    bag_done,
    generation,
    journal_count,
    result,
    run_messages,
)
from balancing_dev.processes import entry_point, log_of
from balancing_dev.waits import EVENT_TIMEOUT, call, wait_for_service, wait_until

GENERATION_TYPE = "balancing_interfaces/msg/GenerationReport"
RESULT_TYPE = "balancing_interfaces/msg/RunResult"
# A killed recorder keeps every message its callback finished; a message published in the last
# moments before the kill can still be in flight. Messages published at 100 Hz right up to the
# kill lose at most this many (the recorder needs well under a millisecond per message).
IN_FLIGHT_BOUND = 5


@pytest.fixture
def recorder(processes, tmp_path: Path):
    """Start a recorder writing to a fresh folder; returns (process, folder)."""

    def start(*params: str, folder: Path | None = None):
        folder = folder or tmp_path / "bags"
        folder.mkdir(exist_ok=True)
        args = ["-p", f"output_dir:={folder}"]
        for param in params:
            args += ["-p", param]
        return processes.start("balancing-recorder", "--ros-args", *args), folder

    return start


def test_journal_keeps_every_whole_record_before_a_tear(tmp_path: Path) -> None:
    from balancing_ros.bag.journal import JournalWriter, read_journal

    path = tmp_path / "run.journal"
    writer = JournalWriter(path, {"run_id": "r", "name": "run"}, sync_every=0)
    conn = writer.connection("/t", GENERATION_TYPE, [])
    sizes = []
    for index in range(20):
        writer.write(conn, 1000 + index, bytes([index]) * (7 + index))
        sizes.append(path.stat().st_size)
    writer.close()
    blob = path.read_bytes()
    for cut in [*range(sizes[-2], sizes[-1]), sizes[5] + 3, sizes[0] - 1]:
        path.write_bytes(blob[:cut])
        contents = read_journal(path)
        whole = sum(1 for size in sizes if size <= cut)
        assert len(contents.messages) == whole, cut
        assert [m.data for m in contents.messages] == [bytes([i]) * (7 + i) for i in range(whole)]
        assert contents.torn_bytes == cut - (sizes[whole - 1] if whole else contents.valid_bytes)
    flipped = bytearray(blob)
    flipped[sizes[9] + 12] ^= 0xFF  # inside message 11: it and everything after it are dropped
    path.write_bytes(bytes(flipped))
    assert len(read_journal(path).messages) == 10


@pytest.mark.parametrize(
    ("run_id", "expected"),
    [
        ("../x", "x"),
        ("a/b", "a_b"),
        ("..", "run"),
        ("", "run"),
        ("/etc/passwd", "etc_passwd"),
        ("..\\..\\win", "win"),
        ("tlbo apr20 #1", "tlbo_apr20_1"),
        ("a..b/../c", "a_b_c"),
        (".hidden", "hidden"),
        ("x" * 300, "x" * 96),
    ],
)
def test_safe_names_stay_inside_the_folder(run_id: str, expected: str, tmp_path: Path) -> None:
    from balancing_ros.bag import safe_name

    name = safe_name(run_id)
    assert name == expected
    assert (tmp_path / name).resolve().parent == tmp_path.resolve()


def test_typestore_hashes_equal_the_built_interfaces() -> None:
    from balancing_ros.bag import typestore
    from balancing_ros.bag.types import msg_dir

    for type_name in (GENERATION_TYPE, RESULT_TYPE):
        stem = type_name.rsplit("/", 1)[1]
        built = msg_dir() / f"{stem}.json"
        if not built.exists():
            pytest.skip("no rosidl type description next to the .msg files")
        hashes = {
            h["type_name"]: h["hash_string"] for h in json.loads(built.read_text())["type_hashes"]
        }
        assert typestore().hash_rihs01(type_name) == hashes[type_name]


def assert_written_as_jazzy_writes(bag: Path) -> None:
    """metadata.yaml names the distro and the publishers' offered QoS (automatic liveliness)."""
    import yaml

    from balancing_ros.bag import typestore

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy"
    for topic in meta["topics_with_message_count"]:
        data = topic["topic_metadata"]
        assert data["type_description_hash"] == typestore().hash_rihs01(data["type"])
        (offered,) = data["offered_qos_profiles"]  # the stand-in's publisher, as it offers
        assert offered["liveliness"] == "automatic" and offered["reliability"] == "reliable"
        assert offered["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # infinite
        durability = "transient_local" if data["name"] == RESULT_TOPIC else "volatile"
        assert offered["durability"] == durability
        # discovery does not tell a publisher's history: rosbag2 stores it as unknown, depth 0
        assert (offered["history"], offered["depth"]) == ("unknown", 0)


def test_one_mcap_bag_per_run_read_by_rosbags_and_by_mcap(recorder, make_node) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from balancing_ros.bag import typestore

    proc, folder = recorder()
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    first = run_messages("run-a", 6, "apr20")
    # The result overtakes the last report: the bag still waits for it.
    second = run_messages("run-b", 4)
    second[-2], second[-1] = second[-1], second[-2]
    for name, messages in (("run-a", first), ("run-b", second)):  # runs follow each other
        optimiser.publish(messages)
        wait_until(lambda name=name: bag_done(folder / name), EVENT_TIMEOUT, proc)
    assert sorted(p.name for p in folder.iterdir()) == ["run-a", "run-b"]
    for name, sent in (("run-a", first), ("run-b", second)):
        bag = folder / name
        assert_bag_holds(bag, sent)
        assert_written_as_jazzy_writes(bag)
        with (bag / f"{name}.mcap").open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            read = list(reader.iter_decoded_messages())
            assert reader.get_header().profile == "ros2"
        assert [channel.topic for _, channel, _, _ in read] == [t for t, _ in sent]
        for (schema, channel, message, decoded), (_, original) in zip(read, sent, strict=True):
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg"
            assert schema.name == (
                RESULT_TYPE if channel.topic == RESULT_TOPIC else GENERATION_TYPE
            )
            assert b"float64[] best_parameters" in schema.data
            assert channel.metadata["topic_type_hash"] == typestore().hash_rihs01(schema.name)
            assert "liveliness: automatic" in channel.metadata["offered_qos_profiles"]
            assert deserialize_message(message.data, type(original)) == original
            # mcap-ros2-support decodes from the schema in the file, independently of rosbags
            assert decoded.run_id == original.run_id
            assert decoded.best_fitness == original.best_fitness
            assert list(decoded.best_parameters) == list(original.best_parameters)
            assert list(decoded.objective_names) == list(original.objective_names)
    assert "closed" in log_of(proc) and "(its last generation report" not in log_of(proc)


def test_sqlite3_storage_read_by_rosbags_and_by_sqlite(recorder, make_node) -> None:
    from rclpy.serialization import deserialize_message

    proc, folder = recorder("storage:=sqlite3")
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    sent = run_messages("lite", 5)
    optimiser.publish(sent)
    wait_until(lambda: bag_done(folder / "lite"), EVENT_TIMEOUT, proc)
    assert_bag_holds(folder / "lite", sent)
    assert_written_as_jazzy_writes(folder / "lite")
    with sqlite3.connect(folder / "lite" / "lite.db3") as db:
        (stored,) = db.execute("SELECT metadata FROM metadata").fetchone()
        assert "ros_distro: jazzy" in stored
        rows = db.execute(
            "SELECT topics.name, messages.data FROM messages JOIN topics"
            " ON messages.topic_id = topics.id ORDER BY messages.timestamp, messages.id"
        ).fetchall()
    assert [name for name, _ in rows] == [t for t, _ in sent]
    for (_, data), (_, original) in zip(rows, sent, strict=True):
        assert deserialize_message(data, type(original)) == original


def test_sigkill_mid_run_loses_nothing_written_and_recovery_rebuilds_the_bag(
    recorder, make_node, ros_env
) -> None:
    proc, folder = recorder()
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    settled = run_messages("killed", 30, with_result=False)
    optimiser.publish(settled, period=0.002)
    journal = folder / "killed.journal"
    wait_until(lambda: journal_count(journal) == len(settled), EVENT_TIMEOUT, proc)
    burst = run_messages("burst", 40, with_result=False)
    optimiser.publish(burst, period=0.01)
    proc.send_signal(signal.SIGKILL)  # right after the last publish: some may be in flight
    proc.wait(60)
    assert not (folder / "killed").exists() and journal.exists()
    done = subprocess.run(
        [entry_point("balancing-recorder"), "--recover", str(folder)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode == 0, done.stderr
    assert "killed: 30 messages" in done.stdout
    assert not list(folder.glob("*.journal")) and not list(folder.glob(".*"))
    assert_bag_holds(folder / "killed", settled)  # a quiet kill loses nothing
    from balancing_ros.bag import read_bag

    got = read_bag(folder / "burst")
    assert len(got) >= len(burst) - IN_FLIGHT_BOUND
    assert_bag_holds(folder / "burst", burst[: len(got)])  # an unbroken prefix of the run


def test_restarted_recorder_recovers_leftovers_and_skips_live_journals(
    recorder, make_node, ros_env
) -> None:
    proc, folder = recorder()
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    sent = run_messages("left", 3, with_result=False)
    optimiser.publish(sent)
    wait_until(lambda: journal_count(folder / "left.journal") == 3, EVENT_TIMEOUT, proc)
    busy = subprocess.run(
        [entry_point("balancing-recorder"), "--recover", str(folder / "left")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert busy.returncode == 1 and "being written by a running recorder" in busy.stderr
    assert (folder / "left.journal").exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait(60)
    again, _ = recorder(folder=folder)
    wait_until(lambda: "recovered" in log_of(again), EVENT_TIMEOUT, again)
    assert_bag_holds(folder / "left", sent)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_closes_open_bags_and_exits_0(recorder, make_node, processes, sig) -> None:
    proc, folder = recorder()
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    sent = run_messages("open", 5, with_result=False)
    optimiser.publish(sent)
    wait_until(lambda: journal_count(folder / "open.journal") == 5, EVENT_TIMEOUT, proc)
    assert processes.stop(proc, sig) == 0, log_of(proc)
    assert not (folder / "open.journal").exists()
    assert_bag_holds(folder / "open", sent)
    assert "recorder stopped" in log_of(proc)


def test_run_ids_are_sanitised_and_bags_never_overwritten(recorder, make_node, tmp_path) -> None:
    from balancing_ros.bag.reader import list_bags, list_runs, run_id_of

    folder = tmp_path / "bags"
    folder.mkdir()
    (folder / "dup").mkdir()
    (folder / "dup" / "keep.txt").write_text("not a bag")
    proc, _ = recorder(folder=folder)
    optimiser = OptimiserStandIn(make_node("optimiser_stand_in"))
    optimiser.wait_for_recorder(proc, folder)
    expected = {"x": "../x", "a_b": "a/b", "dup-1": "dup", "dup-2": "dup/"}
    for name, run_id in expected.items():  # one run after the other, as the optimiser runs them
        optimiser.publish(run_messages(run_id, 2))
        wait_until(lambda name=name: bag_done(folder / name), EVENT_TIMEOUT, proc)
    assert not (tmp_path / "x").exists()
    assert (folder / "dup" / "keep.txt").read_text() == "not a bag"
    assert {p.name: run_id_of(p) for p in list_bags(folder)} == expected
    assert {p.name: run_id for p, run_id in list_runs(folder)} == expected
    for bag in list_bags(folder):
        assert bag.resolve().parent == folder.resolve()


def test_parameter_updates_are_refused_and_timeouts_close_bags(
    recorder, make_node, tmp_path
) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from balancing_ros.bag import read_bag
    from balancing_ros.bag.writer import custom_data

    proc, folder = recorder("idle_timeout:=1.0", "close_timeout:=0.3")
    node = make_node("parameter_client")
    optimiser = OptimiserStandIn(node)
    optimiser.wait_for_recorder(proc, folder)
    setter = node.create_client(SetParameters, "/balancing_recorder/set_parameters")
    wait_for_service(setter, proc)
    value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(tmp_path))
    request = SetParameters.Request(parameters=[Parameter(name="output_dir", value=value)])
    (outcome,) = call(node, setter, request).results
    assert not outcome.successful and "read-only" in outcome.reason
    getter = node.create_client(GetParameters, "/balancing_recorder/get_parameters")
    (kept,) = call(node, getter, GetParameters.Request(names=["output_dir"])).values
    assert kept.string_value == str(folder)
    idle = run_messages("idle", 2, with_result=False)
    short = run_messages("short", 2)
    short[-1][1].reports_published = 3  # the result names a report that never comes
    optimiser.publish(idle)
    optimiser.publish(short)
    wait_until(
        lambda: bag_done(folder / "idle") and bag_done(folder / "short"), EVENT_TIMEOUT, proc
    )
    assert len(read_bag(folder / "idle")) == 2 and len(read_bag(folder / "short")) == 3
    log = log_of(proc)
    # No optimiser serves the reports: the loss is an error with its count, and in the bag.
    assert re.search(r"\[ERROR\].*'short': \S+: 1 of 3 reports missing \(.*get_reports is not", log)
    assert "'short': closed" in log and "'idle': closed" in log and "(no message for 1 s" in log
    assert custom_data(folder / "short")["missing_reports"] == "1"
    assert "missing_reports" not in custom_data(folder / "idle")  # no result: count unknown
    assert custom_data(folder / "idle")["result_missing"] == "true"


@pytest.mark.parametrize("case", ["missing", "file", "unwritable", "storage", "topic"])
def test_bad_settings_fail_at_start_up(case: str, processes, tmp_path: Path) -> None:
    folder, extra = tmp_path / "bags", []
    if case == "missing":
        pass
    elif case == "file":
        folder.write_text("")
    elif case == "unwritable":
        if os.geteuid() == 0:
            folder = Path("/proc")  # refuses new files even for root
        else:
            folder.mkdir()
            folder.chmod(0o500)
    else:
        folder.mkdir()
        extra = ["-p", "storage:=zip"] if case == "storage" else ["-p", "topics:=[/chatter]"]
    proc = processes.start(
        "balancing-recorder", "--ros-args", "-p", f"output_dir:={folder}", *extra
    )
    assert proc.wait(20) != 0
    expected = {
        "missing": "does not exist",
        "file": "is not a folder",
        "unwritable": "is not writable",
        "storage": "storage must be mcap or sqlite3",
        "topic": "cannot record '/chatter'",
    }[case]
    assert expected in log_of(proc)


def test_recover_command_on_bad_paths_and_foreign_or_empty_journals(tmp_path, ros_env) -> None:
    from balancing_ros.bag.journal import MAGIC

    def recover(path: Path) -> subprocess.CompletedProcess:
        command = [entry_point("balancing-recorder"), "--recover", str(path)]
        return subprocess.run(command, env=ros_env, capture_output=True, text=True, timeout=30)

    done = recover(tmp_path / "nothing")
    assert done.returncode == 2 and "no journal" in done.stderr
    (tmp_path / "empty.journal").write_bytes(b"")  # killed right after creating it
    (tmp_path / "magic.journal").write_bytes(MAGIC[:5])
    (tmp_path / "notes.journal").write_text("someone else's file\n")
    done = recover(tmp_path)
    assert done.returncode == 1 and "notes.journal is not a recorder journal" in done.stderr
    assert "empty.journal: no messages, removed" in done.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.journal"]


@pytest.mark.parametrize("n", [0, 1, 3, 12])
def test_the_cdr_scan_finds_the_fields_and_end_rclpy_serialises(n: int) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from balancing_ros.bag.cdr import scan, trim
    from balancing_ros.bag.types import typestore

    report = generation("r" * n + "-run", 7 + n)
    report.header.frame_id = "f" * n
    report.best_parameters = [0.5 * i for i in range(n)]
    report.parameter_names = [f"p{'x' * i}" for i in range(n)]
    final = result("z" * (n + 1), 40 + n)
    store = typestore()
    for msg, msgtype in ((report, GENERATION_TYPE), (final, RESULT_TYPE)):
        data = serialize_message(msg)  # rclpy can leave bytes of its buffer past the end
        end, fields = scan(data, msgtype)
        assert end <= len(data)
        assert fields["run_id"] == msg.run_id and fields["seed"] == msg.seed
        kept = trim(data + bytes(9), msgtype)  # bytes past the end and its padding are cut off
        assert kept[:end] == data[:end] and len(kept) == end + (-end % 4)  # padded to 4 bytes
        assert deserialize_message(kept, type(msg)) == msg
        store.deserialize_cdr(kept, msgtype)  # rosbags refuses more than 3 bytes past the end
        with pytest.raises(ValueError):
            scan(data[: end - 9], msgtype)
    assert scan(serialize_message(report), GENERATION_TYPE)[1]["generation"] == 7 + n
    assert scan(serialize_message(final), RESULT_TYPE)[1]["reports_published"] == 40 + n


def test_completeness_counts_missing_and_duplicate_reports(tmp_path: Path) -> None:
    from balancing_dev.bags import write_bag
    from balancing_ros.bag import check_bag

    sent = run_messages("gaps", 10)
    del sent[3:5]  # reports 4 and 5 never arrived
    sent.insert(2, sent[1])  # report 2 twice
    check = check_bag(write_bag(tmp_path, sent))
    assert (check.reports_published, check.reports_recorded, check.reports_missing) == (10, 8, 2)
    assert check.duplicates == 1 and check.has_result and not check.complete
    assert check.describe() == "incomplete: 2 of 10 reports missing, 1 duplicate reports"
    whole = check_bag(write_bag(tmp_path, run_messages("whole", 5)))
    assert whole.complete and whole.describe() == "complete: 5 of 5 reports"
    open_run = check_bag(write_bag(tmp_path, run_messages("open", 3, with_result=False)))
    assert open_run.reports_missing is None and not open_run.complete
    assert "no result in the bag" in open_run.describe()


class BatchingStandIn:
    """Publishes as the optimiser does for a recorder: reports in GenerationBatch messages."""

    def __init__(self, node: object) -> None:
        from balancing_interfaces.msg import GenerationBatch, GenerationReport, RunResult

        from balancing_ros.nodes.qos import BATCH_QOS, GENERATION_QOS, RESULT_QOS, batch_topic

        self.generation = node.create_publisher(GenerationReport, GENERATION_TOPIC, GENERATION_QOS)
        self.batches = node.create_publisher(
            GenerationBatch, batch_topic(GENERATION_TOPIC), BATCH_QOS
        )
        self.results = node.create_publisher(RunResult, RESULT_TOPIC, RESULT_QOS)

    def batch(self, run_id: str, reports: list, stamps: list[int] | None = None) -> None:
        from balancing_interfaces.msg import GenerationBatch
        from rclpy.serialization import serialize_message

        data = [serialize_message(r) for r in reports]
        self.batches.publish(
            GenerationBatch(
                run_id=run_id,
                stamps=stamps if stamps is not None else [10**18 + r.generation for r in reports],
                sizes=[len(d) for d in data],
                data=b"".join(data),
            )
        )

    def run(self, run_id: str, n: int, split: int) -> list:
        """A run of n reports in two batches, then its result; the (topic, message) pairs."""
        sent = run_messages(run_id, n)
        reports = [msg for _, msg in sent[:-1]]
        self.batch(run_id, reports[:split])
        self.batch(run_id, reports[split:])
        time.sleep(0.05)
        self.results.publish(sent[-1][1])
        return sent


def test_batched_reports_are_stored_as_the_generation_topic_and_bad_batches_dropped(
    recorder, make_node
) -> None:
    from balancing_ros.bag import read_bag

    proc, folder = recorder()
    optimiser = BatchingStandIn(make_node("optimiser_stand_in"))
    # A publisher that also sends batches needs no direct subscription on ~/generation.
    wait_until(
        lambda: (
            optimiser.batches.get_subscription_count()
            and optimiser.results.get_subscription_count()
            and not optimiser.generation.get_subscription_count()
        ),
        EVENT_TIMEOUT,
        proc,
    )
    optimiser.run("warm-up", 1, 1)
    wait_until(lambda: bag_done(folder / "warm-up"), EVENT_TIMEOUT, proc)
    shutil.rmtree(folder / "warm-up")
    optimiser.batch("bad", [generation("bad", 1)], stamps=[1, 2])  # a stamp too many
    sent = optimiser.run("run-c", 5, 3)
    wait_until(lambda: bag_done(folder / "run-c"), EVENT_TIMEOUT, proc)
    assert_bag_holds(folder / "run-c", sent)
    stamps = [m.timestamp for m in read_bag(folder / "run-c") if m.topic == GENERATION_TOPIC]
    assert stamps == [10**18 + g for g in range(1, 6)]  # each report's stamp from its batch
    assert sorted(p.name for p in folder.iterdir()) == ["run-c"]
    assert "a malformed batch on /balancing_optimizer/generation_batch was dropped" in log_of(proc)
    assert optimiser.generation.get_subscription_count() == 0
