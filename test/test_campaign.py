"""balancing-campaign: the spec, the table, bag checks, and whole campaigns in real processes."""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from balancing_dev import table1_runs as table1
from balancing_dev import table2_runs as table2
from balancing_dev.processes import entry_point, log_of
from balancing_ros.cli.campaign.bag_check import BAG_COMPLETE, missing_from_run
from balancing_ros.cli.campaign.spec import SpecError, expand
from balancing_ros.cli.campaign.table import summary
from balancing_ros.service.model_service import ModelSettings, settings_from_flat
from balancing_ros.service.runs import RunConfig, check_config, execute_run

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "config" / "campaign_example.yaml"


# The spec -----------------------------------------------------------------------------------


def test_a_sweep_is_the_product_of_its_lists_and_rows_follow() -> None:
    runs = expand({
        "sweeps": [{
            "models": {"apr20": {"cases": [1, 3]}, "puma560": {"weights": [[1, 0, 0, 0]]}},
            "algorithms": ["tlbo", {"name": "de", "options": {"mutation": 0.6}}],
            "seeds": {"first": 4, "count": 2},
            "budget": {"max_evaluations": 500},
        }],
        "runs": [{"model": "apr20", "case": 2, "algorithm": "nm", "seed": 9,
                  "max_evaluations": 300}],
    })  # fmt: skip
    assert len(runs) == 3 * 2 * 2 + 1
    assert [r.index for r in runs] == list(range(1, 14))
    combos = {
        (r.config.model, r.config.effective_case, r.config.algorithm, r.config.seed) for r in runs
    }
    assert ("puma560", 0, "de", 5) in combos and ("apr20", 3, "tlbo", 4) in combos
    assert runs[-1].config == RunConfig(
        model="apr20", case_id=2, algorithm="nm", seed=9, population_size=0, generations=0,
        max_evaluations=300, weights=(1.0,),
    )  # fmt: skip
    assert all(r.config.max_evaluations == 500 for r in runs[:-1])
    assert len({r.key() for r in runs}) == len(runs)


def test_a_model_without_weights_gets_equal_weights_for_its_own_objectives() -> None:
    from balancing_ros.cli.run import params_file_parameters

    urdf = {
        name: value
        for name, value in params_file_parameters(ROOT / "config" / "urdf_puma560.yaml").items()
        if name.startswith("urdf.") and name != "urdf.file"
    } | {"urdf.file": str(ROOT / "config" / "puma560_two_link.urdf")}
    puma, robot, apr20 = expand({
        "sweeps": [{"models": {"puma560": None}, "algorithms": ["tlbo"], "seeds": [1],
                    "budget": {"generations": 2}},
                   {"models": {"urdf": None}, "algorithms": ["tlbo"], "seeds": [1],
                    "budget": {"generations": 2}, "parameters": urdf}],
        "runs": [row()],
    })  # fmt: skip
    for run in (puma, robot, apr20):
        model = check_config(run.config, settings_from_flat(dict(run.parameters)))
        count = model.n_objectives
        assert run.config.weights == pytest.approx((1.0 / count,) * count)
        assert run.several_objectives == (count > 1)
    assert len(puma.config.weights) == 4 and len(apr20.config.weights) == 1
    assert robot.several_objectives and robot.columns()["weights"]


def test_a_campaign_goal_carries_the_runs_node_parameters() -> None:
    import json

    from balancing_ros.cli.campaign.dispatch import FEEDBACK_PERIOD, goal_of

    (run,) = expand({"runs": [row(parameters={"apr20.grid": 4, "publish_every": 2})]})
    goal = goal_of(run)
    assert json.loads(goal.parameters) == {
        "apr20.grid": 4, "publish_every": 2, "feedback_period": FEEDBACK_PERIOD
    }  # fmt: skip
    assert (goal.model, goal.case_id, goal.algorithm, goal.seed) == ("apr20", 1, "tlbo", 1)
    assert goal.generations == 3 and list(goal.weights) == [] and goal.criterion == ""
    (plain,) = expand({"runs": [row()]})
    assert json.loads(goal_of(plain).parameters) == {"feedback_period": FEEDBACK_PERIOD}
    (own,) = expand({"runs": [row(parameters={"feedback_period": 0.0})]})
    assert json.loads(goal_of(own).parameters) == {"feedback_period": 0.0}


