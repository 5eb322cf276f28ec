"""A run's model as its settings record it, and the model rebuilt from that record (no ROS).

The record (a run's ``settings["model_settings"]``) is the model's fingerprint with its hash
(``model_hash``), the case and the setting values it was built from. Large inputs enter the
fingerprint as a hash (a robot description's text) and the values keep their source (a file
path or the text itself), so a rebuild whose input no longer has that hash is refused.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import model_spec
from balancing_ros.service.model_cache import canonical_values
from balancing_ros.service.model_service import (
    build_model,
    model_fingerprint,
    settings_from_flat,
    settings_hash,
    topic_of,
)

RECORD_KEYS = ("model_hash", "case_id", "values")
"""Keys a record adds to the fingerprint."""


def model_hash(model: BalancingModel) -> str:
    """``settings_hash(model_fingerprint(model))``: what model nodes report as settings_hash."""
    return settings_hash(model_fingerprint(model))


def model_record(
    model: BalancingModel, case_id: int, values: Mapping[str, object] | None
) -> dict[str, object]:
    """The fingerprint of a run's model, its hash, case and the setting values it was built
    from (None: not known, and the record cannot rebuild it)."""
    fingerprint = model_fingerprint(model)
    clash = sorted(set(fingerprint) & set(RECORD_KEYS))
    if clash:
        raise ValueError(f"the fingerprint of {model.name} uses reserved keys: {clash}")
    record: dict[str, object] = {
        **fingerprint,
        "model_hash": settings_hash(fingerprint),
        "case_id": int(case_id),
    }
    if values is not None:
        record["values"] = canonical_values(values)
    return record


def model_from_settings(settings: str | Mapping[str, Any]) -> BalancingModel:
    """The model a run's settings record, built again; raises ModelInputError.

    settings: a run's settings (JSON text or parsed: RunResult.settings, the first
    GenerationReport's, ``AcceptedRun.settings``) or its ``model_settings`` alone. The rebuilt
    model must have the recorded hash: an input that changed since (another file at the path)
    is refused with what differs.
    """
    parsed = json.loads(settings) if isinstance(settings, str) else settings
    if not isinstance(parsed, Mapping):
        raise ModelInputError("run settings must be a JSON object")
    record = parsed.get("model_settings", parsed)
    if not isinstance(record, Mapping) or "model" not in record:
        raise ModelInputError("the run settings hold no model_settings")
    name = str(record["model"])
    if "values" not in record or "model_hash" not in record:
        raise ModelInputError(
            f"the run settings do not record the setting values of its {name} model "
            f"({record.get('from', 'an older record')}): it cannot be rebuilt from them"
        )
    spec = model_spec(name)
    values = record["values"]
    if not isinstance(values, Mapping):
        raise ModelInputError("model_settings.values must be a JSON object")
    node_settings = settings_from_flat({f"{name}.{k}": v for k, v in values.items()})
    unknown = sorted(set(values) - set(spec.defaults()))
    if unknown:
        raise ModelInputError(f"unknown {name} settings in the record: {', '.join(unknown)}")
    fed = None
    if topic_of(node_settings, name):
        assert spec.topic_setting is not None
        fed = str(values.get(spec.topic_setting[1], ""))
    model = build_model(node_settings, name, int(record["case_id"]), fed)
    rebuilt = model_fingerprint(model)
    if settings_hash(rebuilt) != record["model_hash"]:
        differ = sorted(
            k for k in {*rebuilt, *record} - set(RECORD_KEYS) if rebuilt.get(k) != record.get(k)
        )
        raise ModelInputError(
            f"the {name} model built from the run's settings differs from the run's (hash "
            f"{settings_hash(rebuilt)}, the run's {record['model_hash']}; differing: "
            f"{', '.join(differ)}): an input changed since the run"
        )
    return model
