"""The optimiser's ``~/generation_batch``: reports batched by run, age and size, bytes intact."""

from __future__ import annotations

import time

from balancing_dev.waits import EVENT_TIMEOUT, spin_until


def report(run_id: str, generation: int, names: int = 4) -> object:
    from balancing_interfaces.msg import GenerationReport

    msg = GenerationReport(run_id=run_id, generation=generation, best_fitness=1 / (1 + generation))
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + generation, 7
    msg.parameter_names = [f"x{i}" for i in range(names)]
    return msg


def keep(batches: object, msg: object) -> bytes:
    """Serialize a report as the optimiser does and keep it for a batch; returns its bytes."""
    from rclpy.serialization import serialize_message

    data = serialize_message(msg)
    batches.keep(msg, data)
    return data


def split(batch: object) -> list[bytes]:
    data, out, offset = bytes(batch.data), [], 0
    for size in batch.sizes:
        out.append(data[offset : offset + size])
        offset += size
    assert offset == len(data)
    return out


def batching_pair(make_node):
    """A node with ReportBatches and a subscriber of its batches, matched."""
    from balancing_interfaces.msg import GenerationBatch

    from balancing_ros.nodes.qos import BATCH_QOS
    from balancing_ros.nodes.report_batches import ReportBatches

    node = make_node("batcher")
    batches = ReportBatches(node)
    received: list = []
    topic = "/batcher/generation_batch"
    node.create_subscription(GenerationBatch, topic, received.append, BATCH_QOS)
    assert spin_until(node, lambda: batches.subscribers() == 1, EVENT_TIMEOUT)
    batches.look()
    assert batches.wanted()
    return node, batches, received


def test_batches_hold_each_runs_reports_as_serialized_with_their_stamps(make_node) -> None:
    from balancing_interfaces.msg import GenerationReport
    from rclpy.serialization import deserialize_message

    def decoded(chunks: list[bytes]) -> list:
        return [deserialize_message(c, GenerationReport) for c in chunks]

    node, batches, received = batching_pair(make_node)
    run_a = [report("a", g) for g in range(3)]
    data = [keep(batches, r) for r in run_a]
    assert decoded(data) == run_a  # (CDR padding bytes differ between serializations)
    assert batches.published == 1  # the first at once, the next two within BATCH_SECONDS: kept
    keep(batches, report("b", 0))  # another run: run a's batch goes out first
    batches.flush()
    assert spin_until(node, lambda: len(received) == 3, EVENT_TIMEOUT)
    first, second, third = received
    assert [first.run_id, second.run_id] == ["a", "a"] and split(first) + split(second) == data
    assert [*first.stamps, *second.stamps] == [(1000 + g) * 10**9 + 7 for g in range(3)]
    assert third.run_id == "b" and decoded(split(third)) == [report("b", 0)]
    batches.flush()  # nothing kept: nothing sent
    spin_until(node, lambda: False, 0.3)
    assert len(received) == 3


def test_a_batch_goes_out_by_age_on_the_timer_and_by_size(make_node) -> None:
    from balancing_ros.nodes.report_batches import BATCH_BYTES, BATCH_SECONDS

    node, batches, received = batching_pair(make_node)
    keep(batches, report("c", 0))  # sent at once
    began = time.monotonic()
    keep(batches, report("c", 1))  # kept: the run pauses, the timer sends it
    assert spin_until(node, lambda: len(received) == 2, EVENT_TIMEOUT)
    assert time.monotonic() - began >= BATCH_SECONDS * 0.9
    big = [report("c", g, names=400) for g in range(2, 41)]
    size = len(keep(batches, big[0]))
    for r in big[1:]:
        keep(batches, r)
    batches.flush()
    assert spin_until(node, lambda: sum(len(b.sizes) for b in received) == 41, EVENT_TIMEOUT)
    assert all(len(bytes(b.data)) < BATCH_BYTES + size for b in received)
    assert len(received) >= 2 + 39 * size // BATCH_BYTES
    assert [g for b in received for g in b.stamps] == sorted(g for b in received for g in b.stamps)


def test_without_a_batch_subscriber_nothing_is_wanted(make_node) -> None:
    from balancing_ros.nodes.report_batches import ReportBatches

    batches = ReportBatches(make_node("lonely"))
    batches.look()
    assert not batches.wanted() and batches.subscribers() == 0
