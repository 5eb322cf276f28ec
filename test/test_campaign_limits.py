"""A campaign's largest size, and --resume on an unreadable or cut campaign.csv (no ROS)."""

from __future__ import annotations

import csv
import tracemalloc
from pathlib import Path

import pytest
import yaml

from balancing_ros.cli.campaign.cli import main
from balancing_ros.cli.campaign.spec import (
    MAX_RUNS,
    CampaignTooLarge,
    SpecError,
    count_runs,
    expand,
    load,
)
from balancing_ros.cli.campaign.table import COLUMNS, CampaignTable, Finished, row_of
from balancing_ros.service.refusals import ErrorCode


def sweep(count: int, cases: tuple[int, ...] = (1, 2, 3)) -> dict:
    return {
        "models": {"apr20": {"cases": list(cases)}},
        "algorithms": ["tlbo", "de", "nm"],
        "seeds": {"first": 0, "count": count},
        "budget": {"max_evaluations": 200},
    }


def test_a_campaign_of_nine_million_runs_is_refused_at_once_with_its_number() -> None:
    document = {"sweeps": [sweep(1_000_000)]}
    assert count_runs(document) == 9_000_000
    tracemalloc.start()
    try:
        with pytest.raises(CampaignTooLarge) as refusal:
            expand(document)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "9,000,000 runs" in str(refusal.value) and f"{MAX_RUNS:,}" in str(refusal.value)
    assert refusal.value.code == ErrorCode.TOO_LARGE and isinstance(refusal.value, SpecError)
    assert peak < 2**20  # no run was made


def test_the_limit_counts_every_sweep_and_row_together() -> None:
    per_sweep = MAX_RUNS // 2  # 3 algorithms x 1 case x count
    document = {
        "sweeps": [sweep(per_sweep // 3, cases=(1,)), sweep(per_sweep // 3, cases=(2,))],
        "runs": [{"model": "apr20", "algorithm": "tlbo", "seed": s, "generations": 1}
                 for s in range(MAX_RUNS - 2 * 3 * (per_sweep // 3) + 1)],
    }  # fmt: skip
    assert count_runs(document) == MAX_RUNS + 1
    with pytest.raises(CampaignTooLarge, match=f"{MAX_RUNS + 1:,} runs"):
        expand(document)


def test_a_campaign_file_too_large_is_refused_naming_the_file(tmp_path: Path) -> None:
    spec = tmp_path / "huge.yaml"
    spec.write_text(yaml.safe_dump({"sweeps": [sweep(1_000_000)]}))
    with pytest.raises(SpecError, match=rf"^{spec}: the campaign has 9,000,000 runs"):
        load(spec)


def small_spec(tmp_path: Path) -> Path:
    spec = tmp_path / "small.yaml"
    spec.write_text(yaml.safe_dump({"sweeps": [sweep(2, cases=(1,))]}))
    return spec


def test_resume_on_a_table_that_is_not_text_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.csv").write_bytes(b"run,run_id\n\x95\xff\x00garbage")
    code = main([str(small_spec(tmp_path)), "--output-dir", str(out), "--resume"])
    error = capsys.readouterr().err
    assert code == 2
    assert f"{out / 'campaign.csv'}: not a campaign table (not UTF-8 text: byte 0x95" in error
    assert (out / "campaign.csv").read_bytes().startswith(b"run,run_id\n\x95")  # left alone


def finished_table(tmp_path: Path, n: int) -> CampaignTable:
    """A campaign.csv of the first n runs of the small spec, finished."""
    table = CampaignTable(tmp_path / "out" / "campaign.csv")
    table.start(resume=False)
    for run in load(small_spec(tmp_path))[:n]:
        result = type("Result", (), {
            "run_id": f"id-{run.label}", "best_fitness": 1.5, "best_violation": 0.0,
            "evaluations": 200, "generations": 2, "wall_time": 0.25,
            "best_parameters": [0.1] * 12, "best_objectives": [1.5],
        })()  # fmt: skip
        table.append(row_of(Finished(run, "succeeded", "done", node="/n", result=result)))
    return table


@pytest.mark.parametrize("cut", ["middle of the row", "last field", "line end only"])
def test_a_row_cut_in_the_middle_is_not_done_and_is_dropped_on_resume(
    tmp_path: Path, cut: str
) -> None:
    table = finished_table(tmp_path, 3)
    runs = load(small_spec(tmp_path))
    data = table.path.read_bytes()
    last = data.rstrip(b"\r\n").rfind(b"\n") + 1  # start of the third row
    length = {"middle of the row": (len(data) - last) // 2, "last field": -4, "line end only": -2}
    end = last + length[cut] if length[cut] > 0 else len(data) + length[cut]
    table.path.write_bytes(data[:end])
    assert [row["run"] for row in table.read()] == ["r0001", "r0002"]
    assert runs[2].key() not in table.finished_keys()
    assert table.start(resume=True) == ["r0003"]
    with table.path.open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [row["run"] for row in rows] == ["r0001", "r0002"]
    assert all(None not in row.values() and set(row) == set(COLUMNS) for row in rows)
    assert table.path.read_bytes().endswith(b"\r\n")
    assert table.finished_keys() == {runs[0].key(), runs[1].key()}