def row(**fields: object) -> dict:
    return {"model": "apr20", "algorithm": "tlbo", "seed": 1, "generations": 3, **fields}


def sweep(**fields: object) -> dict:
    return {"models": {"apr20": {"cases": [1]}}, "algorithms": ["tlbo"], "seeds": [1], **fields}


@pytest.mark.parametrize(
    ("document", "reason"),
    [
        ({"runs": []}, "lists no runs"),
        ({"sweeps": [sweep(models={"ur5": {}})]}, "unknown model 'ur5'"),
        ({"runs": [row(seed=-1)]}, "seeds must be integers >= 0"),
        ({"runs": [row(algorithm="magic")]}, "unknown method 'magic'"),
        ({"runs": [row(generations=0)]}, "needs a budget"),
        ({"runs": [row(), row()]}, "repeats run r0001"),
        ({"runs": [row(options={"bogus": 1})]}, "unknown option(s) bogus"),
        ({"runs": [row(options={"objective": 1})]}, "objective must be 0..0"),
        ({"runs": [row(options={"seed": 3})]}, "seed cannot be given as options"),
        ({"sweeps": [sweep(budget={"generations": "many"})]}, "sweeps[0]"),
        ({"sweeps": [sweep(seeds={"count": 2, "step": 3})]}, "give a list of seeds"),
        ({"campaign": 1}, "'sweeps' and/or 'runs'"),
    ],
)
def test_a_bad_spec_is_refused_with_the_reason(document: object, reason: str) -> None:
    with pytest.raises(SpecError) as caught:
        expand(document)
    assert reason in str(caught.value)


# Bag completeness and the summary -----------------------------------------------------------


def reported(*generations: int, result: int | None) -> SimpleNamespace:
    reports = [SimpleNamespace(generation=g) for g in generations]
    outcome = None if result is None else SimpleNamespace(generations=result)
    return SimpleNamespace(generations=reports, result=outcome)


def test_a_bag_is_complete_with_every_published_report_and_the_result() -> None:
    def check(run, every: int, generations: int, algorithm: str = "tlbo", evaluations: int = 10):
        return missing_from_run(run, algorithm, every, generations, evaluations)

    assert check(reported(0, 1, 2, 3, 4, result=4), 1, 4) == []
    assert check(reported(0, 3, 6, 7, result=7), 3, 7) == []  # the last is always sent
    assert check(reported(1, 2, result=2), 1, 2, "nm") == []  # restarts count from 1
    assert check(reported(result=0), 1, 0, evaluations=0) == []  # failed before evaluating
    assert check(reported(1, 2, 3, result=3), 1, 3) == ["1 of 4 reports missing (generations 0)"]
    assert check(reported(0, 3, 7, result=7), 3, 7) == ["1 of 4 reports missing (generations 6)"]
    assert check(reported(0, 1, 2, result=None), 1, 2) == ["no RunResult"]
    assert check(reported(0, 1, 1, 2, result=2), 1, 2) == ["1 unexpected or repeated reports"]
    assert check(reported(0, 1, 2, result=3), 1, 2) == ["RunResult says 3 generations, not 2"]
    assert check(None, 1, 2) == ["the run is not in the bag"]


