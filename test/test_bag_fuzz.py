"""Odd bags: the report and the replay show them or exit 2 with a one-line reason, never crash.

Bags are written with rosbags (so any topic name goes in) from real rclpy messages; the
explicit cases are the ones that crashed, the hypothesis test generates message fields,
counts and topic names.
"""

from __future__ import annotations

import math
import re
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from balancing_dev.processes import entry_point

GENERATION = "/balancing_optimizer/generation"
RESULT = "/balancing_optimizer/result"
GENERATION_TYPE = "balancing_interfaces/msg/GenerationReport"
RESULT_TYPE = "balancing_interfaces/msg/RunResult"


def write_any_bag(folder: Path, messages: list[tuple[str, object]]) -> Path:
    """A bag of (topic, rclpy message) pairs under any topic names."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer

    from balancing_ros.bag import typestore

    store = typestore()
    path = folder / "bag"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for index, (topic, msg) in enumerate(messages):
            kind = RESULT_TYPE if type(msg).__name__ == "RunResult" else GENERATION_TYPE
            if (topic, kind) not in connections:
                connections[topic, kind] = writer.add_connection(topic, kind, typestore=store)
            writer.write(connections[topic, kind], 1_000_000 * (index + 1), serialize_message(msg))
    return path


def report(fields: dict, **overrides) -> object:
    from balancing_interfaces.msg import GenerationReport

    values = {
        "run_id": "r",
        "model": "puma560",
        "algorithm": "ga",
        "generation": 1,
        "evaluations": 10,
        "best_fitness": 1.0,
        "best_parameters": [0.1, 0.1, 1.0, 1.0],
        "parameter_names": ["x1", "x2", "x3", "x4"],
        "best_objectives": [1.0, 2.0, 3.0, 4.0],
        "objective_names": ["f1", "f2", "f3", "f4"],
        **fields,
        **overrides,
    }
    return GenerationReport(**values)


def run_report(bag: Path, output: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [entry_point("balancing-report"), str(bag), "--output", str(output)],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.processes
def test_fewer_objective_names_than_values_are_shown_with_numbered_names(tmp_path) -> None:
    messages = [
        (GENERATION, report({"generation": g, "objective_names": ["f1"]})) for g in range(3)
    ]
    done = run_report(write_any_bag(tmp_path, messages), tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "bag-convergence.png",
        "bag-objectives.png",
    ]
    assert "  f4 " in done.stdout


@pytest.mark.processes
def test_fitness_values_beyond_plotting_are_left_out_and_counted(tmp_path) -> None:
    values = [1e308, -1e308, 3.0, math.inf, 2.0]
    messages = [
        (GENERATION, report({"generation": g, "best_fitness": v}, model="apr20"))
        for g, v in enumerate(values)
    ]
    done = run_report(write_any_bag(tmp_path, messages), tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert re.search(r"^not plotted +3 fitness values", done.stdout, re.M), done.stdout
    assert (tmp_path / "out" / "bag-convergence.png").is_file()


@pytest.mark.processes
def test_run_ids_that_differ_only_in_unsafe_characters_get_their_own_figures(tmp_path) -> None:
    messages = [
        (GENERATION, report({"run_id": run_id, "generation": g}, model="apr20"))
        for run_id in ("a b", "a_b", "a/b")
        for g in range(3)
    ]
    done = run_report(write_any_bag(tmp_path, messages), tmp_path / "out")
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert len(names) == 6 and len(set(names)) == 6, names  # convergence + objectives each
    assert "bag-a_b-convergence.png" in names


def test_replay_refuses_a_topic_name_ros_cannot_use(tmp_path, ros_env) -> None:
    bag = write_any_bag(tmp_path, [("/bad topic name", report({}))])
    done = subprocess.run(
        [entry_point("balancing-replay"), str(bag), "--rate", "0", "--wait", "0"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stderr
    assert "not a valid ROS topic name" in done.stderr and "'/bad topic name'" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"), max_size=12)
FLOATS = st.floats() | st.sampled_from([1e308, -1e308, 0.0, math.nan, math.inf, 5e-324])
TOPICS = st.sampled_from(
    [GENERATION, RESULT, "/other/generation", "/bad topic name", "/a//b", "/ü", "/1x", "/~x"]
)


@st.composite
def messages(draw) -> list[tuple[str, object]]:
    from balancing_interfaces.msg import RunResult

    out = []
    for _ in range(draw(st.integers(1, 8))):
        fields = {
            "run_id": draw(st.sampled_from(["a b", "a_b", "", "r"]) | TEXT),
            "model": draw(st.sampled_from(["apr20", "puma560"]) | TEXT),
            "case_id": draw(st.integers(0, 255)),
            "algorithm": draw(st.sampled_from(["$x", "a$b$c", r"$\frac{$"]) | TEXT),
            "seed": draw(st.integers(0, 2**64 - 1)),
            "best_fitness": draw(FLOATS),
            "best_violation": draw(FLOATS),
            "best_parameters": draw(st.lists(FLOATS, max_size=5)),
            "parameter_names": draw(st.lists(TEXT, max_size=5)),
            "best_objectives": draw(st.lists(FLOATS, max_size=5)),
            "objective_names": draw(st.lists(TEXT, max_size=5)),
            "evaluations": draw(st.integers(0, 2**64 - 1)),
        }
        if draw(st.booleans()):
            fields.update(generation=draw(st.integers(0, 2**32 - 1)), mean_fitness=draw(FLOATS))
            out.append((draw(TOPICS), report(fields)))
        else:
            extra = {
                "status": draw(st.sampled_from(["succeeded", "failed"]) | TEXT),
                "message": draw(TEXT),
                "generations": draw(st.integers(0, 2**32 - 1)),
                "wall_time": draw(FLOATS),
            }
            out.append((draw(TOPICS), RunResult(**fields, **extra)))
    return out


@pytest.mark.filterwarnings("ignore:Glyph")  # characters the font lacks are drawn as boxes
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sent=messages())
def test_fuzzed_bags_are_shown_or_refused_with_one_line(sent) -> None:
    import contextlib
    import io

    from balancing_ros.bag import BagError
    from balancing_ros.cli.replay import replayable
    from balancing_ros.cli.report import main

    with tempfile.TemporaryDirectory() as folder:
        bag = write_any_bag(Path(folder), sent)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main([str(bag), "--output", str(Path(folder) / "out")])
        assert code in (0, 2)
        if code == 2:
            assert err.getvalue().startswith("error: ") and err.getvalue().count("\n") == 1
        else:
            pngs = list((Path(folder) / "out").glob("*.png"))
            ids = {m.run_id for _, m in sent}
            assert len({p.name for p in pngs}) == len(pngs) and len(pngs) <= 2 * len(ids)
        try:
            replayed = replayable(bag)
        except BagError as exc:
            assert "\n" not in str(exc).strip()
        else:
            assert len(replayed) == len(sent)
