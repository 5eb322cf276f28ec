"""The runs of a campaign file (YAML): sweeps (products of lists) and explicit rows; no ROS.

A file has ``sweeps`` and/or ``runs``::

    sweeps:
      - models: {MODEL: {cases: [1, 2]}, OTHER: {weights: [[0.5, 0.5]]}}
        algorithms: [tlbo, {name: hybrid, options: {ideal: table1}}]
        seeds: {first: 0, count: 30}        # or a list: [0, 1, 2]
        budget: {max_evaluations: 2000}     # population_size, generations, max_evaluations
        parameters: {OTHER.step_deg: 1.0}   # optimiser node parameters, in each run's goal
    runs:
      - {model: MODEL, case: 3, algorithm: nm, seed: 1, max_evaluations: 1000}

(``config/campaign_example.yaml`` names real models.) A model takes ``cases`` (default its first)
and ``weights`` (vectors, one weight per objective; default equal weights for the model's
objectives; used by models with several objectives).

Every run has an explicit seed >= 0, so a run re-sent to another node gives the same result.
A campaign has at most ``MAX_RUNS`` runs: a larger file is refused with its number of runs,
counted from the sizes of its lists before any run is made.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from balancing_ros.models import MODELS, ModelInputError
from balancing_ros.models.registry import REGISTRY
from balancing_ros.service.model_service import ModelSettings, build_model, settings_from_flat
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import MAX_SEED, RunConfig, check_config

BUDGET_KEYS = ("population_size", "generations", "max_evaluations")
MAX_RUNS = 100_000
"""The largest campaign, in runs (a file is checked run by run before the first is sent)."""


class SpecError(ValueError):
    """A campaign file that cannot be run; the message says where and why."""


class CampaignTooLarge(Refused, SpecError):
    """A campaign of more than ``MAX_RUNS`` runs (code TOO_LARGE)."""

    def __init__(self, runs: int) -> None:
        super().__init__(
            ErrorCode.TOO_LARGE,
            f"the campaign has {runs:,} runs, more than the largest campaign of {MAX_RUNS:,}; "
            "split it into several files",
        )
        self.runs = runs


@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign: its place in the file, its configuration, node parameters."""

    index: int
    config: RunConfig
    parameters: Mapping[str, object] = field(default_factory=dict)
    several_objectives: bool = False  # weights and criterion apply

    @property
    def label(self) -> str:
        return f"r{self.index:04d}"

    def columns(self) -> dict[str, str]:
        """The configuration as campaign.csv writes it (also the key that resume matches)."""
        c = self.config
        budget = {k: getattr(c, k) for k in BUDGET_KEYS if getattr(c, k)}
        return {
            "model": c.model,
            "case": str(c.effective_case),
            "algorithm": c.algorithm,
            "options": json.dumps(c.options, sort_keys=True) if c.options else "",
            "seed": str(c.seed),
            "weights": " ".join(f"{w:g}" for w in c.weights) if self.several_objectives else "",
            "criterion": c.criterion if self.several_objectives else "",
            "budget": " ".join(f"{k}={v}" for k, v in budget.items()),
            "parameters": json.dumps(dict(self.parameters), sort_keys=True)
            if self.parameters
            else "",
        }

    def key(self) -> str:
        return run_key(self.columns())


KEY_COLUMNS = (
    "model", "case", "algorithm", "options", "seed", "weights", "criterion", "budget", "parameters",
)  # fmt: skip


def run_key(columns: Mapping[str, str]) -> str:
    """The identity of a run from its csv columns: the same for the spec and a resumed csv."""
    return "|".join(str(columns.get(name, "")) for name in KEY_COLUMNS)


def _list(value: Any, where: str) -> list:
    if value is None:
        raise SpecError(f"{where}: missing")
    return list(value) if isinstance(value, list | tuple) else [value]


def _seed_count(value: Any, where: str) -> int:
    """How many seeds ``value`` gives (a list, or {first, count}), without listing them."""
    if isinstance(value, Mapping):
        unknown = set(value) - {"first", "count"}
        if unknown or "count" not in value:
            raise SpecError(f"{where}: give a list of seeds or {{first: N, count: M}}")
        return max(0, int(value["count"]))
    return len(_list(value, where))


def _seeds(value: Any, where: str) -> list[int]:
    if isinstance(value, Mapping):
        _seed_count(value, where)
        first = int(value.get("first", 0))
        seeds = list(range(first, first + int(value["count"])))
    else:
        seeds = _list(value, where)
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise SpecError(
                f"{where}: seeds must be integers >= 0 (at most {MAX_SEED}; a re-sent run must "
                f"give the same result), got {seed!r}"
            )
    return seeds


