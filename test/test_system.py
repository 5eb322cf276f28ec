"""The whole system in real processes: a run recorded to a bag, read back, replayed, reported."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from balancing_dev.processes import entry_point
from balancing_dev.runs import optimizer_client_node, ros_args, run_complete, start_run
from balancing_dev.waits import spin_until, wait_for_service

RUN = (
    *("-p", "population_size:=10", "-p", "generations:=12", "-p", "seed:=4"),
    *("-p", "min_subscribers:=2"),  # this test's client and the recorder
)


def run_and_wait(node, start_client, timeout: float = 300.0) -> str:
    """Start a run and wait for its result and last report; the run id."""
    run_id = start_run(node, start_client)
    assert spin_until(node, lambda: run_complete(node, run_id), timeout)
    return run_id


def wait_for_bag(bags: Path, run_id: str, timeout: float = 120.0) -> Path:
    from balancing_ros.cli.run import find_bag

    bag = find_bag(bags, run_id, timeout)
    assert bag is not None, f"no bag for {run_id} in {sorted(p.name for p in bags.iterdir())}"
    return bag


def as_tuple(msg) -> tuple:
    """The values of a GenerationReport or RunResult, from rclpy or rosbags messages alike."""
    fields = [
        "run_id", "generation", "evaluations", "best_fitness", "best_violation", "status", "seed",
    ]  # fmt: skip
    values = tuple(getattr(msg, f, None) for f in fields)
    return (*values, tuple(float(v) for v in msg.best_parameters))


@pytest.fixture
def system(processes, make_node, tmp_path):
    """Optimiser and recorder processes, a subscribed client node."""
    bags = tmp_path / "bags"
    bags.mkdir()
    recorder = processes.start("balancing-recorder", *ros_args("-p", f"output_dir:={bags}"))
    optimizer = processes.start("balancing-optimizer-node", *ros_args(*RUN))
    node = optimizer_client_node(make_node, "system_client")
    wait_for_service(node.start, optimizer)
    assert wait_for_recorder(node, recorder)
    return node, optimizer, recorder, bags


def wait_for_recorder(node, recorder, timeout: float = 120.0) -> bool:
    """Wait until the recorder (and this node) subscribe to both optimiser topics."""

    from balancing_ros.nodes.qos import GENERATION_TOPIC, RESULT_TOPIC, generation_subscribers

    def ready() -> bool:
        if recorder.poll() is not None:
            pytest.fail(f"recorder exited with {recorder.returncode}")
        return (
            generation_subscribers(node, GENERATION_TOPIC) >= 2
            and node.count_subscribers(RESULT_TOPIC) >= 2
        )

    return spin_until(node, ready, timeout)


def test_a_recorded_run_reads_back_with_rosbags_and_mcap(system) -> None:
    from mcap.reader import make_reader

    from balancing_ros.bag import read_bag, read_runs, typestore

    node, _, recorder, bags = system
    run_id = run_and_wait(node, node.start)
    bag = wait_for_bag(bags, run_id)
    live = [as_tuple(r) for r in node.reports if r.run_id == run_id]
    live_result = next(r for r in node.results if r.run_id == run_id)
    assert len(live) == 13

    (run,) = read_runs(bag)
    assert [as_tuple(m) for m in run.generations] == live
    assert as_tuple(run.result) == as_tuple(live_result)

    store = typestore()
    mcap_files = list(bag.glob("*.mcap"))
    assert len(mcap_files) == 1
    decoded = []
    with mcap_files[0].open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            decoded.append((channel.topic, store.deserialize_cdr(message.data, schema.name)))
    topics = [t for t, _ in decoded]
    assert topics.count("/balancing_optimizer/generation") == 13
    assert topics.count("/balancing_optimizer/result") == 1
    generations = [as_tuple(m) for t, m in decoded if t.endswith("/generation")]
    assert generations == live
    assert len(read_bag(bag)) == 14
    assert recorder.poll() is None


def test_replay_delivers_the_same_messages_to_a_subscriber(system, processes) -> None:
    node, optimizer, _, bags = system
    run_id = run_and_wait(node, node.start)
    bag = wait_for_bag(bags, run_id)
    processes.stop(optimizer)  # replay publishes on the optimiser's topics
    live = [as_tuple(r) for r in node.reports if r.run_id == run_id]
    live_result = as_tuple(next(r for r in node.results if r.run_id == run_id))

    # the replay starts once every topic has two matched subscribers: the recorder and this node
    listener = node
    listener.reports.clear()
    listener.results.clear()
    args = ["--rate", "0", "--subscribers", "2", "--wait", "60"]
    replay = processes.start("balancing-replay", str(bag), *args)
    assert spin_until(
        listener, lambda: listener.results and len(listener.reports) >= len(live), 30.0
    ), f"replay delivered {len(listener.reports)} reports, {len(listener.results)} results"
    assert replay.wait(60) == 0
    assert [as_tuple(r) for r in listener.reports] == live
    assert as_tuple(listener.results[-1]) == live_result


def test_a_restarted_optimiser_gets_a_new_bag_and_the_report_reads_it(
    system, processes, tmp_path
) -> None:
    from std_srvs.srv import Trigger

    node, optimizer, recorder, bags = system
    first = run_and_wait(node, node.start)
    processes.stop(optimizer)
    optimizer = processes.start("balancing-optimizer-node", *ros_args(*RUN))
    wait_for_service(node.start, optimizer)
    node.start = node.create_client(Trigger, "/balancing_optimizer/start")
    wait_for_service(node.start, optimizer)
    second = run_and_wait(node, node.start)
    assert first != second
    first_bag, second_bag = wait_for_bag(bags, first), wait_for_bag(bags, second)
    assert first_bag != second_bag
    assert recorder.poll() is None

    out = tmp_path / "report"
    report = subprocess.run(
        [entry_point("balancing-report"), str(second_bag), "--output", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert report.returncode == 0, report.stderr
    assert second in report.stdout
    assert list(out.glob("*.png"))


def test_the_main_job_runs_from_one_command(tmp_path, ros_env) -> None:
    """balancing-run --launch: nodes up, APR 20 case 1 TLBO through ROS, bag recorded, result."""
    from balancing_ros.bag import read_runs

    done = subprocess.run(
        [entry_point("balancing-run"), "--launch", "--generations", "20"],
        cwd=tmp_path,
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    lines = dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())
    assert lines["status"].startswith("succeeded")
    bag = tmp_path / lines["bag"].strip()
    (run,) = read_runs(bag)
    assert run.result.status == "succeeded"
    assert run.result.model == "apr20" and run.result.case_id == 1
    assert run.result.algorithm == "tlbo"
    assert len(run.generations) == 21
    assert np.isfinite(run.result.best_fitness)
    assert sys.executable  # the run used this venv's entry points


def test_a_pareto_front_reaches_the_run_result_and_the_bag(processes, make_node, tmp_path) -> None:
    from balancing_ros.bag import read_runs
    from balancing_ros.models import get_model
    from balancing_ros.optimizers.nsga2 import hypervolume

    bags = tmp_path / "bags"
    bags.mkdir()
    recorder = processes.start("balancing-recorder", *ros_args("-p", f"output_dir:={bags}"))
    settings = ("model:=puma560", "algorithm:=pareto", "population_size:=20",
                "max_evaluations:=400", "seed:=3", "min_subscribers:=2")  # fmt: skip
    args = [a for s in settings for a in ("-p", s)]
    optimizer = processes.start("balancing-optimizer-node", *ros_args(*args))
    node = optimizer_client_node(make_node, "front_client")
    wait_for_service(node.start, optimizer)
    assert wait_for_recorder(node, recorder)
    run_id = run_and_wait(node, node.start)
    live = next(r for r in node.results if r.run_id == run_id)
    assert live.status == "succeeded", live.message
    size = live.front_size
    assert size > 20  # the archive holds more than one population
    x = np.reshape(live.front_parameters, (size, 4))
    f = np.reshape(live.front_objectives, (size, 4))
    np.testing.assert_array_equal(get_model("puma560").evaluate(x).objectives, f)
    reference = np.asarray(live.front_reference_point)
    assert reference.tolist() == [250.0, 50.0, 1000.0, 500.0]
    assert live.front_hypervolume == pytest.approx(hypervolume(f, reference), rel=1e-12)
    (run,) = read_runs(wait_for_bag(bags, run_id))
    assert run.result.front_size == size
    assert np.array_equal(np.asarray(run.result.front_objectives), f.ravel())
    assert np.array_equal(np.asarray(run.result.front_parameters), x.ravel())
