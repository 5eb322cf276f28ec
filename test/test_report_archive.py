"""The optimiser's report archive: reports kept as bytes come back on ``~/get_reports`` intact."""

from __future__ import annotations

from balancing_dev.waits import EVENT_TIMEOUT, call, wait_for_service


def report(generation: int) -> object:
    from balancing_interfaces.msg import GenerationReport

    msg = GenerationReport(run_id="r", generation=generation, best_fitness=100.0 / (1 + generation))
    msg.header.stamp.sec = 50 + generation
    msg.best_parameters = [0.1 * generation, -1e300, float("inf")]
    msg.parameter_names = ["a", "b", "c"]
    msg.settings = '{"seed": 3}' if generation == 0 else ""
    return msg


def test_kept_bytes_are_served_as_the_reports_a_caller_lacks(make_node) -> None:
    from balancing_interfaces.srv import GetReports
    from rclpy.serialization import serialize_message

    from balancing_ros.nodes.report_archive import ReportArchive

    node = make_node("archivist")
    archive = ReportArchive(node)
    client = node.create_client(GetReports, "/archivist/get_reports")
    wait_for_service(client)
    sent = [report(g) for g in range(6)]
    for msg in sent[:5]:
        archive.add(msg, serialize_message(msg))

    going = call(node, client, GetReports.Request(run_id="r", have=[1, 3]), EVENT_TIMEOUT)
    assert going.success and not going.finished
    assert list(going.reports) == [sent[0], sent[2], sent[4]]
    assert (going.published, going.remaining) == (5, 0)

    archive.add(sent[5], serialize_message(sent[5]))
    assert archive.finish("r") == 6
    ended = call(node, client, GetReports.Request(run_id="r", max_reports=2, below=5))
    assert ended.success and ended.finished
    assert list(ended.reports) == sent[:2] and (ended.published, ended.remaining) == (6, 3)

    unknown = call(node, client, GetReports.Request(run_id="other"))
    assert not unknown.success and "'other' is not kept" in unknown.message
