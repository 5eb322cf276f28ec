"""balancing-report and balancing-run print a run's lower bound and gap (no ROS graph)."""

from __future__ import annotations

import re
from types import SimpleNamespace

from balancing_dev.bags import RESULT_TOPIC, run_messages, write_bag
from balancing_ros.cli.run import format_result


def test_the_report_prints_lower_bound_and_gap(tmp_path) -> None:
    from balancing_ros.bag import read_runs
    from balancing_ros.cli.report import summary

    sent = run_messages("bounded", 4, "apr20")
    for topic, msg in sent:
        msg.lower_bound, msg.gap, msg.lower_bound_source = 0.25, 0.5, "lp"
        if topic == RESULT_TOPIC:
            msg.lower_bound, msg.gap = 0.125, 0.75
    (run,) = read_runs(write_bag(tmp_path, sent))
    text = summary(run)
    assert re.search(r"^lower_bound +0\.125 \(lp\)$", text, re.M), text
    assert re.search(r"^gap +0\.75$", text, re.M), text
    (plain,) = read_runs(write_bag(tmp_path, run_messages("plain", 3, "apr20")))
    assert re.search(r"^lower_bound +none$", summary(plain), re.M)


def test_balancing_run_prints_the_bound_when_there_is_one() -> None:
    result = SimpleNamespace(
        run_id="r", status="succeeded", best_fitness=0.2, lower_bound=0.1999, gap=5e-4,
        lower_bound_source="relaxation",
    )  # fmt: skip
    assert "bound      0.1999 (relaxation), gap 0.0005" in format_result(result, None)
    result.lower_bound_source = ""
    assert "bound " not in format_result(result, None)