def test_the_summary_gives_table2s_statistics_per_group() -> None:
    def row(seed: int, fitness: float, algorithm: str = "tlbo", status: str = "succeeded") -> dict:
        return {"run": f"r{seed}", "model": "apr20", "case": "1", "algorithm": algorithm,
                "options": "", "seed": str(seed), "weights": "", "criterion": "",
                "budget": "max_evaluations=100", "parameters": "", "status": status,
                "message": "", "best_fitness": repr(fitness), "evaluations": "100",
                "wall_time": "0.5", "bag_check": BAG_COMPLETE}  # fmt: skip

    values = [3.0, 1.0, 2.0, 10.0]
    rows = [row(s, v) for s, v in enumerate(values)] + [row(9, 0.1, "de", "failed")]
    text = summary(rows)
    tlbo = next(line for line in text.splitlines() if "| tlbo |" in line)
    cells = [c.strip() for c in tlbo.strip("|").split("|")]
    expected = [
        min(values),
        np.median(values),
        np.mean(values),
        max(values),
        np.std(values, ddof=1),
    ]
    assert [float(c) for c in cells[8:13]] == pytest.approx(expected, rel=1e-5)
    assert cells[6:8] == ["4", "4"]
    de = next(line for line in text.splitlines() if "| de |" in line)
    assert "| 1 | 0 | - |" in de
    assert "Runs to look at" in text and "| r9 | failed |" in text


# Whole campaigns in real processes ----------------------------------------------------------


def in_process(row: dict[str, str]) -> float:
    """The best fitness of a campaign row's run done in this process (same seed, no ROS)."""
    import json

    budget = dict(item.split("=") for item in row["budget"].split())
    config = RunConfig(
        model=row["model"], case_id=int(row["case"]) or 1, algorithm=row["algorithm"],
        seed=int(row["seed"]), options=json.loads(row["options"]) if row["options"] else {},
        weights=tuple(float(w) for w in row["weights"].split()) or RunConfig.weights,
        criterion=row["criterion"] or RunConfig.criterion,
        **{"population_size": 0, "generations": 0, "max_evaluations": 0}
        | {k: int(v) for k, v in budget.items()},
    )  # fmt: skip
    model = check_config(config, ModelSettings())
    return float(execute_run(config, model, seed=config.seed, run_id="x").result.fun)


def read_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "campaign.csv").open(newline="") as stream:
        return list(csv.DictReader(stream))


