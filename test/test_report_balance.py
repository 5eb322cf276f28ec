"""balancing-report on runs with a URDF: the balance summary, the torque figure, --urdf, and the
bad inputs that exit 2 writing nothing (bags written as the recorder writes them, no DDS)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from urdf_parser_py.urdf import URDF

from balancing_dev.bags import generation, result, write_bag
from balancing_dev.urdf_models import ur5_springs_parameters
from balancing_ros.cli.report import main
from balancing_ros.export.runs import bag_run, run_export
from balancing_ros.export.torques import joint_torques
from balancing_ros.service.model_identity import model_record
from balancing_ros.service.model_service import build_model, settings_from_flat

ROOT = Path(__file__).resolve().parent.parent
DESIGN = [0.12, 0.17, 21.0, 6.5]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def urdf_flat(file: Path) -> dict[str, object]:
    document = yaml.safe_load((ROOT / "config" / "urdf_puma560.yaml").read_text())
    flat = dict(document["/**"]["ros__parameters"]["urdf"])
    flat["file"] = str(file)
    return {f"urdf.{k}": v for k, v in flat.items()}


def run_bag(
    folder: Path,
    model: str,
    flat: dict[str, object],
    status: str = "succeeded",
    run_id="r",
    design: list[float] = DESIGN,
) -> Path:
    """A recorded run of ``model`` built from ``flat`` settings, its best design ``design``."""
    folder.mkdir(parents=True, exist_ok=True)
    settings = settings_from_flat(flat)
    case = 1 if model == "apr20" else 0
    built = build_model(settings, model, case)
    record = model_record(built, case, settings.of(model))
    messages = [("/balancing_optimizer/generation", generation(run_id, g, model)) for g in (1, 2)]
    final = result(run_id, 2, model, status)
    final.best_parameters = design[: built.n_variables]
    final.parameter_names = list(built.variable_names)
    final.settings = json.dumps({"model_settings": record})
    final.message = "evaluation failed" if status == "failed" else final.message
    bag = write_bag(folder, [*messages, ("/balancing_optimizer/result", final)])
    assert bag is not None
    return bag


@pytest.fixture
def urdf_bag(tmp_path: Path) -> Path:
    return run_bag(tmp_path / "bags", "urdf", urdf_flat(ROOT / "config" / "puma560_two_link.urdf"))


def test_a_urdf_run_reports_its_balance_and_writes_its_urdf(urdf_bag, tmp_path, capsys) -> None:
    out = tmp_path / "out" / "arm.urdf"
    out.parent.mkdir()
    assert main([str(urdf_bag), "--urdf", str(out)]) == 0
    text = capsys.readouterr().out
    robot = URDF.from_xml_string(out.read_text())
    assert {"x1x3_counterweight", "x2x4_counterweight", "payload"} <= {k.name for k in robot.links}
    assert sorted(p.name for p in out.parent.iterdir()) == ["arm.urdf"]  # no springs, no temps
    assert f"written     {out}" in text
    export = run_export(bag_run(urdf_bag))
    for t in joint_torques(export.urdf_model, export.design):
        line = re.search(rf"^ +{t.joint} +(\S+) +(\S+) +(\S+)% +(\S+)%$", text, re.M)
        assert line is not None, text
        before, after, reduction, fraction = (float(v) for v in line.groups())
        assert before == pytest.approx(t.max_before, rel=1e-5)
        assert after == pytest.approx(t.max_after, rel=1e-5)
        assert reduction == pytest.approx(t.reduction_percent, abs=0.06)
        assert fraction == pytest.approx(100 * t.max_after / 1000.0, abs=0.06)
    assert re.search(r"^added mass +27\.5 kg$", text, re.M)
    assert re.search(r"^worst configuration +joint1 = \S+ deg, joint2 = \S+ deg$", text, re.M)
    assert re.search(r"^added inertia +joint1 \S+ kg m\^2, joint2 \S+ kg m\^2", text, re.M)
    torques = urdf_bag / "r-torques.png"
    assert torques.read_bytes().startswith(PNG_MAGIC) and torques.stat().st_size > 10_000


def test_a_spring_run_writes_its_springs_beside_the_urdf(tmp_path, capsys) -> None:
    flat = {f"urdf.{k}": v for k, v in ur5_springs_parameters().items()}
    design = [0.2, 12.0, 1500.0, 0.1, 0.3, 900.0, 0.15, 0.2]
    bag = run_bag(tmp_path / "bags", "urdf", flat, design=design)
    out = tmp_path / "out" / "ur5.urdf"
    out.parent.mkdir()
    assert main([str(bag), "--urdf", str(out)]) == 0
    text = capsys.readouterr().out
    assert sorted(p.name for p in out.parent.iterdir()) == ["ur5.springs.yaml", "ur5.urdf"]
    document = yaml.safe_load((out.parent / "ur5.springs.yaml").read_text())
    export = run_export(bag_run(bag))
    model = export.urdf_model
    assert list(export.design) == design
    springs = document["springs"]
    assert [s["name"] for s in springs] == ["sh", "el"]
    for written, values, spring in zip(
        springs, model.spring_values(export.design), model.springs, strict=True
    ):
        for key in ("stiffness", "free_length", "initial_tension", "link_a", "link_b"):
            assert written[key] == values[key], key
        assert written["xyz_a"] == pytest.approx(values["xyz_a"], abs=1e-15)
        assert written["xyz_b"] == pytest.approx(values["xyz_b"], abs=1e-15)
        assert written["length_limits"] == list(spring.length_limits)
        assert written["max_force"] == spring.max_force
    assert springs[0]["stiffness"] == 1500.0 and springs[1]["xyz_b"] == [0.0, 0.0, 0.2]
    assert springs[0]["xyz_a"] == pytest.approx([0.0, 0.0, 0.05 + 0.1])
    frames = {k.name for k in URDF.from_xml_string(out.read_bytes()).links}
    assert {"sh_end_a", "sh_end_b", "el_end_a", "el_end_b", "ua_counterweight"} <= frames
    assert re.search(r"^  sh: \S+ \.\. \S+ N \(max force 3000 N\)$", text, re.M), text
    assert re.search(r"^added mass +12 kg$", text, re.M)


def test_a_puma560_run_is_written_through_the_two_link_urdf(tmp_path, capsys) -> None:
    bag = run_bag(tmp_path, "puma560", {"puma560.step_deg": 20.0})
    out = tmp_path / "puma.urdf"
    assert main([str(bag), "--urdf", str(out), "--design", "0.1", "0.1", "10", "4"]) == 0
    original = (ROOT / "config" / "puma560_two_link.urdf").read_text()
    written = out.read_text()
    end = original.rindex("</robot>")
    assert written.startswith(original[:end]) and written.endswith(original[end:])
    assert "balanced joints" in capsys.readouterr().out
    joint = next(j for j in URDF.from_xml_string(written).joints if j.name.startswith("x2x4"))
    assert joint.origin.xyz == [-0.1, 0.0, 0.0]


def test_a_run_without_a_urdf_is_reported_without_the_balance(tmp_path, capsys) -> None:
    bag = run_bag(tmp_path, "apr20", {})
    assert main([str(bag)]) == 0
    text = capsys.readouterr().out
    assert "balance" not in text and "added mass" not in text
    assert not list(bag.glob("*-torques.png"))
    out = tmp_path / "apr.urdf"
    assert main([str(bag), "--urdf", str(out)]) == 2
    assert "model 'apr20' has no URDF" in capsys.readouterr().err
    assert not out.exists()


def test_bad_exports_exit_2_and_write_nothing(urdf_bag, tmp_path, capsys) -> None:
    failed = run_bag(tmp_path / "failed", "urdf", urdf_bag_flat(), status="failed")
    blocker = tmp_path / "file"
    blocker.write_text("")
    cases = [
        ([str(failed), "--urdf", str(tmp_path / "a.urdf")], "failed (evaluation failed)"),
        ([str(urdf_bag), "--urdf", str(blocker / "a.urdf")], "cannot write"),
        ([str(urdf_bag), "--urdf", str(tmp_path / "a.urdf"), "--design", "1", "2"], "2 values"),
        ([str(urdf_bag), "--urdf", str(tmp_path / "a.urdf"), "--density", "-1"], "density"),
    ]
    for args, words in cases:
        before = sorted(tmp_path.rglob("*"))
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("error: ") and words in err, err
        assert sorted(tmp_path.rglob("*")) == before  # no URDF, no temporary, no figure


def urdf_bag_flat() -> dict[str, object]:
    return urdf_flat(ROOT / "config" / "puma560_two_link.urdf")


def test_a_urdf_changed_since_the_run_is_refused(tmp_path, capsys) -> None:
    copy = tmp_path / "arm.urdf"
    shutil.copy(ROOT / "config" / "puma560_two_link.urdf", copy)
    bag = run_bag(tmp_path / "bags", "urdf", urdf_flat(copy))
    copy.write_text(copy.read_text().replace('value="17"', 'value="18"'))
    assert main([str(bag), "--urdf", str(tmp_path / "out.urdf")]) == 2
    assert "an input changed since the run" in capsys.readouterr().err
    assert main([str(bag)]) == 0  # the report goes on, saying why the balance is not shown
    assert re.search(r"^balance +not shown: .*an input changed", capsys.readouterr().out, re.M)
    assert not (tmp_path / "out.urdf").exists()
    assert np.isfinite(DESIGN).all()


def test_a_multi_objective_run_draws_its_front(tmp_path) -> None:
    from balancing_ros.bag import read_runs
    from balancing_ros.cli.report import objectives_figure

    bag = run_bag(tmp_path, "puma560", {})
    (run,) = read_runs(bag)
    assert all(
        len(ax.collections) == 2 for ax in objectives_figure(run).axes[:6] if ax.get_xlabel()
    )
    run.result.front_size = 3
    run.result.front_objectives = np.arange(12.0)
    axes = [ax for ax in objectives_figure(run).axes if ax.get_visible() and ax.get_xlabel()]
    fronts = [ax.collections[2].get_offsets() for ax in axes]
    assert np.asarray(fronts[0]).tolist() == [[0.0, 1.0], [4.0, 5.0], [8.0, 9.0]]