def _algorithms(value: Any, where: str) -> list[tuple[str, dict]]:
    result: list[tuple[str, dict]] = []
    for item in _list(value, where):
        if isinstance(item, str):
            result.append((item, {}))
        elif isinstance(item, Mapping) and "name" in item and set(item) <= {"name", "options"}:
            options = item.get("options") or {}
            if not isinstance(options, Mapping):
                raise SpecError(f"{where}: options of {item['name']} must be a mapping")
            result.append((str(item["name"]), dict(options)))
        else:
            raise SpecError(f"{where}: an algorithm is a name or {{name: ..., options: {{...}}}}")
    return result


def _budget(value: Any, where: str) -> dict[str, int]:
    value = value or {}
    if not isinstance(value, Mapping) or set(value) - set(BUDGET_KEYS):
        raise SpecError(f"{where}: budget takes {', '.join(BUDGET_KEYS)}")
    return {k: int(v) for k, v in value.items()}


def _model_points(models: Any, where: str) -> list[tuple[str, int, tuple[float, ...]]]:
    """(model, case, weights) of a sweep's ``models`` mapping."""
    if not isinstance(models, Mapping) or not models:
        raise SpecError(f"{where}: models must map a model name to its cases or weights")
    points = []
    for name, settings in models.items():
        settings = settings or {}
        if name not in MODELS:
            raise SpecError(f"{where}: unknown model {name!r}; known: {', '.join(MODELS)}")
        if not isinstance(settings, Mapping) or set(settings) - {"cases", "weights"}:
            raise SpecError(f"{where}: {name} takes cases and weights")
        cases = _list(settings.get("cases", [REGISTRY[name].cases[0]]), where)
        vectors = _list(settings.get("weights", [[]]), where)  # []: the model's equal weights
        points += [(name, int(c), tuple(float(w) for w in v)) for c in cases for v in vectors]
    return points


def _sweep(sweep: Any, where: str) -> list[tuple[RunConfig, dict]]:
    allowed = {"models", "algorithms", "seeds", "budget", "parameters", "criterion"}
    if not isinstance(sweep, Mapping) or set(sweep) - allowed:
        raise SpecError(f"{where}: a sweep takes {', '.join(sorted(allowed))}")
    budget = _budget(sweep.get("budget"), where)
    parameters = dict(sweep.get("parameters") or {})
    criterion = str(sweep.get("criterion", RunConfig.criterion))
    product = itertools.product(
        _model_points(sweep.get("models"), where),
        _algorithms(sweep.get("algorithms"), where),
        _seeds(sweep.get("seeds"), where),
    )
    return [
        (
            RunConfig(
                model=model, case_id=case or 1, algorithm=algorithm, seed=seed, weights=weights,
                criterion=criterion, options=options, **_run_budget(budget),
            ),
            parameters,
        )
        for (model, case, weights), (algorithm, options), seed in product
    ]  # fmt: skip


def _run_budget(budget: Mapping[str, int]) -> dict[str, int]:
    """A budget with the goal's meaning: 0 = the algorithm's default population, no limit."""
    return {"population_size": 0, "generations": 0, "max_evaluations": 0, **budget}


def _row(row: Any, where: str) -> tuple[RunConfig, dict]:
    allowed = {"model", "case", "algorithm", "options", "seed", "weights", "criterion",
               "parameters", *BUDGET_KEYS}  # fmt: skip
    if not isinstance(row, Mapping) or set(row) - allowed or not {"model", "algorithm"} <= set(row):
        others = ", ".join(sorted(allowed - {"model", "algorithm", "seed"}))
        raise SpecError(f"{where}: a run takes model, algorithm, seed and {others}")
    model = str(row["model"])
    ((algorithm, options),) = _algorithms(
        [{"name": row["algorithm"], "options": row.get("options") or {}}], where
    )
    (seed,) = _seeds([row.get("seed", 0)], where)
    config = RunConfig(
        model=model,
        case_id=int(row.get("case", 1)),
        algorithm=algorithm,
        seed=seed,
        weights=tuple(float(w) for w in row.get("weights", ())),
        criterion=str(row.get("criterion", RunConfig.criterion)),
        options=options,
        **_run_budget(_budget({k: row[k] for k in BUDGET_KEYS if k in row}, where)),
    )
    return config, dict(row.get("parameters") or {})


