"""Run messages, bags as the recorder writes them, and the checks of a recorded bag."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import time
from pathlib import Path
from typing import Any

from balancing_dev.waits import EVENT_TIMEOUT, wait_until

GENERATION_TOPIC = "/balancing_optimizer/generation"


RESULT_TOPIC = "/balancing_optimizer/result"


def generation(run_id: str, number: int, model: str = "puma560") -> Any:
    from balancing_interfaces.msg import GenerationReport

    n_obj = 4 if model == "puma560" else 1
    return GenerationReport(
        run_id=run_id,
        model=model,
        case_id=0 if model == "puma560" else 1,
        algorithm="tlbo",
        seed=12345678901,
        generation=number,
        evaluations=50 * number,
        best_fitness=100.0 / number + 1e-9 * number,
        mean_fitness=300.0 / number,
        best_violation=0.0 if number > 2 else 0.5 / number,
        best_parameters=[0.1 * number, -2.5, 1e-7, float(number) ** 2],
        parameter_names=["x1", "x2", "x3", "x4"],
        best_objectives=[10.0 / number + i for i in range(n_obj)],
        objective_names=[f"f{i + 1}" for i in range(n_obj)],
    )


def result(run_id: str, generations: int, model: str = "puma560", status: str = "succeeded"):
    from balancing_interfaces.msg import RunResult

    last = generation(run_id, generations, model)
    return RunResult(
        run_id=run_id,
        model=model,
        case_id=last.case_id,
        algorithm="tlbo",
        seed=last.seed,
        status=status,
        message="budget used" if status == "succeeded" else "stopped",
        best_fitness=last.best_fitness,
        best_violation=last.best_violation,
        best_parameters=last.best_parameters,
        parameter_names=last.parameter_names,
        best_objectives=last.best_objectives,
        objective_names=last.objective_names,
        evaluations=last.evaluations,
        generations=generations,
        wall_time=1.5 + generations,
        reports_published=generations,
    )


def run_messages(run_id: str, n: int, model: str = "puma560", with_result: bool = True):
    """(topic, message) pairs of a run, in publishing order."""
    out = [(GENERATION_TOPIC, generation(run_id, g, model)) for g in range(1, n + 1)]
    if with_result:
        out.append((RESULT_TOPIC, result(run_id, n, model)))
    return out


class OptimiserStandIn:
    """Publishes the optimiser's topics with its QoS from a test node."""

    def __init__(self, node: Any) -> None:
        from balancing_interfaces.msg import GenerationReport, RunResult

        from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS

        self.pubs = {
            GENERATION_TOPIC: node.create_publisher(
                GenerationReport, GENERATION_TOPIC, GENERATION_QOS
            ),
            RESULT_TOPIC: node.create_publisher(RunResult, RESULT_TOPIC, RESULT_QOS),
        }

    def wait_for_recorder(
        self, proc: subprocess.Popen, folder: Path, timeout: float = EVENT_TIMEOUT
    ):
        """Wait until the recorder records both topics, by recording a warm-up run and deleting it.

        Seeing the recorder's subscriptions is not enough: until its readers have matched these
        writers too, DDS holds samples back, and a later result can replace an earlier one.
        """
        wait_until(
            lambda: all(p.get_subscription_count() for p in self.pubs.values()), timeout, proc
        )
        self.publish(run_messages("warm-up", 1))
        wait_until(lambda: bag_done(folder / "warm-up"), timeout, proc)
        shutil.rmtree(folder / "warm-up")

    def publish(self, messages, period: float = 0.0) -> None:
        """Publish in order; pause where the topic changes (DDS orders within a topic only)."""
        previous = None
        for topic, msg in messages:
            if previous not in (None, topic):
                time.sleep(0.05)
            self.pubs[topic].publish(msg)
            previous = topic
            if period:
                time.sleep(period)


def journal_count(path: Path) -> int:
    from balancing_ros.bag.journal import JournalError, read_journal

    try:
        return len(read_journal(path).messages)
    except (OSError, ValueError, JournalError):  # not there yet, or its header being written
        return 0


def bag_done(path: Path) -> bool:
    """The bag is complete and its journal gone (the recorder deletes it after the bag)."""
    return (path / "metadata.yaml").is_file() and not path.with_name(
        path.name + ".journal"
    ).exists()


def assert_bag_holds(bag: Path, sent: list) -> None:
    """rosbags reads back exactly the sent messages, in order, with the same values; so does
    an independent reader: mcap-ros2-support for MCAP, sqlite3 and rclpy for sqlite3 bags."""
    from rclpy.serialization import deserialize_message

    from balancing_ros.bag import read_bag

    got = read_bag(bag)
    assert [m.topic for m in got] == [t for t, _ in sent]
    for message, (_, original) in zip(got, sent, strict=True):
        assert deserialize_message(message.data, type(original)) == original
        assert_same(message.msg, original)
    assert [t for t, _ in independently(bag)] == [t for t, _ in sent]
    for (_, decoded), (_, original) in zip(independently(bag), sent, strict=True):
        assert_same(decoded, original)


def assert_same(decoded: Any, original: Any) -> None:
    assert decoded.run_id == original.run_id
    assert decoded.best_fitness == original.best_fitness
    assert list(decoded.best_parameters) == list(original.best_parameters)
    assert list(decoded.objective_names) == list(original.objective_names)


def independently(bag: Path) -> list[tuple[str, object]]:
    """(topic, message) of a bag read without rosbags, in time order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from balancing_ros.nodes.qos import kind_of_topic

    for path in bag.glob("*.mcap"):
        with path.open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            return [(c.topic, msg) for _, c, _, msg in reader.iter_decoded_messages()]
    (path,) = bag.glob("*.db3")
    with sqlite3.connect(path) as db:
        rows = db.execute(
            "SELECT topics.name, messages.data FROM messages JOIN topics"
            " ON messages.topic_id = topics.id ORDER BY messages.timestamp, messages.id"
        ).fetchall()
    return [
        (topic, deserialize_message(data, kind_of_topic(topic).msg_type))  # type: ignore[union-attr]
        for topic, data in rows
    ]


def write_bag(folder: Path, messages, storage: str = "mcap", spacing: float = 0.01) -> Path | None:
    """A bag as the recorder writes it, from (topic, message) pairs ``spacing`` seconds apart."""
    from rclpy.serialization import serialize_message

    from balancing_ros.bag import RunBag
    from balancing_ros.nodes.qos import kind_of_topic
    from balancing_ros.nodes.recorder_node import bag_qos

    bag = RunBag(folder, messages[0][1].run_id, storage)
    start = time.time_ns()
    for index, (topic, msg) in enumerate(messages):
        kind = kind_of_topic(topic)
        stamp = start + int(index * spacing * 1e9)
        bag.write(topic, kind.type_name, [bag_qos(kind.qos)], stamp, serialize_message(msg))  # type: ignore[union-attr]
    return bag.close()
