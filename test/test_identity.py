"""A model is known by everything that decides it (no DDS).

Every setting the registry declares, for every model, is changed to another valid value found
by a rule per setting type (not per setting, so a new setting is covered as it is declared);
the two models must then have different hashes whenever their evaluations differ. A run's
settings rebuild its model exactly, and built models are shared by check and use.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import yaml

from balancing_dev.urdf_models import UR5_SPRING_ENDS
from balancing_dev.urdf_texts import UR5_PARAMETERS
from balancing_dev.wrapped import Wrapped
from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.base import Evaluation
from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import ModelSpec, Setting
from balancing_ros.nodes.accepted_run import AcceptedRun, Evaluator
from balancing_ros.nodes.remote_model import differences
from balancing_ros.service.model_cache import ModelCache, cache_key
from balancing_ros.service.model_identity import model_from_settings, model_record
from balancing_ros.service.model_service import (
    ModelService,
    ModelSettings,
    build_model,
    check_settings,
    model_fingerprint,
    settings_from_flat,
    settings_hash,
)
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import RunConfig, check_config, execute_run

ROOT = Path(__file__).resolve().parent.parent
PUMA_URDF = ROOT / "config" / "puma560_two_link.urdf"
N_DESIGNS = 6


def example_robot_urdf(name: str) -> str:
    files = [f for f in metadata.files("example-robot-data") or () if f.name == name]
    assert files, f"example-robot-data ships no {name}"
    return str(files[0].locate())


def puma_urdf_values() -> dict[str, object]:
    """The urdf settings of config/urdf_puma560.yaml, the file path made absolute."""
    document = yaml.safe_load((ROOT / "config" / "urdf_puma560.yaml").read_text())
    values = dict(document["/**"]["ros__parameters"]["urdf"])
    values["file"] = str(PUMA_URDF)
    return values


def ur5_values() -> dict[str, object]:
    """UR5 with two held joints and a payload: the base where held joints can vary."""
    return UR5_PARAMETERS | {
        "file": example_robot_urdf("ur5_robot.urdf"),
        "held_joints": ["shoulder_pan_joint", "wrist_1_joint"],
        "held_positions": [0.3, 0.5],
        "step_deg": 30.0,
        "max_speed": [1.0, 1.0],
        "max_acceleration": [2.0, 2.0],
    }


def pendulum_spring_values() -> dict[str, object]:
    """The urdf settings of config/urdf_pendulum_spring.yaml (springs only), the path absolute."""
    document = yaml.safe_load((ROOT / "config" / "urdf_pendulum_spring.yaml").read_text())
    values = dict(document["/**"]["ros__parameters"]["urdf"])
    values["file"] = str(ROOT / values["file"])
    return values


def ur5_spring_values() -> dict[str, object]:
    """The UR5 base with two springs beside its counterweights, every spring list given, a
    payload range and chosen objectives."""
    return ur5_values() | {
        **UR5_SPRING_ENDS,
        "spring_stiffness_bounds": [0.0, 5000.0, 100.0, 2000.0],
        "spring_free_length_bounds": [0.0, 0.05, 0.02, 0.02],
        "spring_initial_tension_bounds": [0.0, 20.0, 5.0, 5.0],
        "spring_length_limits": [0.05, 0.6, 0.02, 0.5],
        "spring_max_force": [500.0, 0.0],
        "payload_mass": 0.0,
        "payload_mass_range": [1.0, 5.0],
        "objectives": ["torque", "added_mass", "spring_force"],
    }


@dataclass(frozen=True)
class Base:
    """A model configuration to vary: setting values, case and the text its topic delivered."""

    label: str
    case: int
    values: dict[str, object]
    fed: str | None = None


def bases(spec: ModelSpec) -> list[Base]:
    """Configurations of a model from which each of its settings can be varied alone."""
    if spec.name != "urdf":
        return [Base(f"{spec.name} defaults", spec.cases[0], {})]
    text = PUMA_URDF.read_text()
    described = {**puma_urdf_values(), "file": "", "description": text}
    topic = {**puma_urdf_values(), "file": "", "description_topic": "/robot_description"}
    return [
        Base("urdf_puma560.yaml", 0, puma_urdf_values()),
        Base("urdf_puma560.yaml, the URDF as text", 0, described),
        Base("urdf_puma560.yaml, the URDF from a topic", 0, topic, fed=text),
        Base("UR5 with held joints", 0, ur5_values()),
        Base("urdf_pendulum_spring.yaml", 0, pendulum_spring_values()),
        Base("UR5 with counterweights and springs", 0, ur5_spring_values()),
    ]


def settings_of(spec: ModelSpec) -> list[Setting]:
    """Every setting the registry declares for a model, fixed parameters included."""
    defaults = spec.defaults()
    fixed = [
        Setting(f"params.{f.name}", "double", defaults[f"params.{f.name}"], "")
        for f in spec.fixed_fields()
    ]
    return [*spec.settings, *fixed]


# --- the per-type rule ----------------------------------------------------------------------


def vocabulary(values: dict[str, object]) -> list[str]:
    """The short strings a configuration holds (names of joints, links, frames, choices)."""
    words: list[str] = []
    for value in values.values():
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, str) and item and "\n" not in item and item not in words:
                words.append(item)
    return words


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def texts_with_a_number_changed(text: str) -> Iterator[str]:
    """The text with one number inside an attribute value ("...") scaled by 1.5, last first."""
    spans = [
        m.span()
        for quoted in re.finditer(r'"[^"\n]*"', text)
        for m in _NUMBER.finditer(text, quoted.start(), quoted.end())
    ]
    for start, end in reversed(spans):
        number = float(text[start:end])
        if number != 0.0:
            yield text[:start] + repr(number * 1.5) + text[end:]


def string_candidates(setting: Setting, value: str, words: list[str], tmp: Path) -> Iterator[str]:
    """Strings to try: the choices quoted in the description, the configuration's words, a file
    (or a text) with a number changed, the value with a suffix."""
    yield from re.findall(r"'([^']+)'", setting.description)
    yield from words
    if value and "\n" not in value and Path(value).is_file():
        for k, text in enumerate(texts_with_a_number_changed(Path(value).read_text())):
            copy = tmp / f"changed_{k}{Path(value).suffix}"
            copy.write_text(text)
            yield str(copy)
            if k >= 3:
                break
    elif "\n" in value:
        for k, text in enumerate(texts_with_a_number_changed(value)):
            yield text
            if k >= 3:
                break
    yield f"{value}_changed" if value else "changed"


def number_candidates(setting: Setting, value: float) -> list[float]:
    """Numbers to try: a NaN ("from the case") takes plain numbers, else nearby values, the ends
    of the range."""
    if isinstance(value, float) and math.isnan(value):
        return [1.0, 0.5, 0.1, 2.0]
    near = [value * 1.1, value * 0.9, value + 0.1, value - 0.1, value + 1.0]
    ends = [v for v in (setting.low, setting.high) if v is not None]
    return [v for v in (*near, *ends) if v != value]


def candidates(setting: Setting, value: object, words: list[str], tmp: Path) -> Iterator[object]:
    """Other values of a setting, by its type alone; an unknown type fails the test."""
    kind = setting.type
    if kind == "bool":
        yield not value
    elif kind == "integer":
        assert isinstance(value, int)
        for v in (value + 1, value + 2, value - 1, setting.low, setting.high):
            if v is not None and v != value:
                yield int(v)
    elif kind == "double":
        assert isinstance(value, float | int)
        yield from number_candidates(setting, float(value))
    elif kind == "string":
        assert isinstance(value, str)
        yield from string_candidates(setting, value, words, tmp)
    elif kind in ("double_array", "integer_array"):
        items = list(value)  # type: ignore[call-overload]
        number = float if kind == "double_array" else int
        for i, item in enumerate(items):
            for v in (item * 1.1 + 0.1, item - 1, item + 1):
                yield [*items[:i], number(v), *items[i + 1 :]]
        if not items:
            yield from ([number(x)] * n for n in range(1, 5) for x in (0.5, 1.0, 1))
    elif kind == "bool_array":
        items = list(value)  # type: ignore[call-overload]
        yield from ([*items[:i], not b, *items[i + 1 :]] for i, b in enumerate(items))
        yield [*items, True]
    elif kind == "string_array":
        items = list(value)  # type: ignore[call-overload]
        if len(items) > 1:
            yield items[::-1]
            yield items[:-1]
        for i in range(len(items)):
            yield from ([*items[:i], w, *items[i + 1 :]] for w in words if w != items[i])
        yield from ([*items, w] for w in words)
    else:
        pytest.fail(f"no rule varies settings of type {kind!r} ({setting.name}): add one")


# --- building and comparing -----------------------------------------------------------------


def build(spec: ModelSpec, base: Base, values: dict[str, object]) -> BalancingModel:
    settings = ModelSettings(values={spec.name: values})
    return build_model(settings, spec.name, base.case, base.fed, cache=None)


def evaluations(model: BalancingModel, designs: np.ndarray) -> tuple[object, ...]:
    """What a run sees of a model: names, bounds, points, objectives and violations."""
    result = model.evaluate(designs)
    return (
        model.variable_names,
        model.objective_names,
        model.n_points,
        model.lower_bounds.tolist(),
        model.upper_bounds.tolist(),
        result.objectives.tolist(),
        result.violations.tolist(),
    )


def random_designs(model: BalancingModel, seed: int) -> np.ndarray:
    """Designs within (and a little beyond) the bounds; zero-width bounds stay put."""
    lower, upper = model.lower_bounds, model.upper_bounds
    span = upper - lower
    rng = np.random.default_rng(seed)
    return rng.uniform(lower - 0.1 * span, upper + 0.1 * span, (N_DESIGNS, model.n_variables))


def hash_of(model: BalancingModel) -> str:
    return settings_hash(model_fingerprint(model))


def assert_identified(first: BalancingModel, second: BalancingModel, what: str) -> bool:
    """Evaluations differ => hashes differ, and a hash that differs names what differs.
    Returns whether the hashes differ."""
    same_hash = hash_of(first) == hash_of(second)
    if first.n_variables == second.n_variables:
        designs = random_designs(first, seed=len(what))
        differ = evaluations(first, designs) != evaluations(second, designs)
    else:
        differ = True
    assert not (differ and same_hash), f"{what}: the evaluations differ, the hash does not"
    if not same_hash:
        reported = differences(model_fingerprint(first), model_fingerprint(second))
        assert reported, f"{what}: the hashes differ and the fingerprints name no difference"
    return not same_hash


def changes(spec: ModelSpec, setting: Setting, base: Base, tmp: Path) -> Iterator[dict]:
    """Changes of the setting to try: its candidates alone; then, for a number, the number
    with one other number moved by the same amount (identities between parameters, such as
    apr20's l8 = l5 - a, allow no number to change alone)."""
    values = {**spec.defaults(), **base.values}
    current = values[setting.name]
    seen: list[object] = [current]
    for candidate in candidates(setting, current, vocabulary(values), tmp):
        if candidate not in seen:
            seen.append(candidate)
            yield {setting.name: candidate}
    if setting.type != "double" or math.isnan(float(current)):
        return
    others = [s for s in settings_of(spec) if s.type == "double" and s.name != setting.name]
    for delta in (0.1, 0.01):
        for other in others:
            value = float(values[other.name])
            if not math.isnan(value):
                for sign in (1.0, -1.0):
                    yield {setting.name: current + delta, other.name: value + sign * delta}


def vary(spec: ModelSpec, setting: Setting, base: Base, tmp: Path) -> dict | None:
    """The first change of the setting under which the base still builds."""
    for change in changes(spec, setting, base, tmp):
        try:
            build(spec, base, {**base.values, **change})
        except ModelInputError:
            continue
        return change
    return None


WALK = [(spec, setting) for spec in REGISTRY.values() for setting in settings_of(spec)]


@pytest.mark.parametrize(("spec", "setting"), WALK, ids=[f"{s.name}.{t.name}" for s, t in WALK])
def test_a_setting_that_changes_the_evaluations_changes_the_hash(
    spec: ModelSpec, setting: Setting, tmp_path: Path
) -> None:
    varied = []
    for base in bases(spec):
        try:
            model = build(spec, base, base.values)
        except ModelInputError as exc:  # every base builds: a broken base fails
            pytest.fail(f"{base.label} does not build: {exc}")
        change = vary(spec, setting, base, tmp_path)
        if change is None:
            continue
        other = build(spec, base, {**base.values, **change})
        shown = {k: v if not isinstance(v, str) or len(v) < 80 else "(a changed text)"
                 for k, v in change.items()}  # fmt: skip
        what = f"{spec.name}: {shown} on {base.label}"
        assert_identified(model, other, what)
        varied.append(base.label)
    assert varied, (
        f"{spec.name}.{setting.name} ({setting.type}) could not be changed to another valid "
        "value on any base configuration: extend the rule of its type or add a base"
    )


def test_the_walk_covers_every_declared_setting() -> None:
    walked = {(spec.name, setting.name) for spec, setting in WALK}
    for spec in REGISTRY.values():
        assert {s.name for s in spec.settings} <= {n for m, n in walked if m == spec.name}
        assert {f"params.{f.name}" for f in spec.fixed_fields()} <= {
            n for m, n in walked if m == spec.name
        }


@pytest.mark.parametrize("spec", [s for s in REGISTRY.values() if len(s.cases) > 1])
def test_cases_that_evaluate_differently_have_different_hashes(spec: ModelSpec) -> None:
    base = bases(spec)[0]
    models = [build(spec, Base(base.label, case, base.values), base.values) for case in spec.cases]
    for i, first in enumerate(models):
        for second in models[i + 1 :]:
            assert assert_identified(first, second, f"{spec.name} cases")


def test_the_issues_two_urdf_models_have_different_hashes() -> None:
    base = bases(REGISTRY["urdf"])[0]
    shipped = build(REGISTRY["urdf"], base, base.values)
    other = {"counterweight_mass_bounds": [0.0, 5.0, 0.0, 5.0],
             "counterweight_directions": [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]}  # fmt: skip
    changed = build(REGISTRY["urdf"], base, {**base.values, **other})
    design = [[0.1, 0.1, 5.0, 3.0]]
    f1 = shipped.evaluate(design).objectives[0, 0], changed.evaluate(design).objectives[0, 0]
    assert f1[0] != f1[1]
    assert hash_of(shipped) != hash_of(changed)
    assert "counterweights" in differences(model_fingerprint(shipped), model_fingerprint(changed))


def test_the_urdf_fingerprint_holds_the_texts_hash_not_its_source(tmp_path: Path) -> None:
    """The same URDF from a file, from another path and as text is one model."""
    spec = REGISTRY["urdf"]
    copy = tmp_path / "copy.urdf"
    copy.write_text(PUMA_URDF.read_text())
    file_base, text_base, *_ = bases(spec)
    a = build(spec, file_base, file_base.values)
    b = build(spec, file_base, {**file_base.values, "file": str(copy)})
    c = build(spec, text_base, text_base.values)
    assert hash_of(a) == hash_of(b) == hash_of(c)
    assert "description" not in json.dumps(model_fingerprint(a))


# --- rebuilding a model from a run's settings ----------------------------------------------


def accepted(model_name: str, values: dict[str, object], case: int) -> AcceptedRun:
    """A run as the optimiser node accepts it, with the model its settings build."""
    settings = settings_from_flat({f"{model_name}.{k}": v for k, v in values.items()})
    config = RunConfig(
        model=model_name, case_id=case, algorithm="tlbo", population_size=8, generations=2
    )
    model = check_config(config, settings)
    return AcceptedRun(
        run_id="r", seed=1, config=config, model=model, evaluator=Evaluator(), publish_every=1,
        model_values=settings.of(model_name),
    )  # fmt: skip


REBUILDS = [
    ("apr20", {"grid": 5, "constraints": "none", "params.m8": 6.0}, 3),
    ("apr20", {}, 2),
    ("puma560", {"step_deg": 10.0, "variant": "koski1990", "params.l1": 0.45}, 0),
    ("urdf", puma_urdf_values(), 0),
    ("urdf", {**puma_urdf_values(), "file": "", "description": PUMA_URDF.read_text()}, 0),
    ("urdf", ur5_values(), 0),
]


@pytest.mark.parametrize(("name", "values", "case"), REBUILDS)
def test_a_runs_settings_rebuild_its_model_exactly(
    name: str, values: dict[str, object], case: int
) -> None:
    run = accepted(name, values, case)
    assert run.model is not None
    text = run.settings_json  # as RunResult.settings and the first report carry it
    rebuilt = model_from_settings(text)
    assert model_from_settings(json.loads(text)["model_settings"]).fingerprint() == (
        rebuilt.fingerprint()
    )
    designs = random_designs(run.model, seed=7)
    np.testing.assert_allclose(
        rebuilt.evaluate(designs).objectives,
        run.model.evaluate(designs).objectives,
        rtol=1e-12,
        atol=0.0,
    )
    assert hash_of(rebuilt) == run.model_hash


def test_a_rebuild_whose_urdf_file_changed_is_refused(tmp_path: Path) -> None:
    copy = tmp_path / "arm.urdf"
    copy.write_text(PUMA_URDF.read_text())
    run = accepted("urdf", {**puma_urdf_values(), "file": str(copy)}, 0)
    copy.write_text(PUMA_URDF.read_text().replace('<mass value="6"/>', '<mass value="7"/>'))
    with pytest.raises(ModelInputError, match="urdf_sha256"):
        model_from_settings(run.settings_json)


def test_a_record_without_values_is_refused_with_the_reason() -> None:
    run = accepted("puma560", {}, 0)
    assert run.model is not None
    record = model_record(run.model, 0, None)
    with pytest.raises(ModelInputError, match="cannot be rebuilt"):
        model_from_settings({"model_settings": record})
    with pytest.raises(ModelInputError, match="cannot be rebuilt"):
        model_from_settings({"model_settings": {"model": "urdf", "from": "the model nodes"}})


# --- built once, used many times ------------------------------------------------------------


def test_check_and_use_share_one_build_and_an_unchanged_model_is_not_rebuilt() -> None:
    cache = ModelCache()
    settings = settings_from_flat({"apr20.grid": 4})
    first = build_model(settings, "apr20", 1, cache=cache)
    assert build_model(settings_from_flat({"apr20.grid": 4}), "apr20", 1, cache=cache) is first
    assert build_model(settings, "apr20", 2, cache=cache) is not first
    assert build_model(settings_from_flat({"apr20.grid": 5}), "apr20", 1, cache=cache) is not first
    assert cache.builds == 3


def test_a_changed_file_is_built_again(tmp_path: Path) -> None:
    cache = ModelCache()
    copy = tmp_path / "arm.urdf"
    copy.write_text(PUMA_URDF.read_text())
    values = {**puma_urdf_values(), "file": str(copy)}
    settings = settings_from_flat({f"urdf.{k}": v for k, v in values.items()})
    first = build_model(settings, "urdf", 0, cache=cache)
    assert build_model(settings, "urdf", 0, cache=cache) is first
    copy.write_text(PUMA_URDF.read_text().replace('<mass value="6"/>', '<mass value="6.5"/>'))
    second = build_model(settings, "urdf", 0, cache=cache)
    assert second is not first and hash_of(second) != hash_of(first)


def test_a_failed_build_is_not_kept_and_the_oldest_model_goes_first() -> None:
    cache = ModelCache(capacity=2)
    with pytest.raises(ModelInputError):
        build_model(settings_from_flat({"apr20.params.l5": 1e300}), "apr20", 1, cache=cache)
    assert len(cache) == 0
    for grid in (2, 3, 4):
        build_model(settings_from_flat({"apr20.grid": grid}), "apr20", 1, cache=cache)
    assert len(cache) == 2
    keys = [cache_key("apr20", 1, ModelSettings(values={"apr20": {"grid": g}}).of("apr20"))
            for g in (2, 4)]  # fmt: skip
    built = cache.builds
    build_model(settings_from_flat({"apr20.grid": 4}), "apr20", 1, cache=cache)
    assert cache.builds == built and keys[0] != keys[1]
    build_model(settings_from_flat({"apr20.grid": 2}), "apr20", 1, cache=cache)
    assert cache.builds == built + 1


def test_the_model_service_builds_a_configured_model_once() -> None:
    from balancing_ros.service import model_cache

    settings = settings_from_flat({"apr20.grid": 7, "puma560.step_deg": 15.0})
    before = model_cache.MODEL_CACHE.builds
    check_settings(settings)
    checked = model_cache.MODEL_CACHE.builds
    service = ModelService()
    service.configure(settings)
    for name, case in (("apr20", 1), ("apr20", 3), ("puma560", 0)):
        n = REGISTRY[name].model(case).n_variables
        assert service.evaluate(name, case, n, np.ones(n)).success
    service.configure(settings)
    assert service.describe("apr20", 2).success
    assert model_cache.MODEL_CACHE.builds == checked > before


# --- the generic run layer ------------------------------------------------------------------


def test_a_run_without_weights_weighs_the_models_objectives_equally() -> None:
    assert RunConfig().weights == ()
    ur5 = accepted("urdf", ur5_values(), 0)  # two objectives: the defaults run it
    assert ur5.model is not None and ur5.model.n_objectives == 2
    np.testing.assert_array_equal(ur5.config.minimize_kwargs(ur5.model)["weights"], [0.5, 0.5])
    puma = accepted("puma560", {}, 0)
    assert puma.model is not None
    np.testing.assert_array_equal(puma.config.minimize_kwargs(puma.model)["weights"], [0.25] * 4)


class Mismatching(Wrapped):
    """Evaluates like ``inner`` until ``after`` designs, then refuses as a changed model node."""

    def __init__(self, inner: BalancingModel, after: int, refusal: Exception) -> None:
        super().__init__(inner)
        self.after, self.refusal, self.seen = after, refusal, 0

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        self.seen += len(designs)
        if self.seen > self.after:
            raise self.refusal
        return self.inner.evaluate(designs, return_loads)


@pytest.mark.parametrize(
    ("refusal", "code"),
    [
        (Refused(ErrorCode.MODEL_MISMATCH, "changed during the run"), ErrorCode.MODEL_MISMATCH),
        (RuntimeError("a broken evaluation"), ErrorCode.RUN_FAILED),
    ],
)
def test_a_run_that_fails_reports_the_code_of_its_failure(
    refusal: Exception, code: ErrorCode
) -> None:
    config = RunConfig(model="apr20", case_id=1, population_size=8, generations=5)
    model = Mismatching(build_model(ModelSettings(), "apr20", 1), 20, refusal)
    outcome = execute_run(config, model, seed=1, run_id="r")
    assert outcome.status == "failed" and outcome.summary()["error_code"] == code
    done = execute_run(config, build_model(ModelSettings(), "apr20", 1), seed=1, run_id="ok")
    assert done.summary()["error_code"] == ErrorCode.NONE