def count_runs(document: Any) -> int:
    """The number of runs of a parsed campaign file, from the sizes of its lists (each sweep
    the product of its models' cases x weights, algorithms and seeds), without making them."""
    if not isinstance(document, Mapping) or set(document) - {"sweeps", "runs"}:
        raise SpecError("a campaign file is a mapping with 'sweeps' and/or 'runs'")
    total = len(_list(document.get("runs") or [], "runs"))
    for i, sweep in enumerate(_list(document.get("sweeps") or [], "sweeps")):
        where = f"sweeps[{i}]"
        if not isinstance(sweep, Mapping):
            raise SpecError(f"{where}: a sweep is a mapping")
        try:
            models = sweep.get("models")
            if not isinstance(models, Mapping) or not models:
                raise SpecError(f"{where}: models must map a model name to its cases or weights")
            points = 0
            for settings in models.values():
                settings = settings if isinstance(settings, Mapping) else {}
                cases = len(_list(settings.get("cases", [0]), where))
                points += cases * len(_list(settings.get("weights", [0]), where))
            algorithms = len(_list(sweep.get("algorithms"), where))
            total += points * algorithms * _seed_count(sweep.get("seeds"), where)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, SpecError):
                raise
            raise SpecError(f"{where}: {exc}") from None
    return total


def expand(document: Any) -> list[CampaignRun]:
    """The runs of a parsed campaign file, numbered from 1; SpecError says what is wrong
    (``CampaignTooLarge`` above ``MAX_RUNS`` runs, before any run is made)."""
    runs_in_file = count_runs(document)
    if runs_in_file > MAX_RUNS:
        raise CampaignTooLarge(runs_in_file)
    parts: list[tuple[str, Any, Any]] = [
        (f"sweeps[{i}]", _sweep, s) for i, s in enumerate(document.get("sweeps") or [])
    ]
    parts += [
        (f"runs[{i}]", lambda r, w: [_row(r, w)], r)
        for i, r in enumerate(document.get("runs") or [])
    ]
    entries: list[tuple[RunConfig, dict, str]] = []
    for where, read, item in parts:
        try:
            entries += [(config, parameters, where) for config, parameters in read(item, where)]
        except (TypeError, ValueError) as exc:
            if isinstance(exc, SpecError):
                raise
            raise SpecError(f"{where}: {exc}") from None
    if not entries:
        raise SpecError("the campaign file lists no runs")
    runs: list[CampaignRun] = []
    seen: dict[str, int] = {}
    checked: dict[
        str, tuple[tuple[float, ...], bool]
    ] = {}  # but the seed -> weights, objectives > 1
    for index, (config, parameters, where) in enumerate(entries, start=1):
        run = CampaignRun(index, config, parameters)
        unseeded = repr(dataclasses.replace(config, seed=0)) + repr(sorted(parameters.items()))
        if unseeded not in checked:
            try:
                checked[unseeded] = _check(config, parameters)
            except (ValueError, TypeError, ModelInputError) as exc:
                raise SpecError(
                    f"{where}: run {run.label} ({config.model}, {config.algorithm}): {exc}"
                ) from None
        weights, several = checked[unseeded]
        config = dataclasses.replace(config, weights=weights)
        run = CampaignRun(index, config, parameters, several)
        key = run.key()
        if key in seen:
            raise SpecError(
                f"{where}: run {run.label} repeats run r{seen[key]:04d} (same settings and seed)"
            )
        seen[key] = index
        runs.append(run)
    return runs


def with_weights(config: RunConfig, settings: ModelSettings) -> RunConfig:
    """The config with equal weights for its model's objectives when it gives none."""
    if config.weights:
        return config
    try:
        count = build_model(settings, config.model, config.effective_case).n_objectives
    except ModelInputError:
        count = 1  # check_config says why the model cannot be built
    return dataclasses.replace(config, weights=(1.0 / count,) * count)


def _check(config: RunConfig, parameters: Mapping[str, object]) -> tuple[tuple[float, ...], bool]:
    """Check a run (``check_config``); its weights (equal ones when it gives none) and whether
    its model has several objectives."""
    try:
        settings = settings_from_flat(dict(parameters))
        config = with_weights(config, settings)
        model = check_config(config, settings)
    except (ValueError, TypeError):
        # parameters the node will refuse when the run is sent (a row with the reason);
        # the run itself must be valid with the node's defaults
        config = with_weights(config, ModelSettings())
        model = check_config(config, ModelSettings())
    return config.weights, model.n_objectives > 1


def load(path: Path) -> list[CampaignRun]:
    """The runs of a campaign file; SpecError for a missing, unparsable or invalid file."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise SpecError(f"{path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: not YAML: {exc}") from None
    try:
        return expand(document)
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None