class Campaign:
    """balancing-campaign as a process; its output lines are read as they come."""

    def __init__(self, *args: str, log: Path, env: dict[str, str] | None = None) -> None:
        if env is None:  # a new user's environment: --launch picks a private domain
            env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
        env = dict(env, PYTHONUNBUFFERED="1")
        self.log = log
        self.proc = subprocess.Popen(
            [entry_point("balancing-campaign"), *args], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        self.lines: list[str] = []

    def wait_for_line(self, predicate, timeout: float = 180.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            if predicate(line):
                return line
        self.finish(timeout=30.0)
        pytest.fail("line not seen; output:\n" + "".join(self.lines))

    def finish(self, timeout: float = 300.0) -> int:
        try:
            rest, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rest, _ = self.proc.communicate()
        self.lines.append(rest or "")
        self.log.write_text("".join(self.lines))
        return self.proc.returncode

    @property
    def output(self) -> str:
        return "".join(self.lines)


@pytest.fixture
def campaigns(tmp_path: Path):
    started: list[Campaign] = []

    def start(*args: str, env: dict[str, str] | None = None) -> Campaign:
        campaign = Campaign(*args, log=tmp_path / f"campaign-{len(started)}.log", env=env)
        started.append(campaign)
        return campaign

    yield start
    for campaign in started:
        if campaign.proc.poll() is None:
            campaign.proc.send_signal(signal.SIGINT)
            campaign.finish(timeout=60.0)


@pytest.mark.processes
def test_the_example_campaign_on_two_launched_nodes(campaigns, tmp_path: Path) -> None:
    out = tmp_path / "example"
    campaign = campaigns(str(EXAMPLE), "--launch", "2", "--output-dir", str(out))
    assert campaign.finish() == 0, campaign.output
    rows = read_rows(out)
    runs = expand(__import__("yaml").safe_load(EXAMPLE.read_text()))
    assert len(rows) == len(runs) <= 12
    assert {r["model"] for r in rows} == {"apr20", "puma560"}
    assert all(r["status"] == "succeeded" for r in rows), rows
    assert all(r["bag_check"] == BAG_COMPLETE for r in rows), [r["bag_check"] for r in rows]
    assert {r["node"] for r in rows} == {"/balancing_optimizer_0", "/balancing_optimizer_1"}
    assert sorted(r["run"] for r in rows) == [r.label for r in runs]
    for row in rows:
        assert Path(row["bag"]).is_dir() and row["run_id"] in row["bag"]
        assert float(row["best_fitness"]) == in_process(row), row["run"]
    text = (out / "summary.md").read_text()
    assert text.count("| apr20 |") == 6 and text.count("| puma560 |") == 4
    assert "Runs to look at" not in text


def optimizer_pid(parent: int, name: str) -> int:
    """The pid of the launched optimiser process named name among parent's children."""
    children = []
    for task in Path(f"/proc/{parent}/task").iterdir():
        children += (task / "children").read_text().split()
    for pid in children:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        if f"__node:={name}".encode() in cmdline:
            return int(pid)
    raise AssertionError(f"no process of {name} among {children}")


def write_spec(path: Path, runs: int, generations: int) -> Path:
    """TLBO runs on APR 20 case 1, population 200, every 5th report published (the recorder
    keeps up with that rate on a loaded machine; losses at full rate are the recorder's)."""
    path.write_text(
        "sweeps:\n"
        "  - models: {apr20: {cases: [1]}}\n"
        "    algorithms: [tlbo]\n"
        f"    seeds: {{first: 1, count: {runs}}}\n"
        f"    budget: {{population_size: 200, generations: {generations}}}\n"
        "    parameters: {publish_every: 5}\n"
    )
    return path


@pytest.mark.processes
def test_a_killed_optimisers_run_is_re_sent_and_gives_the_same_result(
    campaigns, tmp_path: Path
) -> None:
    spec = write_spec(tmp_path / "spec.yaml", runs=4, generations=150)
    out = tmp_path / "killed"
    campaign = campaigns(str(spec), "--launch", "2", "--output-dir", str(out))
    sent = campaign.wait_for_line(lambda line: "-> /balancing_optimizer_1" in line)
    victim = sent.split()[0]
    os.kill(optimizer_pid(campaign.proc.pid, "balancing_optimizer_1"), signal.SIGKILL)
    assert campaign.finish() == 0, campaign.output
    rows = {r["run"]: r for r in read_rows(out)}
    assert len(rows) == 4 and all(r["status"] == "succeeded" for r in rows.values())
    assert all(r["bag_check"] == BAG_COMPLETE for r in rows.values())
    resent = rows[victim]
    assert resent["attempts"] == "2" and resent["node"] == "/balancing_optimizer_0"
    assert float(resent["best_fitness"]) == in_process(resent)
    assert f"{victim} -> /balancing_optimizer_0" in campaign.output


@pytest.mark.processes
def test_an_interrupted_campaign_resumes_without_redoing_finished_runs(
    campaigns, tmp_path: Path
) -> None:
    spec = write_spec(tmp_path / "spec.yaml", runs=12, generations=400)
    out = tmp_path / "resumed"
    first = campaigns(str(spec), "--launch", "2", "--output-dir", str(out))
    first.wait_for_line(lambda line: line.startswith("r") and ": succeeded" in line)
    first.proc.send_signal(signal.SIGINT)
    assert first.finish() == 130, first.output
    before = read_rows(out)
    assert 1 <= len(before) < 12
    again = campaigns(str(spec), "--launch", "2", "--output-dir", str(out))
    assert again.finish() == 2  # refused: the table exists and --resume is missing
    assert "give --resume" in again.output
    resumed = campaigns(str(spec), "--launch", "2", "--output-dir", str(out), "--resume")
    assert resumed.finish() == 0, resumed.output
    assert f"{len(before)} of 12 runs done" in resumed.output
    after = read_rows(out)
    assert after[: len(before)] == before
    assert sorted(r["run"] for r in after) == [f"r{i:04d}" for i in range(1, 13)]
    assert len({r["run_id"] for r in after}) == 12
    assert all(r["status"] == "succeeded" and r["bag_check"] == BAG_COMPLETE for r in after)
    done = campaigns(str(spec), "--launch", "2", "--output-dir", str(out), "--resume")
    assert done.finish() == 0, done.output
    assert "12 of 12 runs done" in done.output and "ROS_DOMAIN_ID" not in done.output
    assert read_rows(out) == after


@pytest.mark.processes
def test_a_run_that_fails_is_a_row_with_its_reason(campaigns, tmp_path: Path) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "runs:\n"
        "  - {model: apr20, case: 1, algorithm: tlbo, seed: 1, generations: 5,\n"
        "     parameters: {apr20.constraints: springs}}\n"
        "  - {model: apr20, case: 2, algorithm: tlbo, seed: 1, generations: 5}\n"
    )
    out = tmp_path / "failing"
    campaign = campaigns(str(spec), "--launch", "1", "--output-dir", str(out))
    assert campaign.finish() == 1, campaign.output
    bad, good = sorted(read_rows(out), key=lambda r: r["run"])
    assert bad["status"] == "failed" and "refused the run (INVALID_REQUEST)" in bad["message"]
    assert "springs" in bad["message"] and bad["run_id"] == ""
    assert good["status"] == "succeeded" and good["bag_check"] == BAG_COMPLETE
    assert "| r0001 | failed |" in (out / "summary.md").read_text()


@pytest.mark.processes
def test_table2_through_ros_gives_the_in_process_numbers(tmp_path: Path) -> None:
    tasks = [(1, "tlbo", 0, 600), (2, "de", 1, 600), (3, "nm", 2, 600), (1, "hybrid", 3, 600)]
    runs, rows = table2.run_through_ros(tasks, 2, tmp_path)
    assert all(r["bag_check"] == BAG_COMPLETE for r in rows), [r["bag_check"] for r in rows]
    for task, remote in zip(tasks, runs, strict=True):
        local = table2.run_one(task)
        assert (remote.case, remote.method, remote.seed) == task[:3]
        assert (remote.fav, remote.feasible, remote.nfev) == (local.fav, local.feasible, local.nfev)
        np.testing.assert_array_equal(remote.history_nfev, local.history_nfev)
        np.testing.assert_array_equal(remote.history_fav, local.history_fav)


@pytest.mark.processes
def test_table1_through_ros_gives_the_in_process_designs(tmp_path: Path) -> None:
    budget = table1.Budget(
        hybrid_evaluations=300, hybrid_population=20, ga_population=20, ga_generations=3
    )
    tasks = [
        table1.Task(method, k, seed, budget, "exact")
        for method, k, seed in (("hybrid", 0, 0), ("hybrid", 5, 1), ("minmax_ga", 2, 0),
                                ("minmax_ga", 7, 0))
    ]  # fmt: skip
    remote = table1.run_through_ros(tasks, 2, tmp_path)
    for task, outcome in zip(tasks, remote, strict=True):
        local = table1.run_task(task)
        assert outcome.task == task
        assert outcome.nfev == local.nfev
        np.testing.assert_array_equal(outcome.x, local.x)


def test_a_campaign_finds_nodes_started_elsewhere(processes, ros_env, tmp_path: Path) -> None:
    """The multi-machine set-up on one machine: nodes started by hand under their own names,
    one recorder for both, the campaign finding them on the shared domain."""
    bags = tmp_path / "bags"
    names = ["lab_a_opt", "lab_b_opt"]
    topics = ",".join(f"/{n}/{t}" for n in names for t in ("generation", "result"))
    processes.start("balancing-recorder", "--ros-args", "-p", f"output_dir:={bags}",
                    "-p", "create_output_dir:=true", "-p", f"topics:=[{topics}]")  # fmt: skip
    nodes = [
        processes.start("balancing-optimizer-node", "--ros-args", "-r", f"__node:={name}",
                        "-p", "min_subscribers:=1")
        for name in names
    ]  # fmt: skip
    deadline = time.monotonic() + 60.0
    while not all("ready" in log_of(p) for p in nodes) and time.monotonic() < deadline:
        assert all(p.poll() is None for p in nodes), [log_of(p) for p in nodes]
        time.sleep(0.1)
    spec = write_spec(tmp_path / "spec.yaml", runs=4, generations=200)
    out = tmp_path / "found"
    proc = subprocess.run(
        [entry_point("balancing-campaign"), str(spec), "--bags", str(bags), "--output-dir",
         str(out), "--wait", "60"],
        env=ros_env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # both at the start, or one found a little later (discovery on a loaded machine) that joins
    assert re.search(r"^4 runs in [0-9.]+ s on 2 nodes$", proc.stdout, re.MULTILINE), proc.stdout
    rows = read_rows(out)
    assert len(rows) == 4 and all(r["bag_check"] == BAG_COMPLETE for r in rows)
    assert all(Path(r["bag"]).parent == bags for r in rows)


def test_a_node_started_during_a_campaign_joins_it(
    campaigns, processes, ros_env, tmp_path: Path
) -> None:
    bags = tmp_path / "bags"
    names = ["early_opt", "late_opt"]
    topics = ",".join(f"/{n}/{t}" for n in names for t in ("generation", "result"))
    processes.start("balancing-recorder", "--ros-args", "-p", f"output_dir:={bags}",
                    "-p", "create_output_dir:=true", "-p", f"topics:=[{topics}]")  # fmt: skip
    optimizer = ("balancing-optimizer-node", "--ros-args", "-p", "min_subscribers:=1", "-r")
    processes.start(*optimizer, "__node:=early_opt")
    spec = write_spec(tmp_path / "spec.yaml", runs=8, generations=1000)
    out = tmp_path / "joined"
    campaign = campaigns(str(spec), "--bags", str(bags), "--output-dir", str(out), env=ros_env)
    campaign.wait_for_line(lambda line: "8 runs on 1 optimiser nodes: /early_opt" in line)
    processes.start(*optimizer, "__node:=late_opt")
    campaign.wait_for_line(lambda line: "/late_opt found: 2 optimiser nodes now" in line)
    assert campaign.finish() == 0, campaign.output
    rows = read_rows(out)
    assert len(rows) == 8 and all(r["status"] == "succeeded" for r in rows)
    assert all(r["bag_check"] == BAG_COMPLETE for r in rows)
    assert {r["node"] for r in rows} == {"/early_opt", "/late_opt"}, campaign.output


def test_goal_options_and_criterion_reach_the_run_and_bad_ones_are_refused(
    processes, make_node
) -> None:
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    from balancing_dev.waits import EVENT_TIMEOUT, spin_until
    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    server = processes.start("balancing-optimizer-node")
    node = make_node("goal_options_client")
    client = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, client.server_is_ready, EVENT_TIMEOUT), "no action server"

    def send(**fields: object):
        goal = Optimize.Goal(
            model="puma560", algorithm="tlbo", population_size=10, generations=4, seed=5,
            weights=[0.4, 0.3, 0.2, 0.1], **fields,
        )  # fmt: skip
        future = client.send_goal_async(goal)
        assert spin_until(node, future.done, EVENT_TIMEOUT)
        return future.result()

    for bad, reason in (
        ('{"seed": 3}', "seed cannot be given as options"),
        ("not json", "Expecting value"),
        ("[1, 2]", "must be a JSON object"),
        ('{"bogus": 1}', "bogus"),
    ):
        refused = send(options=bad)  # accepted, then aborted with the reason (issue 12.3)
        done = refused.get_result_async()
        assert spin_until(node, done.done, EVENT_TIMEOUT)
        result = done.result().result.result
        assert result.status == "failed" and result.run_id == "", bad
        assert reason in result.message, (bad, result.message)
    handle = send(criterion="minmax", options='{"ideal": "table1"}')
    assert handle.accepted
    done = handle.get_result_async()
    assert spin_until(node, done.done, 60.0)
    result = done.result().result.result
    local = minimize(get_model("puma560"), "tlbo", seed=5, population_size=10, generations=4,
                     weights=[0.4, 0.3, 0.2, 0.1], criterion="minmax", ideal="table1")  # fmt: skip
    assert result.status == "succeeded" and result.best_fitness == float(local.fun)
    assert server.poll() is None
    client.destroy()
